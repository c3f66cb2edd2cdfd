"""``groundstation bench --out DIR``: every performance figure in one ``bench.json``, each beside its anchor.

A figure alone does not travel between machines (or between two hours of one
busy machine); its ratio to an anchor measured in the same run does. So every
figure is measured interleaved with its anchor (``groundstation.bench.anchors``:
anchor, figure, anchor, figure ..., ``--rounds`` pairs) and written with it:
``anchors`` holds the anchors, ``ratios`` every figure over its anchor, ``machine``
what it ran on (CPU, cores, load average at start and end, Python, packages).

Shape (docs/design.md §10), medians and tails in microseconds:

- ``step_us``: controller step cost, p50/p99 of ``pd_1dof``, ``rpd_1dof``, ``rpd_6dof``;
- ``tick_us``: the control loop's tick in process, back to back, from its start to the
  command's send (``compute``) and without the send (``whole``), on ``--axes z`` and
  ``all``, compiled and with ``GROUNDSTATION_JIT=0`` (``python``, a subprocess of the same
  run), ``ratio`` compiled over Python; ``study_cpu_s``: CPU seconds of one study run per
  controller, the same two ways (``groundstation.bench.tick_cost``);
- ``loop``: lateness of the real-time control loop against the real-time
  simulator over zenoh at 100, 500 and 1000 Hz (``p50_late_us``, ``p99_late_us``,
  ``max_late_us``, ``missed``, ``ticks``), ``BENCH_LOOP_S`` seconds each
  (10 s; ``--loop-seconds 60`` for longer cells), plus
  ``1000_spin200us`` (the same with a 200 us busy-wait before each deadline);
  the process asks for timer slack 1 ns, SCHED_FIFO and, for the whole run (anchors
  too), a 0 us CPU wake-up latency (``drivers.host.realtime.WakeupLatencyRequest``, as
  ``groundstation run --realtime`` holds it; ``tuning`` says what it got;
  ``anchors.work_after_sleep_us`` is what waking costs, ``held`` and ``without`` it);
- ``latency_us.zenoh``: simulator publishes telemetry seq N -> receives the
  command computed from N, measured by the simulator, with the loop in
  lockstep so the figure is the pipeline's latency, not the scheduling phase
  (the loop ticks on the sample, on zenoh's receiving thread: ``runtime.running.OnSample``);
  ``hops`` is the loop's side of it per tick (``receive``: zenoh's callback -> the
  tick starts; ``compute``: -> the command's send; ``send``: encoding and put;
  ``after_send``: the record and status, off the path) and ``breakdown`` the p50
  split into those hops and ``outside_loop`` (the rest: the simulator and zenoh
  both ways), each over the bare round trip's p50; ``zenoh_rtt_paced`` is the same
  round trip with the product's idle time between messages (``gap_us``: the
  figure cell's wall time per tick minus its latency, the simulator's physics),
  so both ends' threads sleep and wake per message as the product's do
  (``ratio_paced``, ``breakdown_paced``); ``responder`` is the same simulator
  answered by a minimal decode -> zero command -> put responder
  (``anchors.zenoh_responder``: the pipeline with no tick, ``ratio_vs_responder``
  the tick's cost on it); ``without_wakeup_request`` one more pair (round trip,
  latency) with the run's PM QoS request released (``with_over_without``);
- ``latency_us.mavlink_udp``: the same over MAVLink/UDP (direct);
- ``trajectory_load``: a 23 MB waypoint file loaded mid-run (``set_reference``) into the
  loop as ``groundstation run`` starts it, with and without ``--realtime``, beside the same
  run's unloaded window (``groundstation.bench.trajectory_load``: ``missed_minus_unloaded``,
  ``failsafes``, ``set_point_kept`` per run and the worst of each mode; 1.5 MB with ``--quick``);
- ``rtf``: simulated seconds per wall second, ``lockstep_zenoh`` and ``inproc`` (the
  simulator alone; ``kernels`` names what steps it, ``inproc_python`` is the same
  with the pure-Python stepping, in the same run), ``lockstep_loop_zenoh`` (the loop
  in lockstep over zenoh) and ``inproc_loop`` (the loop on the simulator in this
  process, ``InProcessLink``).

Anchors and ratios: ``loop[rate].bare`` / ``anchors.bare_loop`` and
``loop[rate].ratio`` / ``ratios.loop_vs_bare`` (the bare loop on the same ticker
with the simulator running, p50/p99/max and extra missed ticks);
``latency_us.zenoh.zenoh_rtt`` / ``anchors.zenoh_rtt_us`` (a bare zenoh round trip
between two processes with the product's session settings);
``latency_us.mavlink_udp.udp_rtt`` / ``anchors.udp_rtt_us`` (a bare pymavlink UDP
round trip); ``anchors.cpu_work_us`` (fixed pure-Python arithmetic) for the step
costs; ``ratios.rtf`` (the loop's rtf over the simulator's alone, the compiled
simulator's over the pure-Python one); ``tui``
(``bench_tui``: the loop at 100 Hz with and without the TUI) and ``memory``.

Speed is measured here, never asserted in tests.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

from drivers.host.realtime import WakeupLatencyRequest
from drivers.zenoh.link import ZenohLink
from drivers.zenoh.session import open_session
from groundstation.analysis.progress import Progress
from groundstation.bench.anchors import (
    cpu_shares,
    cpu_times,
    cpu_work,
    machine,
    work_after_sleep,
    zenoh_responder,
    zenoh_rtt,
)
from groundstation.bench.loop_lateness import armed_loop, interleaved, median_cells, ratios
from groundstation.config.gains import controller_factory
from groundstation.config.load import load_vehicle
from groundstation.control.interface import PoseMeasurement
from groundstation.core.percentiles import percentile, percentiles
from groundstation.core.types import DepthReference, PoseReference
from groundstation.launch.sim_process import SimProcess, sim_admin
from groundstation.runtime.loop import ControlLoop, LoopConfig
from groundstation.runtime.timing import freeze_gc, tune_process

BENCH_LOOP_S = 10.0
LOOP_CELLS = ((100, 0.0, "100"), (500, 0.0, "500"), (1000, 0.0, "1000"), (1000, 200.0, "1000_spin200us"))
"""(rate Hz, pre-deadline spin us, label) of the loop cells."""


def _percentiles(samples_us: list[float]) -> dict[str, float]:
    p50, p99 = percentiles(samples_us, 50, 99)
    return {"p50": p50, "p99": p99}


def bench_steps(n: int = 20000) -> dict[str, dict[str, float]]:
    """Per-step cost of the controllers on the leonard preset (perf_counter_ns per call)."""
    from groundstation.control.laws.law_controllers import make_six_dof_controller

    params = load_vehicle("leonard")
    make, _ = controller_factory(params, "leonard", None)
    out: dict[str, dict[str, float]] = {}
    ref = PoseReference.heave(DepthReference(0.3, 0.01, 0.0))
    for name in ("pd", "rpd"):
        ctrl = make(name, None)
        ctrl.reset(PoseMeasurement.heave(0.2, 0.0), None)
        times = []
        for k in range(n):
            meas = PoseMeasurement.heave(0.2 + 1e-4 * (k % 7), 0.001 * (k % 5 - 2))
            t0 = time.perf_counter_ns()
            ctrl.step(meas, ref, 0.01)
            times.append((time.perf_counter_ns() - t0) / 1e3)
        out[f"{name}_1dof"] = _percentiles(times)
    meas6 = PoseMeasurement((0.1, -0.2, 0.3, 0.02, -0.03, 0.5), (0.01, 0.0, 0.02, 0.0, 0.01, -0.01))
    ref6 = PoseReference((0.12, -0.18, 0.31, 0.0, 0.0, 0.45), (0.01, 0.0, 0.01, 0.0, 0.0, 0.02))
    for label, _axes, six in (
        ("rpd_z_6dof", "z", make_six_dof_controller(params, axes="z")),
        ("rpd_zyaw", "z,yaw", make("rpd", None, "z,yaw")),
        ("rpd_4dof", "z,roll,pitch,yaw", make("rpd", None, "z,roll,pitch,yaw")),
        ("rpd_6dof", "all", make("rpd", None, "all")),
    ):
        six.reset(meas6, None)
        times = []
        for _ in range(n // 4):
            t0 = time.perf_counter_ns()
            six.step(meas6, ref6, 0.01)
            times.append((time.perf_counter_ns() - t0) / 1e3)
        out[label] = _percentiles(times)
    return out


def step_ratios(steps: dict[str, dict[str, float]]) -> dict[str, float]:
    """Multi-axis RPD step p50 over the 1-axis ones of the same run: the heave law the loop runs for
    ``--axes z`` (``rpd_1dof``), and the same six-axis path on z alone (``rpd_z_6dof``)."""
    one, path = steps["rpd_1dof"]["p50"], steps["rpd_z_6dof"]["p50"]
    return {
        "rpd_4dof_vs_1dof": steps["rpd_4dof"]["p50"] / one,
        "rpd_6dof_vs_1dof": steps["rpd_6dof"]["p50"] / one,
        "rpd_4dof_vs_z_6dof": steps["rpd_4dof"]["p50"] / path,
        "rpd_6dof_vs_z_6dof": steps["rpd_6dof"]["p50"] / path,
    }


def bench_loop(
    rate_hz: float, seconds: float, spin_us: float = 0.0, axes: str = "z", keep_samples: bool = False
) -> dict[str, Any]:
    """The real-time loop at ``rate_hz`` on ``axes`` against a real-time simulator process over zenoh."""
    with armed_loop(rate_hz, spin_us, axes) as loop:
        loop.stats = type(loop.stats)()
        freeze_gc()
        s = loop.run(loop.t_s + seconds)
    out: dict[str, Any] = {
        "p50_late_us": s.p50_late_us,
        "p99_late_us": s.p99_late_us,
        "max_late_us": s.max_late_us,
        "missed": s.missed,
        "ticks": s.ticks,
    }
    if keep_samples:
        out["samples"] = loop.stats.samples()
    return out


def bench_loop_axes(seconds: float, rate_hz: float = 100.0, rounds: int = 4) -> dict[str, Any]:
    """Loop lateness at ``rate_hz`` with ``z,roll,pitch,yaw`` against ``z``, interleaved in the same run
    (z, 4-axis, z, 4-axis, ...; ``rounds`` cells of ``seconds / rounds`` each) so that a change of machine
    load hits both; the percentiles are over each configuration's pooled ticks."""
    cells: dict[str, list[dict[str, Any]]] = {"z": [], "z,roll,pitch,yaw": []}
    for _ in range(rounds):
        for axes in cells:
            cells[axes].append(bench_loop(rate_hz, seconds / rounds, axes=axes, keep_samples=True))
    out: dict[str, Any] = {}
    for a, runs in cells.items():
        pooled = [x for c in runs for x in c.pop("samples")]
        out[a] = {
            "p99_late_us": percentile(pooled, 99),
            "p50_late_us": percentile(pooled, 50),
            "max_late_us": max(c["max_late_us"] for c in runs),
            "missed": sum(c["missed"] for c in runs),
            "ticks": sum(c["ticks"] for c in runs),
        }
    out["p99_ratio"] = out["z,roll,pitch,yaw"]["p99_late_us"] / out["z"]["p99_late_us"]
    return out


