"""One operator in control, seen in the TUI: a real simulator and ``groundstation run``,
the app under Textual's ``run_test()``, and a second operator on its own ``LoopClient``."""

from __future__ import annotations

import pytest

from groundstation.tui.app import make_app
from groundstation.tui.client import LoopClient
from groundstation.tui.widgets.dialogs import ConfirmScreen
from tests.tui.conftest import Rig, until
from tests.tui.test_tui_loop import attached, last_result, loop_says

pytestmark = pytest.mark.slow


@pytest.mark.asyncio
async def test_the_tui_shows_who_is_in_control_refuses_as_a_watcher_estops_and_takes_over(rig: Rig) -> None:
    with LoopClient(rig.vehicle_id, [rig.loop_endpoint], name="bob@shore").open(wait_s=30.0) as bob:
        ok, reason = bob.request("arm")
        assert ok, reason
        app = make_app(rig.vehicle_id, [rig.loop_endpoint], window_s=20.0)
        async with app.run_test(size=(120, 40)) as pilot:
            await attached(pilot, app)
            await until(pilot, lambda: "watching (bob@shore in control)" in app.sub_title, what="the indicator")
            await pilot.press("d")  # disarm: refused, with the reason
            await until(pilot, lambda: last_result(app, "disarm") is not None, what="the disarm reply")
            assert not last_result(app, "disarm").ok and "bob@shore is in control" in last_result(app, "disarm").reason
            assert rig.fresh_status()["state"] == "ARMED"
            await pilot.press("x")  # e-stop: obeyed from a watcher
            await until(pilot, loop_says(rig, lambda s: s["state"] == "DISARMED"), what="the e-stop")
            assert last_result(app, "estop").ok
            app.action_take_control()
            await until(pilot, lambda: isinstance(app.screen, ConfirmScreen), what="the take-over confirmation")
            await pilot.press("y")
            await until(
                pilot, lambda: ((bob.latest() or {}).get("control") or {}).get("request"), what="bob to be asked"
            )
            ok, reason = bob.answer_takeover(True)  # bob's operator hands over
            assert ok, reason
            await until(pilot, lambda: app.sub_title.endswith("YOU are in control"), what="the app in control")
            await until(pilot, lambda: bob.control() == (False, app.client.name), what="bob to see the take-over")
            ok, reason = bob.request("arm")
            assert not ok and app.client.name in reason
            # the app renews its lease: still in control well past the 3 s lease
            t0 = rig.observer.latest()["t_s"]
            await until(pilot, loop_says(rig, lambda s: s["t_s"] > t0 + 6.0), timeout_s=60.0, what="6 s")
            assert rig.fresh_status()["control"]["holder"] == app.client.name
            # now bob asks: the app's operator is asked in turn, and hands over
            ok, reason = bob.take_control(force=True)
            assert ok and "asked" in reason
            await until(pilot, lambda: isinstance(app.screen, ConfirmScreen), what="the hand-over question")
            await pilot.press("y")
            await until(pilot, lambda: bob.control()[0], what="bob in control again")
            await until(pilot, lambda: "watching (bob@shore in control)" in app.sub_title, what="the indicator")
