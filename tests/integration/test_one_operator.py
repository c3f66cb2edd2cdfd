"""One operator in control, through the real operator port (zenoh request/reply) of a loop flying
the shipped simulator: a watcher's arm is refused with the reason, its e-stop is obeyed."""

from __future__ import annotations

from drivers.host.ports import free_endpoint
from drivers.zenoh import wire
from drivers.zenoh.session import open_session
from groundstation.runtime.operator import ZenohOperatorPort
from groundstation.tui.client import LoopClient
from tests.helpers import wait_for
from tests.integration.loop_helpers import LoopThread, inproc_loop


def test_a_second_clients_commands_are_refused_while_another_holds_control_but_its_estop_is_obeyed() -> None:
    endpoint = free_endpoint()
    with open_session(listen=[endpoint]) as session:
        loop, _, _ = inproc_loop(trajectory="hold:0.3")
        # This loop runs in simulated time, many times faster than real time (more so on an idle machine,
        # less on a busy one): a 3 s lease would lapse between two of a client's real-time requests
        # (seen in CI: bob's command obeyed). The lapse has its own test in the lease's unit tests.
        loop.lease.lease_s = 1e6
        loop.handle("disarm", {}, loop.clock())
        loop.operator = ZenohOperatorPort(session, "inproc")
        runner = LoopThread(loop).start()
        try:
            with (
                LoopClient("inproc", [endpoint], name="alice@ship").open(wait_s=10.0) as alice,
                LoopClient("inproc", [endpoint], name="bob@shore").open(wait_s=10.0) as bob,
            ):
                ok, reason = alice.request("arm")
                assert ok, reason
                wait_for(lambda: alice.control() == (True, "alice@ship"), 10.0, what="alice in control")
                wait_for(lambda: bob.control() == (False, "alice@ship"), 10.0, what="bob sees alice in control")
                for cmd, args in (
                    ("disarm", {}),
                    ("arm", {}),
                    ("set_gains", {"gains": {"kp_n_m": 1.0}}),
                    ("nudge", {"delta_m": 0.1}),
                    ("set_reference", {"trajectory": "paper"}),
                ):
                    ok, reason = bob.request(cmd, **args)
                    assert not ok and "alice@ship is in control" in reason, (cmd, reason)
                assert loop.safety.state.value == "ARMED"
                ok, reason = bob.request("estop")
                assert ok and "e-stop" in reason
                wait_for(lambda: loop.safety.state.value == "DISARMED", 10.0, what="e-stop obeyed")
                assert not bob.take_control()[0]
                ok, reason = bob.take_control(force=True)
                assert ok and "asked alice@ship" in reason
                wait_for(
                    lambda: ((alice.latest() or {}).get("control") or {}).get("request"),
                    10.0,
                    what="alice to see bob's request",
                )
                ok, reason = alice.answer_takeover(True)
                assert ok and "handed over to bob@shore" in reason
                wait_for(lambda: bob.control()[0], 10.0, what="bob in control")
                ok, reason = alice.request("arm")
                assert not ok and "bob@shore is in control" in reason
                status = bob.latest()
                assert "handed over to bob@shore" in status["control"]["previous"]
                assert alice.client_id not in str(status) and bob.client_id not in str(status)
                assert bob.take_control()[0]
            # bob's client closed: it released control, so a new client may command at once
            with LoopClient("inproc", [endpoint], name="carol").open(wait_s=10.0) as carol:
                ok, reason = carol.request("arm")
                assert ok, reason
        finally:
            runner.stop()
            loop.operator.close()


def test_a_request_with_a_malformed_client_field_is_rejected_with_a_reason() -> None:
    endpoint = free_endpoint()
    with open_session(listen=[endpoint]) as session:
        loop, _, _ = inproc_loop(trajectory="hold:0.3")
        loop.operator = ZenohOperatorPort(session, "inproc")
        runner = LoopThread(loop).start()
        try:
            with open_session(connect=[endpoint]) as raw:
                payload = wire.encode_json({"cmd": "arm", "args": {}, "client": ["x"]})
                wait_for(
                    lambda: list(raw.get(wire.key("inproc", wire.LOOP_COMMAND), payload=payload, timeout=2.0)),
                    10.0,
                    what="a reply",
                )
                replies = list(raw.get(wire.key("inproc", wire.LOOP_COMMAND), payload=payload, timeout=5.0))
                reply = wire.decode_json(replies[0].ok.payload.to_bytes())
                assert not reply["ok"] and "client" in reply["reason"]
        finally:
            runner.stop()
            loop.operator.close()
