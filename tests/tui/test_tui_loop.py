"""The TUI drives a real control loop flying a real simulated vehicle.

Every effect of a key press is checked in the loop's own status, read by an
independent ``LoopClient`` (``rig.observer``), not only in the widgets.
"""

from __future__ import annotations

from typing import Any

import pytest
from textual.widgets import Input

from groundstation.tui.app import GroundStationApp, make_app
from groundstation.tui.widgets.banners import AlarmBanner, LoopLostBanner
from groundstation.tui.widgets.dialogs import ConfirmScreen, GainsScreen
from groundstation.tui.widgets.panels import StatePanel
from tests import helpers
from tests.tui.conftest import SCREENSHOTS, Rig, until

pytestmark = pytest.mark.slow


def loop_says(rig: Rig, predicate: Any) -> Any:
    """A predicate on the loop's newest status (for ``until``)."""

    def check() -> bool:
        status = rig.observer.latest()
        return status is not None and bool(predicate(status))

    return check


async def holding_key(pilot: Any, key: str, predicate: Any, what: str, timeout_s: float = 15.0) -> Any:
    """Press ``key`` every 0.1 s, as a held key repeats, until ``predicate()`` holds.

    The loop is watched while the key is held: its dead-man centres the stick ``PILOT_TIMEOUT_S``
    after the last press arrives, so looking only after a fixed number of presses misses the
    stick whenever a loaded machine delays this process by more than that after the last one.
    """

    async def press_and_pause(interval_s: float) -> None:
        await pilot.press(key)
        await pilot.pause(0.1)

    return await helpers.until(predicate, press_and_pause, timeout_s, what)


def shown_state(app: GroundStationApp) -> str | None:
    """The safety state the operator sees (the state panel's last drawn status)."""
    status = app.query_one(StatePanel).drawn
    return None if status is None else status.state


async def attached(pilot: Any, app: GroundStationApp) -> None:
    await until(
        pilot,
        lambda: app.status is not None and not app.query_one(LoopLostBanner).lost,
        what="the TUI to show the loop's status",
    )


def drawn_since(app: GroundStationApp, seq: int) -> bool:
    """Every panel has drawn a status at least as new as ``seq`` (for a consistent screenshot)."""
    return all(p.drawn is not None and p.drawn.seq >= seq for p in app.panels)


def last_result(app: GroundStationApp, cmd: str) -> Any:
    for result in reversed(app.results):
        if result.cmd == cmd:
            return result
    return None


@pytest.mark.asyncio
async def test_keys_arm_switch_controller_start_trajectory_and_estop(rig: Rig) -> None:
    app = make_app(rig.vehicle_id, [rig.loop_endpoint], window_s=20.0)
    async with app.run_test(size=(120, 40)) as pilot:
        await attached(pilot, app)
        assert rig.observer.latest()["state"] == "DISARMED"

        await pilot.press("a")  # arming asks first; "n" cancels
        assert isinstance(app.screen, ConfirmScreen)
        await pilot.press("n")
        assert not isinstance(app.screen, ConfirmScreen)
        assert rig.fresh_status()["state"] == "DISARMED"

        await pilot.press("a", "y")
        await until(pilot, loop_says(rig, lambda s: s["state"] == "ARMED"), what="the loop to arm")
        await until(pilot, lambda: shown_state(app) == "ARMED", what="the TUI to show ARMED")
        assert last_result(app, "arm").ok

        assert rig.observer.latest()["controller"] == "pd"
        await pilot.press("c")
        await until(pilot, loop_says(rig, lambda s: s["controller"] == "rpd"), what="the switch PD -> RPD")
        assert last_result(app, "set_controller").ok
        assert rig.fresh_status()["state"] == "ARMED"  # bumpless: still flying

        # arming starts the loaded (paper) trajectory; "t" stops it, "t" again restarts it at t = 0
        await until(
            pilot,
            loop_says(rig, lambda s: s["trajectory_running"] and s["trajectory_time_s"] > 1.0),
            what="the paper trajectory to run for a second",
        )
        await pilot.press("t")
        await until(pilot, loop_says(rig, lambda s: not s["trajectory_running"]), what="the trajectory to stop")
        assert rig.fresh_status()["state"] == "ARMED"  # holding, not disarmed
        await pilot.press("t")
        await until(
            pilot,
            loop_says(rig, lambda s: s["trajectory_running"] and s["trajectory"] == "paper"),
            what="the paper trajectory to start",
        )
        assert rig.observer.latest()["trajectory_time_s"] < 1.0
        await until(
            pilot,
            loop_says(rig, lambda s: s["trajectory_time_s"] > 7.0),
            timeout_s=30.0,
            what="7 s of the paper trajectory (the descent, for the screenshot)",
        )
        seq = rig.observer.latest()["seq"]
        await until(
            pilot,
            lambda: drawn_since(app, seq) and app.depth_plot.sample_count > 100,
            what="the panels and plots to draw",
        )
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        app.save_screenshot(filename="main_120x40.svg", path=str(SCREENSHOTS))

        await pilot.press("x")
        await until(
            pilot,
            loop_says(rig, lambda s: s["state"] == "DISARMED" and not s["trajectory_running"]),
            what="the e-stop to disarm the loop",
        )
        assert all(c == 0.0 for c in rig.fresh_status()["commands"])
        await until(pilot, lambda: app.query_one(AlarmBanner).active, what="the e-stop alarm banner")
        await pilot.press("k")
        await until(
            pilot,
            loop_says(rig, lambda s: s["alarm"] is None or s["alarm"].get("acked")),
            what="the loop to clear the acked alarm",
        )
        await until(pilot, lambda: not app.query_one(AlarmBanner).active, what="the banner to go")


