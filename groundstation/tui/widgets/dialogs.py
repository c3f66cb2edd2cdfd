"""Modal dialogs: a yes/no confirmation and the gains form."""

from __future__ import annotations

import math
from collections.abc import Mapping

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Grid, Horizontal, Vertical, VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Button, Input, Label, Static


class ConfirmScreen(ModalScreen[bool]):
    """Ask a yes/no question; dismisses with True only on an explicit yes."""

    BINDINGS = [
        Binding("y", "answer(True)", "Yes"),
        Binding("n,escape", "answer(False)", "No"),
    ]

    def __init__(self, question: str, yes_label: str = "Yes") -> None:
        super().__init__(classes="dialog")
        self.question = question
        self.yes_label = yes_label

    def compose(self) -> ComposeResult:
        with Vertical(classes="dialog-box"):
            yield Label(self.question, classes="dialog-question")
            with Horizontal(classes="dialog-buttons"):
                yield Button(f"{self.yes_label} (y)", variant="warning", id="yes")
                yield Button("Cancel (n)", variant="primary", id="no")

    def on_mount(self) -> None:
        self.query_one("#no", Button).focus()

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self.dismiss(event.button.id == "yes")

    def action_answer(self, yes: bool) -> None:
        self.dismiss(yes)


def parse_assignments(text: str) -> dict[str, float]:
    """``"kp=80, kd=20"`` -> ``{"kp": 80.0, "kd": 20.0}``; raises ValueError naming the bad item."""
    out: dict[str, float] = {}
    for item in text.replace(",", " ").split():
        name, sep, value = item.partition("=")
        number = parse_gain(value) if sep else None
        if not name or number is None:
            raise ValueError(f"{item!r} is not NAME=NUMBER")
        out[name] = number
    return out


def parse_gain(text: str) -> float | None:
    """A finite float from the form, or None."""
    try:
        value = float(text)
    except ValueError:
        return None
    return value if math.isfinite(value) else None


class GainsScreen(ModalScreen[dict[str, float] | None]):
    """Edit the active controller's gains; dismisses with the changed ones (or None)."""

    BINDINGS = [Binding("escape", "cancel", "Cancel"), Binding("ctrl+s", "apply", "Apply")]

    def __init__(self, controller: str, gains: Mapping[str, float]) -> None:
        super().__init__(classes="dialog")
        self.controller = controller
        self.gains = dict(gains)

    def compose(self) -> ComposeResult:
        with Vertical(classes="dialog-box gains-box"):
            yield Label(f"Gains of {self.controller.upper()} (enter applies, esc cancels)",
                        classes="dialog-question")
            with VerticalScroll(classes="gains-scroll"), Grid(classes="gains-grid"):
                for i, (name, value) in enumerate(self.gains.items()):
                    yield Label(name, classes="gain-name")
                    yield Input(value=f"{value:g}", id=f"gain-{i}", type="number",
                                classes="gain-input")
                yield Label("other", classes="gain-name")
                yield Input(placeholder="name=value, ...", id="gain-extra", classes="gain-input")
            yield Static("", id="gains-error", classes="dialog-error")
            with Horizontal(classes="dialog-buttons"):
                yield Button("Apply", variant="success", id="apply")
                yield Button("Cancel", variant="primary", id="cancel")

    def on_mount(self) -> None:
        self.query_one(".gains-scroll").can_focus = False
        self.query(Input).first().focus()

    def on_button_pressed(self, event: Button.Pressed) -> None:
        if event.button.id == "apply":
            self.action_apply()
        else:
            self.dismiss(None)

    def on_input_submitted(self, event: Input.Submitted) -> None:
        self.action_apply()

    def action_cancel(self) -> None:
        self.dismiss(None)

    def action_apply(self) -> None:
        """Validate every field; dismiss with the gains that changed."""
        changed: dict[str, float] = {}
        for i, (name, old) in enumerate(self.gains.items()):
            text = self.query_one(f"#gain-{i}", Input).value.strip()
            value = parse_gain(text)
            if value is None:
                self.query_one("#gains-error", Static).update(f"{name}: {text!r} is not a finite number")
                return
            if value != old:
                changed[name] = value
        try:
            changed.update(parse_assignments(self.query_one("#gain-extra", Input).value))
        except ValueError as err:
            self.query_one("#gains-error", Static).update(f"other: {err}")
            return
        self.dismiss(changed)
