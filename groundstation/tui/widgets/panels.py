"""Status panels: safety state, actuation, observer, link and loop health.

They read the typed ``LoopStatus`` (``groundstation.client.status``), never the record's keys.

Each panel keeps the newest status handed to ``show`` and re-renders only when
something new arrived, on its own timer (``REDRAW_HZ``) or, with
``redraw_hz=None``, when its owner calls ``redraw_if_dirty`` (the app's one frame
clock), so a 20-50 Hz status feed costs at most one render per panel per frame. Rendering reads the panel's size, so the
same panels work at 120x40 and 80x24.
"""

from __future__ import annotations

import math
import textwrap
from typing import Any

from rich.text import Text
from textual.content import Content
from textual.strip import Strip
from textual.timer import Timer
from textual.widget import Widget

from groundstation.client.status import LoopStatus
from groundstation.tui.widgets.content import ChangedLines, to_content, to_strips
from groundstation.tui.widgets.fmt import DASH, count, deg, num, shorten_path

STATE_STYLES = {
    "ARMED": "bold black on green3",
    "DISARMED": "bold black on gold1",
    "FAILSAFE": "bold white on red3",
}


class StatusPanel(ChangedLines, Widget):
    """Base: throttled rendering of the newest status (``format`` does the work)."""

    DEFAULT_CSS = "StatusPanel { height: auto; }"
    REDRAW_HZ = 5.0

    def __init__(
        self, *, redraw_hz: float | None = REDRAW_HZ, id: str | None = None, classes: str | None = None
    ) -> None:
        super().__init__(id=id, classes=classes)
        self.redraw_hz = redraw_hz
        self.status: LoopStatus | None = None
        self.drawn: LoopStatus | None = None  # the status on screen now
        self._lines = 1  # height of the last render (a change needs a new layout)
        self._cache: tuple[int, LoopStatus | None, Text] = (-1, None, Text(""))
        self._dirty = False
        self._calls = 0
        self._timer: Timer | None = None

    def on_mount(self) -> None:
        if self.redraw_hz:
            self._timer = self.set_interval(1.0 / self.redraw_hz, self.redraw_if_dirty)

    def show(self, status: LoopStatus) -> None:
        """Keep the newest status; it is drawn at the next tick."""
        self.status = status
        self._dirty = True

    EVERY = 1
    """Redraw at most every this many calls of ``redraw_if_dirty`` (frames), unless ``urgent`` changed."""

    def urgent(self, status: LoopStatus) -> Any:
        """What must be shown at once even between ``EVERY`` frames (compared with the drawn status's)."""
        return None

    def redraw_if_dirty(self) -> None:
        """Re-render if a status arrived since the last one (one frame): only the lines that changed."""
        self._calls += 1
        if (
            self._dirty
            and self.EVERY > 1
            and self._calls % self.EVERY
            and self.status is not None
            and self.drawn is not None
            and self.urgent(self.status) == self.urgent(self.drawn)
        ):
            return  # not this frame: nothing urgent changed
        if self._dirty:
            self._dirty = False
            width = self.content_size.width
            text = self._text()
            old = self._cache[2]
            self._cache = (width, self.status, text)
            self.drawn = self.status
            if text.plain == old.plain and text.spans == old.spans and self._strips is not None:
                return  # the same on screen: no repaint
            if text.plain.count("\n") + 1 != self._lines:  # a new height needs a new layout
                self._strips = None
                self.refresh(layout=True)
                return
            self.show_strips(to_strips(text, self.app.console, width, self.visual_style.rich_style))

    def _text(self) -> Text:
        if self.status is None:
            return Text("no status yet", style="dim")
        return self.format(self.status, max(self.content_size.width, 10))

    def _current_text(self) -> Text:
        """The text of the newest status at the current width (formatted once per status and width)."""
        width, status, text = self._cache
        if width != self.content_size.width or status is not self.status:
            text = self._text()
            self._cache = (self.content_size.width, self.status, text)
        self.drawn = self.status
        self._lines = text.plain.count("\n") + 1
        return text

    def render(self) -> Content:
        return to_content(self._current_text())

    def render_line(self, y: int) -> Strip:
        """One line of the panel (Textual's line API: ``content.to_strips``, built once per frame)."""
        if self._strips is None:
            text = self._current_text()
            self._strips = to_strips(text, self.app.console, self.content_size.width, self.visual_style.rich_style)
        strips = self._strips
        return strips[y] if 0 <= y < len(strips) else Strip.blank(self.content_size.width, self.visual_style.rich_style)

    def format(self, status: LoopStatus, width: int) -> Text:
        """Render ``status`` into ``width`` columns."""
        raise NotImplementedError