@pytest.mark.asyncio
async def test_controller_key_cycles_through_every_listed_controller(rig: Rig) -> None:
    app = make_app(rig.vehicle_id, [rig.loop_endpoint])
    async with app.run_test(size=(120, 40)) as pilot:
        await attached(pilot, app)
        await pilot.press("a", "y")
        await until(pilot, loop_says(rig, lambda s: s["state"] == "ARMED"), what="arming")
        names = rig.observer.latest()["controllers"]
        start = names.index(rig.observer.latest()["controller"])
        for step in range(1, len(names) + 1):
            expected = names[(start + step) % len(names)]
            await pilot.press("c")
            switched = loop_says(rig, lambda s, expected=expected: s["controller"] == expected)
            await until(pilot, switched, what=f"the switch to {expected}")
            assert last_result(app, "set_controller").ok, last_result(app, "set_controller").reason
            assert rig.fresh_status()["state"] == "ARMED"
        await pilot.press("x")


@pytest.mark.asyncio
async def test_hold_nudge_and_gains_reach_the_loop(rig: Rig) -> None:
    app = make_app(rig.vehicle_id, [rig.loop_endpoint], nudge_step_m=0.1)
    async with app.run_test(size=(120, 40)) as pilot:
        await attached(pilot, app)
        await pilot.press("a", "y")
        await until(pilot, loop_says(rig, lambda s: s["state"] == "ARMED"), what="arming")
        await pilot.press("h")
        await until(
            pilot,
            loop_says(rig, lambda s: str(s["trajectory"]).startswith("hold:")),
            what="a hold at the current depth",
        )
        held = float(rig.observer.latest()["trajectory"].split(":")[1])
        await pilot.press("down")
        await until(
            pilot,
            loop_says(rig, lambda s: s["trajectory"] == f"hold:{held + 0.1:.3f}"),
            what="the set-point to move 0.1 m deeper",
        )
        await pilot.press("up")
        await until(
            pilot, loop_says(rig, lambda s: s["trajectory"] == f"hold:{held:.3f}"), what="the set-point to move back up"
        )

        await pilot.press("g")
        assert isinstance(app.screen, GainsScreen)
        gains_before = dict(rig.observer.latest()["gains"])
        kp = app.screen.query_one("#gain-kp_n_m", Input)
        kp.value = ""
        kp.focus()
        await pilot.press(*"55", "enter")
        await until(
            pilot, loop_says(rig, lambda s: s["gains"].get("kp_n_m") == 55.0), what="the loop to take kp_n_m=55"
        )
        assert last_result(app, "set_gains").ok
        assert {k: v for k, v in rig.observer.latest()["gains"].items() if k != "kp_n_m"} == {
            k: v for k, v in gains_before.items() if k != "kp_n_m"
        }
        await pilot.press("x")
        await until(pilot, loop_says(rig, lambda s: s["state"] == "DISARMED"), what="e-stop")


