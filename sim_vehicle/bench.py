"""Real-time factors of the simulator, the ``rtf`` block of ``bench.json`` (docs/design.md §10).

rtf = simulated seconds per wall second.

- ``inproc``: the plant alone, in this process: 6-DOF RK4 at 1 kHz with the
  sensors and the ESC logic, a new command for every thruster every 10 ms;
  its stepping compiled when the ``[fast]`` extra is installed (``kernels``
  says which: ``numba X.Y`` or ``python``), timed after a warm-up (the
  kernels' first call loads or compiles them).
- ``inproc_python``: the same in a subprocess with ``GROUNDSTATION_JIT=0``
  (the pure-Python stepping), right after: the anchor of ``inproc`` in the
  same run (``ratios.rtf.inproc_vs_python``).
- ``lockstep_zenoh``: the real ``sim-vehicle --lockstep`` process (1 kHz
  physics, 10 ms control period) and a minimal client in this process over a
  zenoh peer link on loopback: each telemetry sample is decoded and answered
  with one command from the subscriber's callback (no hand-over to another
  thread), which advances the simulator by one period. The ground station's
  own loop in lockstep is ``rtf.lockstep_loop_zenoh`` (``groundstation.bench.suite``).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import threading
import time
from typing import Any

from drivers.host.ports import free_endpoint
from drivers.zenoh import wire
from groundstation.config.load import load_vehicle
from groundstation.core import jit
from groundstation.core.types import ThrusterCommand
from sim_vehicle.scenario import load_scenario
from sim_vehicle.simulation import Simulation

PERIOD_S = 0.01
PHYSICS_DT_S = 0.001


def _commands(k: int, n: int) -> tuple[float, ...]:
    """A smooth, bounded pattern that keeps every thruster (and so every axis) busy."""
    return tuple(0.3 * math.sin(0.05 * k + 0.7 * i) + 0.2 for i in range(n))


def rtf_inproc(vehicle: str = "leonard", scenario: str = "nominal", sim_seconds: float = 3.0, seed: int = 1) -> float:
    """Simulated seconds per wall second of the plant + sensors alone (6-DOF, 1 kHz), after a 0.1 s warm-up."""
    _fly(vehicle, scenario, 0.1, seed)
    return _fly(vehicle, scenario, sim_seconds, seed)


def rtf_inproc_python(
    vehicle: str = "leonard", scenario: str = "nominal", sim_seconds: float = 3.0, seed: int = 1
) -> float:
    """``rtf_inproc`` of the pure-Python stepping: in a subprocess with ``GROUNDSTATION_JIT=0``."""
    code = (
        f"from sim_vehicle.bench import rtf_inproc; "
        f"print(rtf_inproc({vehicle!r}, {scenario!r}, {float(sim_seconds)!r}, {int(seed)}))"
    )
    env = {**os.environ, jit.ENV: "0"}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    if done.returncode != 0:
        raise RuntimeError(f"pure-Python rtf run failed: {done.stderr.strip()[-500:]}")
    return float(done.stdout.split()[-1])


def _fly(vehicle: str, scenario: str, sim_seconds: float, seed: int) -> float:
    sim = Simulation(load_vehicle(vehicle), load_scenario(scenario), seed, PHYSICS_DT_S)
    sim.reset(depth_m=2.0)
    steps = int(round(PERIOD_S / PHYSICS_DT_S))
    periods = int(round(sim_seconds / PERIOD_S))
    t0 = time.perf_counter()
    for k in range(periods):
        sim.command(_commands(k, sim.n_thrusters), armed=True)
        sim.run(steps)
    return sim.time_s / (time.perf_counter() - t0)


def _start_simulator(endpoint: str, vehicle: str, scenario: str) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sim_vehicle.cli",
            "--lockstep",
            "--listen",
            endpoint,
            "--id",
            "bench",
            "--vehicle",
            vehicle,
            "--scenario",
            scenario,
            "--period",
            str(PERIOD_S),
            "--seed",
            "1",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    ready = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            if line.startswith("sim-vehicle ready"):
                ready.set()

    threading.Thread(target=read, daemon=True).start()
    if not ready.wait(60.0):
        proc.kill()
        raise RuntimeError(f"sim-vehicle did not start: {proc.stderr.read() if proc.stderr else ''}")
    return proc


def _admin(session: Any, cmd: str) -> bool:
    replies = list(session.get(wire.key("bench", wire.SIM_ADMIN), payload=wire.encode_request(cmd), timeout=2.0))
    return bool(replies) and replies[0].ok is not None


class _Responder:
    """Answers each telemetry sample with one command, on the subscriber's thread.

    Times the ``periods`` cycles that follow ``WARMUP`` cycles; ``wait`` returns their wall time.
    """

    WARMUP = 20

    def __init__(self, pub: Any, periods: int) -> None:
        self._pub, self._periods = pub, periods
        self._k, self._t0, self._t1 = 0, 0.0, 0.0
        self._done = threading.Event()

    def on_sample(self, sample: Any) -> None:
        k = self._k
        if k == self.WARMUP:
            self._t0 = time.perf_counter()
        if k == self.WARMUP + self._periods:  # the sample answering the last timed command
            self._t1 = time.perf_counter()
            self._done.set()
            return
        t = wire.decode_telemetry(sample.payload.to_bytes())
        u = max(-1.0, min(1.0, 0.2 + 3.0 * (0.3 - t.depth_m)))
        self._k = k + 1
        self._pub.put(wire.encode_command(ThrusterCommand(k, (0.0, 0.0, 0.0, u, u, u), t.seq, True)))

    def wait(self, timeout_s: float) -> float:
        if not self._done.wait(timeout_s):
            raise RuntimeError(f"lockstep bench stalled after {self._k} cycles")
        return self._t1 - self._t0


def rtf_lockstep_zenoh(vehicle: str = "leonard", scenario: str = "nominal", sim_seconds: float = 3.0) -> float:
    """Simulated seconds per wall second of the sim-vehicle process in lockstep over zenoh."""
    from drivers.zenoh.session import open_session

    endpoint = free_endpoint()
    proc = _start_simulator(endpoint, vehicle, scenario)
    session = open_session(connect=[endpoint])
    try:
        periods = int(round(sim_seconds / PERIOD_S))
        pub = session.declare_publisher(wire.key("bench", wire.COMMAND), express=True)
        responder = _Responder(pub, periods)
        deadline = time.monotonic() + 30.0
        while not _admin(session, "status"):
            if time.monotonic() > deadline:
                raise RuntimeError("no admin reply from sim-vehicle")
        sub = session.declare_subscriber(wire.key("bench", wire.TELEMETRY), responder.on_sample)
        try:
            _admin(session, "reset")  # publishes the starting sample now that we listen
            wall = responder.wait(10.0 + 10.0 * periods * PERIOD_S)
        finally:
            sub.undeclare()
            pub.undeclare()
        return periods * PERIOD_S / wall
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
        session.close()


def run_bench(vehicle: str = "leonard", sim_seconds: float = 3.0) -> dict[str, Any]:
    """``{"lockstep_zenoh": x, "inproc": y, "inproc_python": z, "kernels": "numba X.Y" | "python"}``
    (rtf, simulated s per wall s)."""
    return {
        "lockstep_zenoh": round(rtf_lockstep_zenoh(vehicle, sim_seconds=sim_seconds), 2),
        "inproc": round(rtf_inproc(vehicle, sim_seconds=sim_seconds), 2),
        "inproc_python": round(rtf_inproc_python(vehicle, sim_seconds=sim_seconds), 2),
        "kernels": jit.BACKEND,
    }


def bench_rtf(quick: bool = False, vehicle: str = "leonard") -> dict[str, Any]:
    """The ``rtf`` block for ``groundstation bench``: 1.5 s (quick) or 5 s of simulated time each."""
    return run_bench(vehicle, sim_seconds=1.5 if quick else 5.0)
