"""Banners that must not be missed: the loop's alarm (until acked) and "loop lost"."""

from __future__ import annotations

import time

from rich.text import Text
from textual.timer import Timer
from textual.widgets import Static

from groundstation.client.status import Alarm, LoopStatus
from groundstation.tui.widgets.fmt import num


class AlarmBanner(Static):
    """Shows the loop's alarm while it is not acknowledged (the loop latches it)."""

    DEFAULT_CSS = "AlarmBanner { display: none; }"

    def __init__(self, ack_key: str, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self.ack_key = ack_key
        self.alarm: Alarm | None = None

    def show(self, status: LoopStatus) -> None:
        """Update from a status; hides once the alarm is acked or cleared."""
        alarm = status.alarm_info
        if alarm == self.alarm:
            return
        self.alarm = alarm
        active = alarm is not None and not alarm.acked
        self.display = active
        if active:
            text = Text(no_wrap=True, overflow="ellipsis")
            text.append(" ⚠ ALARM ", style="bold white on red3")
            text.append(f" [{self.ack_key}] ack ", style="bold black on white")
            text.append(f" {alarm.text}", style="bold")
            text.append(f"  since t={num(alarm.since_s, '.1f', 's')}")
            self.update(text)

    @property
    def active(self) -> bool:
        """True while an unacknowledged alarm is shown."""
        return bool(self.display)


class LoopLostBanner(Static):
    """Says loudly when the control loop is gone (liveliness lost or status stale).

    Checks the age of the newest status on a timer of its own (``check_hz``) or, with
    ``check_hz=None``, when its owner calls ``check`` (the app's frame clock).
    """

    DEFAULT_CSS = "LoopLostBanner { display: none; }"

    def __init__(
        self, target: str, stale_after_s: float = 1.0, *, check_hz: float | None = 4.0, id: str | None = None
    ) -> None:
        super().__init__(id=id)
        self.target = target
        self.stale_after_s = stale_after_s
        self.check_hz = check_hz
        self.alive: bool | None = None
        self._last_status_s: float | None = None
        self._timer: Timer | None = None

    def on_mount(self) -> None:
        if self.check_hz:
            self._timer = self.set_interval(1.0 / self.check_hz, self.check)
        self.check()

    def note_status(self) -> None:
        """A status just arrived."""
        self._last_status_s = time.monotonic()

    def note_presence(self, alive: bool) -> None:
        """The loop's liveliness token appeared or vanished."""
        self.alive = alive
        self.check()

    @property
    def lost(self) -> bool:
        """True while the banner says the loop is lost or not yet seen."""
        return bool(self.display)

    def check(self) -> None:
        """Show or hide the banner from the liveliness and the status age."""
        age = None if self._last_status_s is None else time.monotonic() - self._last_status_s
        if self.alive is False:
            message = "CONTROL LOOP LOST — its liveliness token is gone"
        elif age is None:
            message = f"waiting for the control loop {self.target} …"
        elif age > self.stale_after_s:
            message = f"CONTROL LOOP LOST — no status for {age:.1f} s"
        else:
            self.display = False
            return
        if age is not None and self.alive is False:
            message += f", last status {age:.1f} s ago"
        self.set_class(age is None and self.alive is not False, "-waiting")
        self.update(Text(f" {message} ", style="bold"))
        self.display = True