@pytest.mark.asyncio
async def test_killing_the_simulator_shows_failsafe_alarm_and_refused_arm_reason(rig: Rig) -> None:
    app = make_app(rig.vehicle_id, [rig.loop_endpoint])
    async with app.run_test(size=(80, 24)) as pilot:
        await attached(pilot, app)
        await pilot.press("a", "y")
        await until(pilot, loop_says(rig, lambda s: s["state"] == "ARMED"), what="arming")
        rig.sim.kill()
        await until(pilot, loop_says(rig, lambda s: s["state"] == "FAILSAFE"), what="the loop's FAILSAFE")
        await until(pilot, lambda: shown_state(app) == "FAILSAFE", what="the TUI to show FAILSAFE")
        await until(pilot, lambda: app.query_one(AlarmBanner).active, what="the alarm banner")
        reason = rig.observer.latest()["reason"]
        assert reason and reason in " ".join(str(app.query_one(StatePanel).render()).split())  # wrapped whole
        seq = rig.observer.latest()["seq"]
        await until(pilot, lambda: drawn_since(app, seq), what="the panels to draw the FAILSAFE status")
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        app.save_screenshot(filename="failsafe_80x24.svg", path=str(SCREENSHOTS))

        await pilot.press("a", "y")
        refused = await until(
            pilot,
            lambda: (r := last_result(app, "arm")) is not None and not r.ok and r,
            what="the refused arm to come back",
        )
        assert refused.reason, "a refusal must carry the loop's reason"
        assert refused.reason in str(app.cmdline.content)
        assert "REFUSED" in str(app.cmdline.content)
        assert rig.fresh_status()["state"] == "FAILSAFE"


@pytest.mark.asyncio
async def test_axes_heading_nudges_and_pilot_keys_reach_the_loop_and_show_at_120x40(rig: Rig) -> None:
    app = make_app(rig.vehicle_id, [rig.loop_endpoint])
    async with app.run_test(size=(120, 40)) as pilot:
        await attached(pilot, app)
        await pilot.press("a", "y")
        await until(pilot, loop_says(rig, lambda s: s["state"] == "ARMED"), what="ARMED")
        await pilot.press("h")  # hold the pose found
        await until(pilot, loop_says(rig, lambda s: not s["trajectory_running"]), what="the hold")
        await pilot.press("m")  # z -> z,yaw
        await until(pilot, loop_says(rig, lambda s: s["axes"] == ["z", "yaw"]), what="axes z,yaw")
        before = rig.fresh_status()["ref_pose"]["yaw_rad"]
        await pilot.press("right", "right")  # two 5 deg heading nudges
        await until(
            pilot,
            loop_says(rig, lambda s: abs(_deg_apart(s["ref_pose"]["yaw_rad"], before) - 10.0) < 0.01),
            what="the heading set-point 10 deg to starboard",
        )
        await holding_key(
            pilot, "w", loop_says(rig, lambda s: s["pilot"]["X_n"] > 1.0), "open-loop surge from the pilot"
        )
        await until(
            pilot,
            loop_says(rig, lambda s: s["pilot"]["X_n"] == 0.0),
            timeout_s=20.0,
            what="the dead-man timeout to centre the stick",
        )
        await pilot.press("m", "m")  # z,roll,pitch,yaw -> all: refused, no position fix in this scenario
        await until(
            pilot, lambda: (r := last_result(app, "set_axes")) is not None and not r.ok, what="the refusal of axes all"
        )
        assert "position" in last_result(app, "set_axes").reason
        seq = rig.fresh_status()["seq"]
        await until(pilot, lambda: drawn_since(app, seq), what="panels drawn")
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        app.save_screenshot(filename="multi_axis_120x40.svg", path=str(SCREENSHOTS))
        assert "hdg" in str(app.query_one("#pose").render()) and app.heading_plot.sample_count > 0


def _deg_apart(a: float, b: float) -> float:
    import math

    return math.degrees((a - b + math.pi) % (2 * math.pi) - math.pi)