class StatePanel(StatusPanel):
    """Safety state (DISARMED / ARMED / FAILSAFE) with the reason, controller, trajectory."""

    def format(self, status: LoopStatus, width: int) -> Text:
        state = status.state or DASH
        out = Text(no_wrap=True, overflow="ellipsis")
        out.append(f" {state} ".center(width), style=STATE_STYLES.get(state, "reverse"))
        out.append("\n")
        # the reason whole, over as many lines as it takes (what a waiting arm request waits for)
        out.append("\n".join(textwrap.wrap(status.reason or "", max(width, 10))), style="italic")
        out.append("\n")
        out.append_text(_controller_line(status))
        out.append("\n")
        out.append_text(_trajectory_line(status))
        return out


def _controller_line(status: LoopStatus) -> Text:
    active = status.controller
    names = status.controllers or ((active,) if active else ())
    line = Text("ctrl ", style="grey62")
    for name in names:
        if name == active:
            line.append(f" {str(name).upper()} ", style="bold black on deep_sky_blue1")
        else:
            line.append(f" {name} ", style="grey62")
    return line


def _trajectory_line(status: LoopStatus) -> Text:
    line = Text("traj ", style="grey62")
    line.append(status.trajectory or DASH, style="bold")
    if status.trajectory_running:
        line.append(f"  ▶ {num(status.trajectory_time_s, '.1f', 's')}", style="green3")
    else:
        line.append("  ■ held", style="gold1")
    return line


