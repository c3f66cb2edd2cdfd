"""``LoopClient`` and the app when there is no loop, or a loop that goes away (real zenoh)."""

from __future__ import annotations

import threading
from typing import Any

import pytest
import zenoh

from drivers.host.ports import free_endpoint
from groundstation.tui.app import make_app
from groundstation.tui.client import LoopClient
from groundstation.tui.widgets.banners import LoopLostBanner
from groundstation.tui.widgets.dialogs import ConfirmScreen
from tests.helpers import wait_for
from tests.tui.conftest import Rig, until


def test_request_nobody_answers_says_so(zenoh_peer: Any) -> None:
    endpoint = free_endpoint()
    zenoh_peer(listen=[endpoint])  # a peer, but no control loop behind it
    with LoopClient("nobody", [endpoint], request_timeout_s=0.3) as client:
        ok, reason = client.request("arm")
        assert not ok and "no reply" in reason
        assert client.latest() is None and client.alive is None
        assert client.wait_status(timeout_s=0.2) is None


def test_open_retries_until_the_loop_listens_then_gives_up() -> None:
    client = LoopClient("nobody", [free_endpoint()])
    ok, reason = client.request("arm")
    assert not ok and "not connected" in reason
    cancel = threading.Event()
    cancel.set()
    with pytest.raises(zenoh.ZError):
        client.open(wait_s=60.0, cancel=cancel)  # cancelled: gives up at once
    client.close()  # closing an unopened client is fine


def test_closed_client_refuses_requests(zenoh_peer: Any) -> None:
    endpoint = free_endpoint()
    zenoh_peer(listen=[endpoint])
    client = LoopClient("nobody", [endpoint]).open()
    client.close()
    client.close()  # idempotent
    assert client.request("arm") == (False, "not connected (client closed)")


def test_malformed_status_is_rejected_and_counted(zenoh_peer: Any) -> None:
    endpoint = free_endpoint()
    publisher = zenoh_peer(listen=[endpoint])
    with LoopClient("bad", [endpoint]) as client:
        for payload in (b"not json", b'{"v": 2}', b"[1, 2]"):
            before = client.rejected

            def rejected_once_more(payload: bytes = payload, before: int = before) -> bool:
                publisher.put("auv/bad/loop/status", payload)  # repeat until the link is up
                return client.rejected > before

            wait_for(rejected_once_more, what=f"{payload!r} to be rejected")
        assert client.latest() is None
        assert "version" in client.last_reject_reason or "JSON" in client.last_reject_reason


@pytest.mark.asyncio
async def test_app_without_a_loop_waits_and_reports_unanswered_commands() -> None:
    app = make_app("nobody", [free_endpoint()])
    async with app.run_test(size=(80, 24)) as pilot:
        banner = app.query_one(LoopLostBanner)
        await until(pilot, lambda: banner.lost and "waiting" in str(banner.content), what="the waiting banner")
        await pilot.press("d")
        await until(
            pilot, lambda: any(r.cmd == "disarm" for r in app.results), timeout_s=10.0, what="the unanswered disarm"
        )
        result = [r for r in app.results if r.cmd == "disarm"][-1]
        assert not result.ok and "not connected" in result.reason
        assert "REFUSED" in str(app.cmdline.content)
    assert app.client is not None and app.client.request("status")[1].startswith("not connected"), (
        "the app must close the zenoh session it opened"
    )


@pytest.mark.slow
@pytest.mark.asyncio
async def test_killing_the_loop_shows_the_loop_lost_banner(rig: Rig) -> None:
    app = make_app(rig.vehicle_id, [rig.loop_endpoint])
    async with app.run_test(size=(120, 40)) as pilot:
        banner = app.query_one(LoopLostBanner)
        await until(pilot, lambda: app.status is not None and not banner.lost, what="the loop's status")
        assert rig.loop.proc is not None
        rig.loop.proc.kill()
        await until(pilot, lambda: banner.lost and "LOST" in str(banner.content), what="the loop-lost banner")


@pytest.mark.asyncio
async def test_estop_key_works_over_a_dialog_and_the_palette_lists_every_command() -> None:
    app = make_app("nobody", [free_endpoint()])
    async with app.run_test(size=(120, 40)) as pilot:
        titles = {c.title for c in app.get_system_commands(app.screen)}
        assert {
            "E-STOP",
            "Arm",
            "Disarm",
            "Edit gains",
            "Acknowledge alarm",
            "Hold depth",
            "Switch to PD",
            "Switch to RPD",
            "Quit and stop the loop",
        } <= titles
        await pilot.press("a")
        assert isinstance(app.screen, ConfirmScreen)
        await pilot.press("x")  # e-stop is a priority binding: it is sent even with the dialog open
        await until(
            pilot, lambda: any(r.cmd == "estop" for r in app.results), timeout_s=10.0, what="the e-stop request"
        )
        assert not any(r.cmd == "arm" for r in app.results)


@pytest.mark.slow
@pytest.mark.asyncio
async def test_quit_and_stop_shuts_the_loop_down_after_confirmation(rig: Rig) -> None:
    app = make_app(rig.vehicle_id, [rig.loop_endpoint])
    async with app.run_test(size=(120, 40)) as pilot:
        await until(pilot, lambda: app.status is not None, what="the loop's status")
        await pilot.press("Q", "n")  # cancelled: nothing sent
        assert rig.loop.running() and not any(r.cmd == "shutdown" for r in app.results)
        await pilot.press("Q", "y")
        await until(pilot, lambda: not rig.loop.running(), what="the control loop to exit")
    assert rig.loop.proc is not None and rig.loop.proc.returncode == 0
    assert [r.ok for r in app.results if r.cmd == "shutdown"] == [True]