class _TimedLoop(ControlLoop):
    """The control loop, noting per lockstep tick where the latency goes on its side, on the link's
    monotonic clock: ``receive`` (the sample's arrival in zenoh's callback -> the tick starts: decoding,
    checks and, without the on-sample tick, the hand-off to the loop thread), ``compute`` (the tick's
    start -> the command's ``send``: operator requests, estimate, reference, law, allocation), ``send``
    (encoding and ``put``) and ``after_send`` (the record and the status: off the latency path).
    ``handoff_s`` and ``tick_s`` are the older split (receive; the whole tick)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.hops: dict[str, list[float]] = {k: [] for k in ("receive", "compute", "send", "after_send")}
        self.handoff_s, self.tick_s = self.hops["receive"], []
        self._send_s = (math.nan, math.nan)
        link_send = self.link.send

        def timed_send(command: Any) -> None:
            t0 = time.monotonic()
            link_send(command)
            self._send_s = (t0, time.monotonic())

        self.link.send = timed_send  # type: ignore[method-assign]

    def clear_hops(self) -> None:
        for hop in self.hops.values():
            hop.clear()
        self.tick_s.clear()

    def tick(self, telemetry: Any, now_s: float, late_us: float = 0.0) -> Any:
        t0 = time.monotonic()
        record = super().tick(telemetry, now_s, late_us)
        t1 = time.monotonic()
        if telemetry is not None:
            sent0, sent1 = self._send_s
            for hop, dt in (
                ("receive", t0 - telemetry.received_s),
                ("compute", sent0 - t0),
                ("send", sent1 - sent0),
                ("after_send", t1 - sent1),
            ):
                self.hops[hop].append(dt)
            self.tick_s.append(t1 - t0)
        return record


def bench_zenoh_latency(seconds: float = 10.0) -> dict[str, Any]:
    """Sample-out -> command-in latency over zenoh, measured by the simulator (loop in lockstep), with the
    loop's side of it per hop (``hops``: p50/p99 us of ``_TimedLoop``'s hops; ``loop_handoff`` and
    ``loop_tick`` as before)."""
    params = load_vehicle("leonard")
    make, names = controller_factory(params, "leonard", None)
    with SimProcess(vehicle_id="lat", seed=1, lockstep=True) as sim, open_session(connect=[sim.endpoint]) as session:
        link = ZenohLink("lat", session=session, reliable=True)
        try:
            cfg = LoopConfig(
                rate_hz=100.0,
                lockstep=True,
                controller="rpd",
                controllers=names,
                trajectory="hold:0.3",
                vehicle_id="lat",
            )
            loop = _TimedLoop(link, params, make, cfg)
            loop.arm_when_ready(10.0)
            loop.clear_hops()
            wall0 = time.perf_counter()
            loop.run(loop.t_s + seconds)
            wall = time.perf_counter() - wall0
            status = sim_admin(session, "lat", "status")["status"]
        finally:
            link.close()
    lat = status.get("latency_us", {})
    ticks = max(1, len(loop.tick_s))
    p50 = float(lat.get("p50", float("nan")))
    return {
        "p50": p50,
        "p99": float(lat.get("p99", float("nan"))),
        "gap_us": max(0.0, wall / ticks * 1e6 - p50) if math.isfinite(p50) else 0.0,
        "rtf": seconds / wall,
        "loop_handoff": _percentiles([x * 1e6 for x in loop.handoff_s]),
        "loop_tick": _percentiles([x * 1e6 for x in loop.tick_s]),
        "hops": {k: _percentiles([x * 1e6 for x in v]) for k, v in loop.hops.items()},
    }


LATENCY_HOPS = ("receive", "compute", "send")
"""The loop's hops on the sample -> command path (``after_send`` is off it)."""


