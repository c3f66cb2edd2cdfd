"""The TUI repaints only the lines that changed (its CPU), and the terminal still shows
what a full repaint would: every byte the app writes goes through a terminal emulator (pyte), and
the screen it holds after minutes of partial updates from a real loop flying the paper trajectory
is compared with the same screen after every widget was repainted whole."""

from __future__ import annotations

from typing import Any

import pyte
import pytest

from groundstation.tui.app import GroundStationApp, make_app
from groundstation.tui.widgets.lineplot import LinePlot
from tests.tui.conftest import Rig, until
from tests.tui.test_tui_loop import attached, loop_says

pytestmark = pytest.mark.slow

SIZE = (120, 40)


class Terminal:
    """A pyte screen fed with what the app would write to a terminal.

    ``run_test``'s headless driver makes the app skip its output altogether; the driver is given
    a subclass that says it is not headless and hands every write to the emulator instead."""

    def __init__(self, app: GroundStationApp) -> None:
        self.screen = pyte.Screen(*SIZE)
        self.stream = pyte.Stream(self.screen)
        self.bytes = 0
        terminal = self
        driver: Any = app._driver
        base = type(driver)

        class Recording(base):  # type: ignore[valid-type, misc]
            @property
            def is_headless(self) -> bool:
                return False

            def write(self, data: str) -> None:
                terminal.bytes += len(data)
                terminal.stream.feed(data)

        driver.__class__ = Recording

    def rows(self) -> list[str]:
        return list(self.screen.display)


@pytest.mark.asyncio
async def test_partial_repaints_leave_the_terminal_as_a_full_repaint_would(rig: Rig) -> None:
    app = make_app(rig.vehicle_id, [rig.loop_endpoint], window_s=20.0)
    async with app.run_test(size=SIZE) as pilot:
        term = Terminal(app)
        app.screen.refresh()  # a full paint into the emulator to start from
        await attached(pilot, app)
        await pilot.press("a", "y")
        await until(pilot, loop_says(rig, lambda s: s["state"] == "ARMED"), what="arming")
        await until(
            pilot,
            loop_says(rig, lambda s: s["trajectory_running"] and s["trajectory_time_s"] > 6.0),
            timeout_s=30.0,
            what="6 s of the paper trajectory (the descent: every plot moving)",
        )
        plots = list(app.query(LinePlot))
        await until(pilot, lambda: all(p.redraws > 10 for p in plots), what="ten redraws of every plot")
        await until(
            pilot,
            lambda: any(0 < p.repainted_lines < p.content_size.height for p in plots),
            what="a partial repaint of a plot",
        )  # partial repaints do happen

        assert app.client is not None
        app.client.set_listeners(None, None)  # no more data: the screen stays as it is
        app.lost_banner.check = lambda: None  # nor the "loop lost" banner (due after 2.5 s without a status)
        frames = app.frames
        await until(pilot, lambda: app.frames >= frames + 2, what="two frames without data")
        await until(  # the health panel draws every fourth frame: wait for it to show what it holds
            pilot,
            lambda: all(p.drawn is p.status for p in app.panels) and not any(p._dirty for p in plots),
            what="every panel and plot drawn with the last data",
        )
        frames = app.frames
        partial = term.rows()

        for widget in app.screen.walk_children():
            widget.refresh()
        before = term.bytes
        await until(pilot, lambda: term.bytes > before and app.frames >= frames + 3, what="a full repaint")
        await pilot.pause(0.1)
        full = term.rows()
        changed = [(y, a, b) for y, (a, b) in enumerate(zip(partial, full)) if a != b]
        assert not changed, "\n".join(f"row {y}:\n  partial {a!r}\n  full    {b!r}" for y, a, b in changed[:5])
        await pilot.press("x")
