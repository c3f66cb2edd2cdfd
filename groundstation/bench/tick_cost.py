"""The control tick's cost, compiled and interpreted, and a study run's CPU time (``bench.json`` ``tick_us``,
``study_cpu_s``).

``tick``: the loop (RPD, lockstep on the shipped simulator in this process) ticks back to
back; each tick is timed from its start to the command's send (``compute``: the operator
drain, the checks, the estimate, the reference, the law and the allocation: the sample ->
command path) and to its end without the send (``whole``: the record and the rest of the
bookkeeping too; the in-process simulator steps inside the send),
on the 1-axis path (``--axes z``, the heave view) and on ``--axes all`` (the earth-frame
view, a position fix). The same is measured with ``GROUNDSTATION_JIT=0`` (the pure-Python
tick, in a subprocess of the same run: ``python``), and ``ratio`` is compiled over Python.

``study``: the CPU seconds of study runs (``analysis.runs.fly_inproc``: 70 s of the
disturbed case, leonard, each controller of the study), compiled and with
``GROUNDSTATION_JIT=0`` (which interprets the simulator's kernels too), in the same run.

Percentiles are over the ticks of each cell; medians and p99 in microseconds.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from typing import Any

from groundstation.core import jit
from groundstation.runtime.timing import percentile

AXES_CASES = (("z", "nominal", "paper"), ("all", "current_station", "hold"))
"""(axes, scenario, trajectory) of the tick cells: the heave view, and the earth-frame view with a fix."""

STUDY_CONTROLLERS = ("pd", "rpd", "pid", "adrc")


def tick_cost(axes: str, scenario: str, trajectory: str, ticks: int) -> dict[str, Any]:
    """p50/p99 of one loop's ``compute`` and ``whole`` tick, us, over ``ticks`` warm ticks."""
    from groundstation.config.gains import controller_factory
    from groundstation.config.load import load_vehicle
    from groundstation.runtime.loop import ControlLoop, LoopConfig
    from sim_vehicle.inproc import InProcessLink
    from sim_vehicle.scenario import load_scenario

    params = load_vehicle("leonard")
    make, names = controller_factory(params, "leonard", None)
    link = InProcessLink(params, load_scenario(scenario), seed=1)
    cfg = LoopConfig(lockstep=True, controller="rpd", controllers=names, trajectory=trajectory, axes=axes)
    loop = ControlLoop(link, params, make, cfg, clock=link.clock)
    ok, reason = loop.arm_when_ready(10.0)
    if not ok:
        raise RuntimeError(f"tick cost, axes {axes}: could not arm: {reason}")
    loop.run(1.0)  # warm: caches, the observer engaged
    sent = [0, 0]
    send = link.send

    def timed_send(command: Any) -> None:
        sent[0] = time.perf_counter_ns()
        send(command)  # the in-process simulator steps its physics here: not the tick's cost
        sent[1] = time.perf_counter_ns()

    link.send = timed_send  # type: ignore[method-assign]
    compute, whole = [], []
    for _ in range(ticks):
        sample = link.wait_newer(loop._lockstep_seq, 1.0)
        t0 = time.perf_counter_ns()
        loop.tick(sample, loop.clock())
        t1 = time.perf_counter_ns()
        loop._lockstep_seq = sample.seq if sample is not None else loop._lockstep_seq
        compute.append((sent[0] - t0) / 1e3)
        whole.append((t1 - t0 - (sent[1] - sent[0])) / 1e3)
    if loop.safety.state.value != "ARMED":
        raise RuntimeError(f"tick cost, axes {axes}: the loop left ARMED ({loop.safety.reason})")
    return {"compute": _p(compute), "whole": _p(whole), "ticks": ticks}


def _p(values: list[float]) -> dict[str, float]:
    return {"p50": percentile(values, 50), "p99": percentile(values, 99)}


def tick_cells(ticks: int) -> dict[str, Any]:
    """``tick_cost`` of every ``AXES_CASES`` entry, by axes."""
    return {axes: tick_cost(axes, scenario, trajectory, ticks) for axes, scenario, trajectory in AXES_CASES}


def study_cpu(duration_s: float = 70.0) -> dict[str, float]:
    """CPU seconds of one study run per controller (``fly_inproc``, leonard, disturbed, seed 1)."""
    from groundstation.analysis.runs import RunSpec, fly_inproc

    fly_inproc(RunSpec("leonard", "nominal", "rpd", 1, duration_s=2.0))  # imports and kernels
    out = {}
    for controller in STUDY_CONTROLLERS:
        t0 = time.process_time()
        fly_inproc(RunSpec("leonard", "disturbed", controller, 1, duration_s=duration_s))
        out[controller] = time.process_time() - t0
    return out


def _interpreted(what: str, arg: float) -> dict[str, Any]:
    """``what`` ("ticks" or "study") run with ``GROUNDSTATION_JIT=0`` in a subprocess."""
    code = (
        "import json, sys; from groundstation.bench import tick_cost as t; "
        f"print(json.dumps(t.tick_cells({int(arg)}) if {what!r} == 'ticks' else t.study_cpu({arg})))"
    )
    env = {**os.environ, jit.ENV: "0"}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=1800)
    if done.returncode != 0:
        raise RuntimeError(f"the pure-Python {what} cell failed: {done.stderr.strip()[-500:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def bench_tick(ticks: int = 3000, study_s: float = 70.0) -> dict[str, Any]:
    """``tick_us`` and ``study_cpu_s`` (module docstring): compiled here, interpreted in a subprocess."""
    compiled = tick_cells(ticks)
    python = _interpreted("ticks", ticks) if jit.ENABLED else compiled
    tick = {"backend": jit.BACKEND, "compiled": compiled, "python": python, "ratio": {}}
    for axes in compiled:
        tick["ratio"][axes] = {
            part: {q: compiled[axes][part][q] / python[axes][part][q] for q in ("p50", "p99")}
            for part in ("compute", "whole")
        }
    study_compiled = study_cpu(study_s)
    study_python = _interpreted("study", study_s) if jit.ENABLED else study_compiled
    study = {
        "duration_s": study_s,
        "compiled": study_compiled,
        "python": study_python,
        "ratio": {c: study_compiled[c] / study_python[c] for c in study_compiled},
    }
    return {"tick_us": tick, "study_cpu_s": study}