def latency_breakdown(lat: dict[str, Any], rtt: dict[str, Any]) -> dict[str, Any]:
    """Where the p50 latency goes, each part in us and over the bare round trip's p50: the loop's hops
    (medians over the cells of each hop's p50) and ``outside_loop``, the p50 latency minus them (the
    simulator's encoding and its command callback, and zenoh both ways: what the round trip also has).
    A difference of medians, not the median of per-sample differences: read it as a split, not a
    distribution."""
    a = float(rtt["p50"])
    parts = {hop: float(lat["hops"][hop]["p50"]) for hop in LATENCY_HOPS}
    parts["outside_loop"] = float(lat["p50"]) - sum(parts.values())
    out: dict[str, Any] = {k: {"p50_us": v, "vs_rtt_p50": v / a if a > 0 else None} for k, v in parts.items()}
    out["after_send"] = {"p50_us": float(lat["hops"]["after_send"]["p50"]), "on_path": False}
    return out


def bench_inproc_loop(seconds: float = 10.0) -> float:
    """rtf of the control loop on the simulator in this process (``InProcessLink``, lockstep, RPD)."""
    from sim_vehicle.inproc import InProcessLink
    from sim_vehicle.scenario import load_scenario

    params = load_vehicle("leonard")
    make, names = controller_factory(params, "leonard", None)
    link = InProcessLink(params, load_scenario("nominal"), seed=1)
    cfg = LoopConfig(
        rate_hz=100.0, lockstep=True, controller="rpd", controllers=names, trajectory="paper", vehicle_id="bench"
    )
    loop = ControlLoop(link, params, make, cfg, truth_depth=link.truth_depth, clock=link.clock)
    ok, reason = loop.arm_when_ready(10.0)
    if not ok:
        raise RuntimeError(f"bench in-process loop: could not arm: {reason}")
    wall0 = time.perf_counter()
    loop.run(loop.t_s + seconds)
    return seconds / (time.perf_counter() - wall0)


