"""``groundstation bench --out DIR``: every performance figure in one ``bench.json``.

Shape (design.md §10), medians and tails in microseconds:

- ``step_us``: controller step cost, p50/p99 of ``pd_1dof``, ``rpd_1dof``, ``rpd_6dof``;
- ``loop``: lateness of the real-time control loop against the real-time
  simulator over zenoh at 100, 500 and 1000 Hz (``p50_late_us``, ``p99_late_us``,
  ``max_late_us``, ``missed``, ``ticks``), ``BENCH_LOOP_S`` seconds each
  (10 s; the issue suggests 60 s — pass ``--loop-seconds 60`` for that), plus
  ``1000_spin200us`` (the same with a 200 us busy-wait before each deadline);
  the process asks for timer slack 1 ns and SCHED_FIFO (``tuning`` says what it got);
- ``latency_us.zenoh``: simulator publishes telemetry seq N -> receives the
  command computed from N, measured by the simulator, with the loop in
  lockstep so the figure is the pipeline's latency, not the scheduling phase;
- ``latency_us.mavlink_udp``: the same over MAVLink/UDP (direct);
- ``rtf``: simulated seconds per wall second, ``lockstep_zenoh`` and ``inproc`` (the
  simulator alone), ``lockstep_loop_zenoh`` (the loop in lockstep over zenoh) and
  ``inproc_loop`` (the loop on the simulator in this process, ``InProcessLink``).

Speed is measured here, never asserted in tests.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.config.load import load_vehicle
from drivers.zenoh_link import ZenohLink
from drivers.zenoh_session import open_session
from groundstation.config.gains import controller_factory
from groundstation.control.interface import PoseMeasurement
from groundstation.core.types import DepthReference, PoseReference
from groundstation.runtime.loop import ControlLoop, LoopConfig
from groundstation.launch.sim_process import SimProcess, sim_admin
from groundstation.runtime.timing import freeze_gc, percentile, tune_process
from groundstation.tools.progress import Progress

BENCH_LOOP_S = 10.0


def _percentiles(samples_us: list[float]) -> dict[str, float]:
    a = np.asarray(samples_us)
    return {"p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99))}


def bench_steps(n: int = 20000) -> dict[str, dict[str, float]]:
    """Per-step cost of the controllers on the leonard preset (perf_counter_ns per call)."""
    from groundstation.control.rpd6 import make_six_dof_controller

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
    for label, axes, six in (("rpd_z_6dof", "z", make_six_dof_controller(params, axes="z")),
                             ("rpd_zyaw", "z,yaw", make("rpd", None, "z,yaw")),
                             ("rpd_4dof", "z,roll,pitch,yaw", make("rpd", None, "z,roll,pitch,yaw")),
                             ("rpd_6dof", "all", make("rpd", None, "all"))):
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
    return {"rpd_4dof_vs_1dof": steps["rpd_4dof"]["p50"] / one, "rpd_6dof_vs_1dof": steps["rpd_6dof"]["p50"] / one,
            "rpd_4dof_vs_z_6dof": steps["rpd_4dof"]["p50"] / path,
            "rpd_6dof_vs_z_6dof": steps["rpd_6dof"]["p50"] / path}


def bench_loop(rate_hz: float, seconds: float, spin_us: float = 0.0, axes: str = "z",
               keep_samples: bool = False) -> dict[str, Any]:
    """The real-time loop at ``rate_hz`` on ``axes`` against a real-time simulator process over zenoh."""
    params = load_vehicle("leonard")
    make, names = controller_factory(params, "leonard", None)
    with SimProcess(vehicle_id="bench", seed=1) as sim, open_session(connect=[sim.endpoint]) as session:
        link = ZenohLink("bench", session=session)
        try:
            cfg = LoopConfig(rate_hz=rate_hz, controller="rpd", controllers=names, trajectory="hold:0.3",
                             vehicle_id="bench", spin_us=spin_us, axes=axes)
            loop = ControlLoop(link, params, make, cfg)
            ok, reason = loop.arm_when_ready(10.0)
            if not ok:
                raise RuntimeError(f"bench loop {rate_hz} Hz: could not arm: {reason}")
            loop.stats = type(loop.stats)()
            freeze_gc()
            s = loop.run(loop.t_s + seconds)
        finally:
            link.close()
    out: dict[str, Any] = {"p50_late_us": s.p50_late_us, "p99_late_us": s.p99_late_us,
                           "max_late_us": s.max_late_us, "missed": s.missed, "ticks": s.ticks}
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
        out[a] = {"p99_late_us": percentile(pooled, 99), "p50_late_us": percentile(pooled, 50),
                  "max_late_us": max(c["max_late_us"] for c in runs),
                  "missed": sum(c["missed"] for c in runs), "ticks": sum(c["ticks"] for c in runs)}
    out["p99_ratio"] = out["z,roll,pitch,yaw"]["p99_late_us"] / out["z"]["p99_late_us"]
    return out


def bench_zenoh_latency(seconds: float = 10.0) -> dict[str, float]:
    """Sample-out -> command-in latency over zenoh, measured by the simulator (loop in lockstep)."""
    params = load_vehicle("leonard")
    make, names = controller_factory(params, "leonard", None)
    with SimProcess(vehicle_id="lat", seed=1, lockstep=True) as sim, open_session(connect=[sim.endpoint]) as session:
        link = ZenohLink("lat", session=session, reliable=True)
        try:
            cfg = LoopConfig(rate_hz=100.0, lockstep=True, controller="rpd", controllers=names,
                             trajectory="hold:0.3", vehicle_id="lat")
            loop = ControlLoop(link, params, make, cfg)
            loop.arm_when_ready(10.0)
            wall0 = time.perf_counter()
            loop.run(loop.t_s + seconds)
            wall = time.perf_counter() - wall0
            status = sim_admin(session, "lat", "status")["status"]
        finally:
            link.close()
    lat = status.get("latency_us", {})
    return {"p50": float(lat.get("p50", float("nan"))), "p99": float(lat.get("p99", float("nan"))),
            "rtf": seconds / wall}


def bench_inproc_loop(seconds: float = 10.0) -> float:
    """rtf of the control loop on the simulator in this process (``InProcessLink``, lockstep, RPD)."""
    from sim_vehicle.inproc import InProcessLink
    from sim_vehicle.scenario import load_scenario

    params = load_vehicle("leonard")
    make, names = controller_factory(params, "leonard", None)
    link = InProcessLink(params, load_scenario("nominal"), seed=1)
    cfg = LoopConfig(rate_hz=100.0, lockstep=True, controller="rpd", controllers=names, trajectory="paper",
                     vehicle_id="bench")
    loop = ControlLoop(link, params, make, cfg, truth_depth=link.truth_depth, clock=link.clock)
    ok, reason = loop.arm_when_ready(10.0)
    if not ok:
        raise RuntimeError(f"bench in-process loop: could not arm: {reason}")
    wall0 = time.perf_counter()
    loop.run(loop.t_s + seconds)
    return seconds / (time.perf_counter() - wall0)


def run_bench(out_dir: Path, loop_seconds: float, quick: bool) -> dict[str, Any]:
    """Gather every figure; write ``bench.json``; return it (progress on standard error)."""
    with Progress("bench", BENCH_PARTS, "parts") as progress:
        result = _run_bench(loop_seconds, quick, progress)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "bench.json").write_text(json.dumps(result, indent=2))
    return result


BENCH_PARTS = 10
"""The parts ``_run_bench`` measures, one progress unit each."""


def _run_bench(loop_seconds: float, quick: bool, progress: Progress) -> dict[str, Any]:
    tuning = tune_process(realtime=True)
    result: dict[str, Any] = {"tuning": tuning, "step_us": bench_steps(5000 if quick else 20000)}
    progress.advance()
    print("tuning:", ",".join(tuning) or "none", flush=True)
    result["ratios"] = {"step": step_ratios(result["step_us"])}
    print("step_us:", json.dumps(result["step_us"]), json.dumps(result["ratios"]["step"]), flush=True)
    result["loop"] = {}
    for rate, spin_us, label in ((100, 0.0, "100"), (500, 0.0, "500"), (1000, 0.0, "1000"),
                                 (1000, 200.0, "1000_spin200us")):
        result["loop"][label] = bench_loop(float(rate), loop_seconds, spin_us)
        progress.advance()
        print(f"loop {label}:", json.dumps(result["loop"][label]), flush=True)
    result["loop"]["axes"] = bench_loop_axes(loop_seconds)
    progress.advance()
    result["ratios"]["loop_p99_4dof_vs_z"] = result["loop"]["axes"]["p99_ratio"]
    print("loop axes:", json.dumps(result["loop"]["axes"]), flush=True)
    zen = bench_zenoh_latency(3.0 if quick else 10.0)
    progress.advance()
    result["latency_us"] = {"zenoh": {"p50": zen["p50"], "p99": zen["p99"]}}
    try:
        from groundstation.tools.mavlink_bench import bench_mavlink_latency

        result["latency_us"]["mavlink_udp"] = bench_mavlink_latency(seconds=3.0 if quick else 10.0)
    except ImportError as err:
        result["latency_us"]["mavlink_udp"] = {"error": str(err)}
    progress.advance()
    print("latency_us:", json.dumps(result["latency_us"]), flush=True)
    from sim_vehicle.bench import bench_rtf

    result["rtf"] = bench_rtf(quick=quick)
    progress.advance()
    result["rtf"]["lockstep_loop_zenoh"] = zen["rtf"]
    result["rtf"]["inproc_loop"] = bench_inproc_loop(3.0 if quick else 10.0)
    progress.advance()
    print("rtf:", json.dumps(result["rtf"]), flush=True)
    return result


def run_from_args(args: argparse.Namespace) -> int:
    """CLI entry."""
    loop_s = getattr(args, "loop_seconds", None) or (2.0 if args.quick else BENCH_LOOP_S)
    try:
        run_bench(Path(args.out), loop_s, args.quick)
    except RuntimeError as err:
        print(f"groundstation bench: {err}", file=sys.stderr)
        return 2
    print(f"bench: {Path(args.out) / 'bench.json'}")
    return 0