class ActuationPanel(StatusPanel):
    """Per-thruster command bars (-1..1), two thrusters a line, and the heave force."""

    def format(self, status: LoopStatus, width: int) -> Text:
        commands = [c for c in status.commands if math.isfinite(c)]
        out = Text(no_wrap=True, overflow="crop")
        half = max((width - 1) // 2, 12)
        for i, cmd in enumerate(commands):
            out.append(f"T{i + 1} ", style="grey62")
            out.append_text(bar(float(cmd), max(half - 9, 4)))
            out.append(f"{cmd:+.2f}")
            out.append(" " if i % 2 == 0 and i + 1 < len(commands) else "\n")
        if len(commands) % 2:
            out.append("\n")
        out.append("heave ", style="grey62")
        out.append(num(status.heave_force_n, "+7.2f", "N"), style="bold")
        if status.saturated:
            out.append("  SAT", style="bold white on dark_orange3")
        return out


def bar(value: float, width: int) -> Text:
    """A bar centred on zero: ``value`` in [-1, 1] fills left or right of the centre mark."""
    half = max((width - 1) // 2, 1)
    v = max(-1.0, min(1.0, value)) if math.isfinite(value) else 0.0
    halves = round(abs(v) * half * 2) or (1 if abs(v) >= 0.005 else 0)  # visible when not ~0
    full, part = divmod(halves, 2)  # half-cell resolution
    color = "dark_orange" if abs(v) > 0.95 else "deep_sky_blue1"
    if v < 0:
        left, right = (("▐" if part else "") + "█" * full).rjust(half), " " * half
    else:
        left, right = " " * half, ("█" * full + ("▌" if part else "")).ljust(half)
    text = Text(no_wrap=True)
    text.append(left, style=color)
    text.append("│", style="grey62")
    text.append(right, style=color)
    return text


class ObserverPanel(StatusPanel):
    """What the SM-ESO sees (disturbance in N), the adaptive gain K̂, and the RPD terms."""

    def format(self, status: LoopStatus, width: int) -> Text:
        info = status.info
        out = Text(no_wrap=True, overflow="crop")
        out.append("dist ", style="grey62")
        out.append(num(status.disturbance_est_n, "+.2f", "N"), style="bold magenta")
        out.append("   K_hat ", style="grey62")
        out.append(num(status.k_hat, ".4f"), style="bold")
        out.append("\nerr  ", style="grey62")
        out.append(num(status.error_m, "+.3f", "m"), style="bold")
        out.append("  rate ", style="grey62")
        out.append(num(status.depth_rate_m_s, "+.3f", "m/s"))
        terms = (
            ("ff", info.feedforward_n),
            ("P", info.p_term_n),
            ("D", info.d_term_n),
            ("dist", info.disturbance_term_n),
            ("sgn", info.sign_term_n),
        )
        for i, (label, value) in enumerate(terms):
            out.append("\n" if i % 3 == 0 else " ")
            out.append(f"{label} ", style="grey62")
            out.append(num(value, "+.2f"))
        out.append(" N", style="grey62")
        out.append_text(axis_lines(status))
        return out


ANGLES = ("roll", "pitch", "yaw")


def axis_lines(status: LoopStatus) -> Text:
    """One line per controlled axis besides depth: error and the observer's disturbance estimate."""
    out = Text(no_wrap=True, overflow="crop")
    for name in ("x", "y", "roll", "pitch", "yaw"):
        a = status.axis.get(name)
        if a is None:
            continue
        angle = name in ANGLES
        out.append(f"\n{name[:5]:<5} ", style="grey62")
        out.append("err ", style="grey62")
        out.append(deg(a.error, "+5.1f") if angle else num(a.error, "+.3f", "m"), style="bold")
        out.append(" dist ", style="grey62")
        out.append(num(a.disturbance, "+.2f", "N·m" if angle else "N"), style="bold magenta")
    return out


class HealthPanel(StatusPanel):
    """Link health, loop timing and the run log path, one line each.

    Counters and timing statistics, read at a glance: redrawn every fourth frame (1 Hz at the app's
    default), at once when the link goes up or down or a reject, drop or missed tick is counted."""

    EVERY = 4

    def urgent(self, status: LoopStatus) -> Any:
        link = status.link
        return (link.connected, link.rejected, link.dropped, status.loop.missed)

    def format(self, status: LoopStatus, width: int) -> Text:
        out = Text(no_wrap=True, overflow="ellipsis")
        out.append_text(_link_line(status))
        out.append("\n")
        out.append_text(_loop_line(status))
        out.append("\n")
        out.append("log  ", style="bold grey62")
        path = status.log_path
        out.append(shorten_path(str(path), width - 5) if path else "not recording", style="" if path else "dim")
        return out


def _link_line(status: LoopStatus) -> Text:
    link = status.link
    up = link.connected
    line = Text("link ", style="bold grey62")
    line.append("● up  " if up else "● DOWN  ", style="green3" if up else "bold red3")
    fields = (
        ("rate", num(link.rate_hz, ".1f", "Hz")),
        ("age", num(link.sample_age_s * 1e3, ".0f", "ms")),
        ("rx", count(link.received)),
        ("tx", count(link.sent)),
        ("rej", count(link.rejected)),
        ("drop", count(link.dropped)),
    )
    _append_fields(line, fields, warn={"rej", "drop"})
    return line


def _loop_line(status: LoopStatus) -> Text:
    loop = status.loop
    line = Text("loop ", style="bold grey62")
    rate = f"{num(loop.achieved_hz, '.1f')}/{num(loop.rate_hz, '.0f')} Hz"
    fields = (
        ("t", num(status.t_s, ".1f", "s")),
        ("rate", rate),
        ("late p50", num(loop.p50_late_us, ".0f")),
        ("p99", num(loop.p99_late_us, ".0f")),
        ("max", num(loop.max_late_us, ".0f", "µs")),
        ("missed", count(loop.missed)),
        ("ticks", count(loop.ticks)),
    )
    _append_fields(line, fields, warn={"missed"})
    return line


def _append_fields(line: Text, fields: tuple[tuple[str, str], ...], warn: set[str]) -> None:
    for label, value in fields:
        line.append(f"{label} ", style="grey62")
        bad = label in warn and value not in ("0", DASH)
        line.append(value, style="bold dark_orange" if bad else "bold")
        line.append("  ")