def bench_steps_anchored(n: int, rounds: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """Controller step cost interleaved with the ``cpu_work`` anchor (A F A F ...): (``step_us``,
    each the median over rounds of the cells' p50/p99; the anchor, the same over its cells)."""
    cells, anchors = [], []
    for _ in range(rounds):
        anchors.append(cpu_work())
        cells.append(bench_steps(n // rounds))
    steps = {name: median_cells([c[name] for c in cells]) for name in cells[0]}
    return steps, median_cells(anchors)


def bench_zenoh_anchored(
    seconds: float, rounds: int, rtt_n: int, wakeup: WakeupLatencyRequest | None = None
) -> dict[str, Any]:
    """``latency_us.zenoh`` interleaved with its anchors (A F A F ...): the medians of the cells' p50/p99
    (``rtf`` the median lockstep rtf); ``zenoh_rtt`` the bare round trip's, ``ratio``; ``zenoh_rtt_paced``
    (``ratio_paced``); ``responder`` the same simulator answered with no tick (``anchors.zenoh_responder``),
    ``ratio_vs_responder``. With ``wakeup`` held, ``without_wakeup_request`` is one more pair (the bare
    round trip and the loop's latency) with the request released for it: what the request is worth."""
    cells, anchors, paced, responders = [], [], [], []
    for _ in range(rounds):
        anchors.append(zenoh_rtt(rtt_n))
        cells.append(bench_zenoh_latency(seconds / rounds))
        paced.append(zenoh_rtt(rtt_n, gap_s=cells[-1]["gap_us"] * 1e-6))
        paced[-1]["gap_us"] = cells[-1]["gap_us"]
        responders.append(zenoh_responder(max(1.0, seconds / rounds)))
    out = median_cells(cells, ("p50", "p99", "rtf", "gap_us"))
    for part in ("loop_handoff", "loop_tick"):
        out[part] = median_cells([c[part] for c in cells])
    out["hops"] = {hop: median_cells([c["hops"][hop] for c in cells]) for hop in cells[0]["hops"]}
    out["zenoh_rtt"] = median_cells(anchors)
    out["ratio"] = ratios(out, out["zenoh_rtt"])
    out["zenoh_rtt_paced"] = median_cells(paced, ("p50", "p99", "gap_us"))
    out["ratio_paced"] = ratios(out, out["zenoh_rtt_paced"])
    out["responder"] = median_cells(responders)
    out["ratio_vs_responder"] = ratios(out, out["responder"])
    out["breakdown"] = latency_breakdown(out, out["zenoh_rtt"])
    out["breakdown_paced"] = latency_breakdown(out, out["zenoh_rtt_paced"])
    out["rounds"] = [
        {"zenoh_rtt": a, "latency": c, "zenoh_rtt_paced": p, "responder": r}
        for a, c, p, r in zip(anchors, cells, paced, responders)
    ]
    if wakeup is not None and wakeup.held:
        with wakeup.released():
            rtt, lat = zenoh_rtt(rtt_n), bench_zenoh_latency(seconds / rounds)
        out["without_wakeup_request"] = {
            "p50": lat["p50"],
            "p99": lat["p99"],
            "zenoh_rtt": rtt,
            "ratio": ratios(lat, rtt),
            "with_over_without": {q: out[q] / lat[q] for q in ("p50", "p99")},
        }
    return out


def wakeup_effect(wakeup: WakeupLatencyRequest, n: int) -> dict[str, Any]:
    """``anchors.work_after_sleep_us``: ``work_after_sleep`` as the run is (``held`` or ``without``
    the wake-up request) and, when the request is held, once more with it released for the cell."""
    if not wakeup.held:
        return {"without": work_after_sleep(n)}
    held = work_after_sleep(n)
    with wakeup.released():
        released = work_after_sleep(n)
    return {"held": held, "without": released}


def bench_loop_rates(seconds: float, rounds: int) -> dict[str, Any]:
    """``loop``: each rate's figure (the loop) with its anchor (``bare``) and ``ratio`` beside it."""
    out: dict[str, Any] = {}
    for rate, spin_us, label in LOOP_CELLS:
        cell = interleaved(float(rate), seconds, rounds, spin_us)
        out[label] = {
            **{k: v for k, v in cell["loop"].items() if k != "cells"},
            "bare": cell["bare"],
            "ratio": cell["ratio"],
            "rounds": cell["rounds"],
        }
        print(f"loop {label}:", json.dumps({k: v for k, v in out[label].items() if k != "rounds"}), flush=True)
    return out


def collect_ratios(result: dict[str, Any]) -> dict[str, Any]:
    """The ``ratios`` block: every figure over its anchor of the same run (docs/design.md §10)."""
    loop, lat, rtf = result["loop"], result["latency_us"], result["rtf"]
    r: dict[str, Any] = {"step": step_ratios(result["step_us"])}
    cpu = result["anchors"]["cpu_work_us"]["p50"]
    r["step_p50_vs_cpu_work"] = {k: v["p50"] / cpu for k, v in result["step_us"].items()}
    r["loop_vs_bare"] = {label: loop[label]["ratio"] for *_, label in LOOP_CELLS}
    r["loop_p99_vs_bare"] = {label: loop[label]["ratio"]["p99"] for label in r["loop_vs_bare"]}
    r["loop_missed_minus_bare"] = {label: loop[label]["ratio"]["missed_minus_bare"] for label in r["loop_vs_bare"]}
    r["loop_p99_4dof_vs_z"] = loop["axes"]["p99_ratio"]
    r["zenoh_latency_vs_rtt"] = lat["zenoh"]["ratio"]
    r["zenoh_latency_p50_vs_rtt"] = lat["zenoh"]["ratio"]["p50"]
    if "ratio_paced" in lat["zenoh"]:
        r["zenoh_latency_vs_paced_rtt"] = lat["zenoh"]["ratio_paced"]
    if "ratio_vs_responder" in lat["zenoh"]:
        r["zenoh_latency_vs_responder"] = lat["zenoh"]["ratio_vs_responder"]
    if "without_wakeup_request" in lat["zenoh"]:
        r["zenoh_latency_with_over_without_wakeup_request"] = lat["zenoh"]["without_wakeup_request"][
            "with_over_without"
        ]
    if "breakdown" in lat["zenoh"]:
        r["zenoh_latency_parts_vs_rtt_p50"] = {
            k: v["vs_rtt_p50"] for k, v in lat["zenoh"]["breakdown"].items() if "vs_rtt_p50" in v
        }
    mav = lat.get("mavlink_udp", {})
    if "ratio" in mav:
        r["mavlink_latency_vs_udp_rtt"] = mav["ratio"]
    if "ratio_paced" in mav:
        r["mavlink_latency_vs_paced_udp_rtt"] = mav["ratio_paced"]
    r["rtf"] = {
        "inproc_loop_vs_plant": rtf["inproc_loop"] / rtf["inproc"],
        "inproc_vs_python": rtf["inproc"] / rtf["inproc_python"] if rtf.get("inproc_python") else None,
        "lockstep_loop_vs_minimal_client": rtf["lockstep_loop_zenoh"] / rtf["lockstep_zenoh"],
    }
    if "tui" in result:
        r["tui"] = result["tui"]["ratio"]
    if "tick_us" in result:
        r["tick_compiled_vs_python"] = result["tick_us"]["ratio"]
        r["study_cpu_compiled_vs_python"] = result["study_cpu_s"]["ratio"]
    if "trajectory_load" in result:
        r["trajectory_load_missed_minus_unloaded"] = {
            mode: worst["missed_minus_unloaded"] for mode, worst in result["trajectory_load"]["worst"].items()
        }
    return r


QUICK_WAYPOINT_ROWS = 100_000
"""Rows of the trajectory-load file with ``--quick`` (1.5 MB instead of 23 MB)."""

BENCH_PARTS = 9
"""The parts ``run_bench`` measures (steps, the tick, loop rates, axes, zenoh, MAVLink, trajectory load, rtf,
TUI), one progress unit each."""


def run_bench(out_dir: Path, loop_seconds: float, quick: bool, rounds: int = 2, tui: bool = True) -> dict[str, Any]:
    """Gather every figure beside its anchor, measured interleaved in this run; write ``bench.json``
    (progress with an ETA on standard error)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with Progress("bench", BENCH_PARTS, "parts") as progress:
        result = _run_bench(loop_seconds, quick, rounds, tui, progress, out_dir)
    (out_dir / "bench.json").write_text(json.dumps(result, indent=2))
    return result


def _run_bench(
    loop_seconds: float, quick: bool, rounds: int, tui: bool, progress: Progress, out_dir: Path
) -> dict[str, Any]:
    tuning = tune_process(realtime=True)
    wakeup = WakeupLatencyRequest(0)  # held for the whole run: anchors and figures alike
    if wakeup.acquire().startswith("cpu_dma_latency="):
        tuning.append(wakeup.status)
    try:
        return _run_bench_parts(loop_seconds, quick, rounds, tui, progress, tuning, wakeup, out_dir)
    finally:
        wakeup.close()


def _run_bench_parts(
    loop_seconds: float,
    quick: bool,
    rounds: int,
    tui: bool,
    progress: Progress,
    tuning: list[str],
    wakeup: WakeupLatencyRequest,
    out_dir: Path,
) -> dict[str, Any]:
    result: dict[str, Any] = {"tuning": tuning, "machine": machine(), "anchors": {}}
    cpu0, wall0 = cpu_times(), time.monotonic()
    rounds = max(1, rounds)
    print("tuning:", ",".join(tuning) or "none", "machine:", json.dumps(result["machine"]), flush=True)
    result["anchors"]["work_after_sleep_us"] = wakeup_effect(wakeup, 100 if quick else 1000)
    print("work_after_sleep_us:", json.dumps(result["anchors"]["work_after_sleep_us"]), flush=True)
    result["step_us"], result["anchors"]["cpu_work_us"] = bench_steps_anchored(5000 if quick else 20000, rounds)
    print(
        "step_us:",
        json.dumps(result["step_us"]),
        "cpu_work_us:",
        json.dumps(result["anchors"]["cpu_work_us"]),
        flush=True,
    )
    progress.advance()
    from groundstation.bench.tick_cost import bench_tick

    result.update(bench_tick(ticks=1000 if quick else 5000, study_s=10.0 if quick else 70.0))
    print("tick_us:", json.dumps(result["tick_us"]["ratio"]), "study_cpu_s:", json.dumps(result["study_cpu_s"]))
    progress.advance()
    result["loop"] = bench_loop_rates(loop_seconds, rounds)
    result["anchors"]["bare_loop"] = {label: result["loop"][label]["bare"] for *_, label in LOOP_CELLS}
    progress.advance()
    result["loop"]["axes"] = bench_loop_axes(loop_seconds)
    print("loop axes:", json.dumps(result["loop"]["axes"]), flush=True)
    progress.advance()
    rtt_n = 500 if quick else 2000
    zen = bench_zenoh_anchored(3.0 if quick else 10.0, rounds, rtt_n, wakeup)
    result["latency_us"] = {"zenoh": {k: v for k, v in zen.items() if k != "rtf"}}
    result["anchors"]["zenoh_rtt_us"] = zen["zenoh_rtt"]
    result["anchors"]["zenoh_responder_us"] = zen["responder"]
    progress.advance()
    try:
        from groundstation.bench.mavlink_latency import bench_mavlink_latency

        mav = bench_mavlink_latency(seconds=3.0 if quick else 10.0, rounds=rounds, rtt_n=rtt_n)
        result["latency_us"]["mavlink_udp"] = mav
        result["anchors"]["udp_rtt_us"] = mav["udp_rtt"]
    except ImportError as err:
        result["latency_us"]["mavlink_udp"] = {"error": str(err)}
    progress.advance()
    print(
        "latency_us:",
        json.dumps({k: {kk: vv for kk, vv in v.items() if kk != "rounds"} for k, v in result["latency_us"].items()}),
        flush=True,
    )
    from groundstation.bench.trajectory_load import ROWS_23MB, bench_trajectory_load

    result["trajectory_load"] = bench_trajectory_load(
        out_dir, rounds=1 if quick else rounds, rows=QUICK_WAYPOINT_ROWS if quick else ROWS_23MB
    )
    print("trajectory_load:", json.dumps(result["trajectory_load"]["worst"]), flush=True)
    progress.advance()
    from sim_vehicle.bench import bench_rtf

    result["rtf"] = bench_rtf(quick=quick)
    result["rtf"]["lockstep_loop_zenoh"] = zen["rtf"]
    result["rtf"]["inproc_loop"] = bench_inproc_loop(3.0 if quick else 10.0)
    print("rtf:", json.dumps(result["rtf"]), flush=True)
    progress.advance()
    if tui:
        from groundstation.bench.tui_cost import bench_tui

        result["tui"] = bench_tui(cell_s=2.0 if quick else 10.0, rounds=rounds)
        result["memory"] = result["tui"].pop("memory")
        print("tui:", json.dumps({k: v for k, v in result["tui"].items() if k != "rounds"}), flush=True)
    progress.advance()
    result["ratios"] = collect_ratios(result)
    result["machine"]["loadavg_end"] = list(os.getloadavg())
    result["machine"]["cpu_shares"] = cpu_shares(cpu0, cpu_times())
    result["machine"]["bench_wall_s"] = time.monotonic() - wall0
    print("ratios:", json.dumps(result["ratios"]), flush=True)
    return result


def run_from_args(args: argparse.Namespace) -> int:
    """CLI entry."""
    loop_s = getattr(args, "loop_seconds", None) or (2.0 if args.quick else BENCH_LOOP_S)
    try:
        run_bench(
            Path(args.out),
            loop_s,
            args.quick,
            rounds=getattr(args, "rounds", None) or 2,
            tui=not getattr(args, "no_tui", False),
        )
    except RuntimeError as err:
        print(f"groundstation bench: {err}", file=sys.stderr)
        return 2
    print(f"bench: {Path(args.out) / 'bench.json'}")
    return 0
