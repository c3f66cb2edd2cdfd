"""Fuzz of the operator interfaces over real zenoh: a few thousand random ``loop/command``
and ``sim/admin`` requests (random JSON, bytes, huge and nested values, valid commands with random
arguments) each get exactly one reply, and leave the loop and the simulator running."""

from __future__ import annotations

import json
import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drivers.host.ports import free_endpoint
from drivers.zenoh import wire
from drivers.zenoh.session import open_session
from groundstation.launch.sim_process import SimProcess
from groundstation.runtime.operator import ZenohOperatorPort
from tests.helpers import wait_for
from tests.integration.loop_helpers import LoopThread, loop_against

pytestmark = pytest.mark.slow

LEAF = st.none() | st.booleans() | st.integers(-(10**30), 10**30) | st.floats(allow_nan=False) | st.text(max_size=40)
JSON = st.recursive(
    LEAF, lambda c: st.lists(c, max_size=5) | st.dictionaries(st.text(max_size=10), c, max_size=5), max_leaves=30
)
ARG_NAMES = [
    "trajectory",
    "name",
    "gains",
    "depth_m",
    "delta_m",
    "axis",
    "delta_deg",
    "delta",
    "axes",
    "surge",
    "sway",
    "heave",
    "yaw",
    "timeout_s",
    "force",
    "depth",
    "seed",
    "enabled",
    "period_s",
    "set",
]
LOOP_CMDS = [c for c in wire.LOOP_COMMANDS if c != "shutdown"]  # a shutdown ends the run being fuzzed


def _request(cmds: list[str]) -> st.SearchStrategy[bytes]:
    valid = st.builds(
        lambda cmd, args: json.dumps({"v": 1, "cmd": cmd, "args": args}).encode(),
        st.sampled_from(cmds),
        st.dictionaries(st.sampled_from(ARG_NAMES), JSON, max_size=4),
    )
    any_json = JSON.map(lambda o: json.dumps(o).encode())
    odd = st.sampled_from(
        [
            b"",
            b"\xff\xfe\x00",
            b"[" * 20000 + b"]" * 20000,
            b'{"v":1,"cmd":"arm","args":[]}',
            b'{"v":1,"cmd":"nudge","args":{"delta_m":1e999}}',
            b"x" * 70000,
            b'{"v":1,"cmd":"hold","args":{"depth_m":' + b"9" * 5000 + b"}}",
        ]
    )
    return st.one_of(valid, valid, any_json, st.binary(max_size=200), odd)


def test_thousands_of_random_requests_each_get_a_reply_and_both_processes_keep_running(tmp_path) -> None:
    sim = SimProcess(vehicle_id="fz", seed=9).start()
    endpoint = free_endpoint()
    replies = {"loop": 0, "sim": 0}
    try:
        with (
            open_session(listen=[endpoint], connect=[sim.endpoint]) as session,
            loop_against(
                sim.endpoint,
                "fz",
                None,
                trajectory="hold:0.3",
                stale_after_s=1.0,
                operator=ZenohOperatorPort(session, "fz"),
            ) as loop,
            open_session(connect=[endpoint, sim.endpoint]) as fuzzer,
        ):
            assert loop.arm_when_ready(15.0)[0]
            runner = LoopThread(loop).start()
            wait_for(
                lambda: list(
                    fuzzer.get(wire.key("fz", wire.LOOP_COMMAND), payload=wire.encode_request("status"), timeout=2.0)
                ),
                20.0,
            )

            def one(target: str, key: str, payload: bytes) -> None:
                got = list(fuzzer.get(key, payload=payload, timeout=10.0))
                assert len(got) == 1 and got[0].ok is not None, (target, payload[:200])
                reply = wire.decode_json(got[0].ok.payload.to_bytes())
                assert isinstance(reply.get("ok"), bool) and isinstance(reply.get("reason", ""), str)
                replies[target] += 1

            @settings(max_examples=2000, deadline=None, suppress_health_check=list(HealthCheck), database=None)
            @given(_request(LOOP_CMDS))
            def fuzz_loop(payload: bytes) -> None:
                one("loop", wire.key("fz", wire.LOOP_COMMAND), payload)

            @settings(max_examples=800, deadline=None, suppress_health_check=list(HealthCheck), database=None)
            @given(_request(list(wire.SIM_ADMIN_COMMANDS)))
            def fuzz_sim(payload: bytes) -> None:
                one("sim", wire.key("fz", wire.SIM_ADMIN), payload)

            fuzz_loop()
            fuzz_sim()
            assert runner.thread.is_alive() and runner.error is None, "the loop stopped"
            assert sim.proc is not None and sim.proc.poll() is None, "the simulator stopped"
            # still controllable: e-stop, then a status answer
            assert wire.decode_json(
                list(fuzzer.get(wire.key("fz", wire.LOOP_COMMAND), payload=wire.encode_request("estop"), timeout=5.0))[
                    0
                ].ok.payload.to_bytes()
            )["ok"]
            late_max_us = loop.stats.max_late_us
            runner.stop()
    finally:
        sim.stop()
    print(f"fuzz: {replies} replies; the loop's worst tick lateness meanwhile {late_max_us / 1e3:.1f} ms")
    assert replies["loop"] >= 2000 and replies["sim"] >= 800
    random.seed(0)
