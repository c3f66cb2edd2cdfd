"""MAVLink latency benchmark and a headless MAVProxy router (``latency_us.mavlink_udp``).

``bench_mavlink_latency`` runs the real simulator and its MAVLink face in
their own process (lockstep, like the zenoh figure, and again in real time),
our ``MavlinkLink`` and the real control loop in lockstep with the link's samples (so each command answers the newest
sample and the figure is the pipeline's latency, not the loop's scheduling
phase). ``p50``/``p99``: measured by the face, from sending the sample's
datagram (ending with SCALED_PRESSURE2) to decoding the MANUAL_CONTROL that
answers it. ``sim_p50``/``sim_p99``: measured by the simulator, from
publishing the sample to receiving the thruster command the face made of that
MANUAL_CONTROL (so it adds the simulator's other faces and the face's mixing).
The same is measured with a MAVProxy router in between when it is installed.

On a machine with two or more CPUs the simulator (and MAVProxy) run on the
last CPU and the ground station on the others, as one would deploy them; the
result says so (``"pinned"``).

``MavproxyRouter`` starts ``mavproxy.py --master=udpin:... --out=udpout:...
--daemon --non-interactive`` with its state in a temporary directory,
``--streamrate=-1`` (so it does not override our stream rates) and no default
modules; it uses system id 255, which is why our ground station does not.
"""

from __future__ import annotations

import gc
import importlib.util
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from drivers.host.ports import free_port
from groundstation.core.percentiles import percentiles

ROUTER_STARTUP_S = 15.0


def mavproxy_available() -> tuple[bool, str]:
    """(True, "") if MAVProxy can be started headless, else (False, why not)."""
    if importlib.util.find_spec("MAVProxy") is None:
        return False, (
            "MAVProxy is not installed (headless install: pip install pyserial defusedxml "
            "pynmeagps && pip install --no-deps mavproxy)"
        )
    return True, ""


class MavproxyRouter:
    """A MAVProxy process routing ``udpin:127.0.0.1:master_port`` to ``udpout:127.0.0.1:out_port``.

    Args:
        master_port: where the vehicle sends (MAVProxy listens).
        out_port: where the ground station listens (MAVProxy sends).
        cpu: pin the router to this CPU (Linux), or None.
    """

    def __init__(self, master_port: int, out_port: int, cpu: int | None = None) -> None:
        ok, why = mavproxy_available()
        if not ok:
            raise RuntimeError(why)
        self.state_dir = Path(tempfile.mkdtemp(prefix="mavproxy-"))
        self.argv = [
            sys.executable,
            "-m",
            "MAVProxy.mavproxy",
            f"--master=udpin:127.0.0.1:{master_port}",
            f"--out=udpout:127.0.0.1:{out_port}",
            "--daemon",
            "--non-interactive",
            f"--state-basedir={self.state_dir}",
            "--mav20",
            "--streamrate=-1",
            "--default-modules=",
        ]
        if cpu is not None and shutil.which("taskset"):
            self.argv = ["taskset", "-c", str(cpu), *self.argv]
        self.proc: subprocess.Popen[bytes] | None = None

    def start(self) -> MavproxyRouter:
        """Launch it (it forwards once the vehicle's first packet has arrived)."""
        log = open(self.state_dir / "mavproxy.out", "wb")  # noqa: SIM115 - owned by the process
        self.proc = subprocess.Popen(
            self.argv,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            cwd=self.state_dir,
            start_new_session=True,
        )
        log.close()
        return self

    def output(self) -> str:
        """What MAVProxy printed so far."""
        try:
            return (self.state_dir / "mavproxy.out").read_text(errors="replace")
        except OSError:
            return ""

    def stop(self) -> None:
        """SIGTERM (MAVProxy exits in ~0.3 s), SIGKILL after 5 s; removes the state directory."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5.0)
        shutil.rmtree(self.state_dir, ignore_errors=True)

    def __enter__(self) -> MavproxyRouter:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _cpus() -> tuple[int | None, set[int] | None]:
    """(CPU for the simulator side, CPUs for the ground station) or (None, None) on 1 CPU."""
    try:
        cpus = sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None, None
    if len(cpus) < 2:
        return None, None
    return cpus[-1], set(cpus[:-1])


def _controllers(params: Any, vehicle: str) -> tuple[Any, tuple[str, ...]]:
    from groundstation.config.gains import controller_factory

    make, names = controller_factory(params, vehicle, None)
    return make, tuple(names)


def _percentiles(samples: list[float]) -> dict[str, float]:
    p50, p99 = percentiles(samples, 50, 99, empty=float("nan"))
    return {"p50": p50, "p99": p99, "n": len(samples)}


def serve_vehicle(url: str, vehicle: str, lockstep: bool = True) -> None:
    """The vehicle side (its own process): a ``SimVehicle`` with its ``MavlinkFace``.

    Prints ``ready``, runs until SIGTERM, then prints one JSON line: the face's
    sample-out -> command-in times and the simulator's publish -> command-applied times.
    """
    import json

    from groundstation.config.load import load_vehicle
    from sim_vehicle.mavlink_face import MavlinkFace
    from sim_vehicle.scenario import load_scenario
    from sim_vehicle.server import SimVehicle

    stop: list[int] = []
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    sim = SimVehicle(load_vehicle(vehicle), load_scenario("nominal"), seed=1, lockstep=lockstep)
    face = MavlinkFace(sim, url)
    sim.start()
    gc.collect()
    gc.freeze()  # as sim-vehicle does: no long collector pauses in the measurement
    print("ready", flush=True)
    while not stop:
        time.sleep(0.05)
    sim_lat = sim.stats()["latency_us"]
    print(json.dumps({"face": _percentiles(face.latency_us()), "sim": sim_lat}), flush=True)
    face.close()
    sim.close()


def _one_run(seconds: float, via_mavproxy: bool, vehicle: str, lockstep: bool = True) -> dict[str, Any]:
    import json

    from drivers.mavlink.link import MavlinkLink
    from groundstation.config.load import load_vehicle
    from groundstation.runtime.loop import ControlLoop, LoopConfig
    from groundstation.runtime.timing import freeze_gc, tune_process

    sim_cpu, gs_cpus = _cpus()
    gs_port = free_port(socket.SOCK_DGRAM)
    face_port = free_port(socket.SOCK_DGRAM) if via_mavproxy else gs_port
    prefix = ["taskset", "-c", str(sim_cpu)] if sim_cpu is not None and shutil.which("taskset") else []
    params = load_vehicle(vehicle)
    make, names = _controllers(params, vehicle)
    before = os.sched_getaffinity(0) if gs_cpus else None
    router = MavproxyRouter(face_port, gs_port, sim_cpu).start() if via_mavproxy else None
    proc = subprocess.Popen(
        [
            *prefix,
            sys.executable,
            "-m",
            "groundstation.bench.mavlink_latency",
            "--serve-vehicle",
            f"udpout:127.0.0.1:{face_port}",
            vehicle,
            "lockstep" if lockstep else "realtime",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        if proc.stdout.readline().strip() != "ready":
            raise RuntimeError("mavlink latency bench: the vehicle process did not start")
        if gs_cpus:
            os.sched_setaffinity(0, gs_cpus)
        with MavlinkLink(f"udpin:127.0.0.1:{gs_port}", params=params, rate_hz=100.0) as link:
            if not link.wait_connected(ROUTER_STARTUP_S):
                raise RuntimeError("no vehicle heartbeat over MAVLink" + (f":\n{router.output()}" if router else ""))
            cfg = LoopConfig(
                rate_hz=100.0,
                lockstep=True,
                controller="pd",
                controllers=names,
                trajectory="hold:0.3",
                vehicle_id="mavlat",
            )
            loop = ControlLoop(link, params, make, cfg)
            ok, reason = loop.arm_when_ready(10.0)
            if not ok:
                raise RuntimeError(f"mavlink latency bench: could not arm: {reason}")
            tune_process()
            freeze_gc()  # as ``groundstation run`` does
            wall0 = time.monotonic()
            loop.run(loop.t_s + seconds)
            wall_per_tick_us = (time.monotonic() - wall0) / max(1.0, seconds * cfg.rate_hz) * 1e6
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=10.0)
        lat = json.loads(out.strip().splitlines()[-1])
    finally:
        if before is not None:
            os.sched_setaffinity(0, before)
        if proc.poll() is None:
            proc.kill()
            proc.wait(5.0)
        if router is not None:
            router.stop()
    face, sim = lat["face"], lat["sim"]
    return {
        "p50": float(face["p50"]),
        "p99": float(face["p99"]),
        "n": int(face["n"]),
        "gap_us": max(0.0, wall_per_tick_us - float(face["p50"])),
        "sim_p50": float(sim["p50"]),
        "sim_p99": float(sim["p99"]),
        "pinned": sim_cpu is not None,
    }


def bench_mavlink_latency(
    seconds: float = 10.0, vehicle: str = "leonard", mavproxy: bool | None = None, rounds: int = 2, rtt_n: int = 1000
) -> dict[str, Any]:
    """``latency_us.mavlink_udp``: ``{"p50", "p99", "n", "sim_p50", "sim_p99", "pinned",
    "udp_rtt", "ratio", "udp_rtt_paced", "ratio_paced", "gap_us", "rounds", "realtime": {...},
    "mavproxy": {...}}``, microseconds. ``udp_rtt_paced``: the same round trip with the figure
    cell's idle time between messages (``gap_us``), as ``latency_us.zenoh.zenoh_rtt_paced``.

    The headline figures use a lockstep simulator, like ``latency_us.zenoh`` (the
    simulator is idle while the command travels), interleaved with the bare
    pymavlink UDP round trip (``anchors.udp_rtt``, ``rtt_n`` messages): anchor,
    figure, anchor, figure ... ``rounds`` times, ``seconds / rounds`` each; each
    figure is the median of its cells' percentiles, ``ratio`` figure / anchor.
    ``realtime`` repeats it once with the simulator's physics running in real
    time beside its face.

    Args:
        seconds: loop time measured per configuration.
        vehicle: preset.
        mavproxy: also measure through MAVProxy (None: when it is installed).
        rounds: anchor/figure pairs of the headline figure.
        rtt_n: round trips per anchor cell.
    """
    from groundstation.bench.anchors import udp_rtt
    from groundstation.bench.loop_lateness import median_cells, ratios

    anchors, cells, paced = [], [], []
    for _ in range(max(1, rounds)):
        anchors.append(udp_rtt(rtt_n))
        cells.append(_one_run(seconds / max(1, rounds), False, vehicle))
        paced.append({**udp_rtt(rtt_n, gap_s=cells[-1]["gap_us"] * 1e-6), "gap_us": cells[-1]["gap_us"]})
    result: dict[str, Any] = median_cells(cells, ("p50", "p99", "sim_p50", "sim_p99", "gap_us"))
    result["n"] = sum(int(c["n"]) for c in cells)
    result["pinned"] = cells[0]["pinned"]
    result["udp_rtt"] = median_cells(anchors)
    result["ratio"] = ratios(result, result["udp_rtt"])
    result["udp_rtt_paced"] = median_cells(paced, ("p50", "p99", "gap_us"))
    result["ratio_paced"] = ratios(result, result["udp_rtt_paced"])
    result["rounds"] = [{"udp_rtt": a, "latency": c, "udp_rtt_paced": p} for a, c, p in zip(anchors, cells, paced)]
    result["realtime"] = _one_run(seconds, False, vehicle, lockstep=False)
    available, why = mavproxy_available()
    if mavproxy is None:
        mavproxy = available
    if mavproxy and available:
        try:
            result["mavproxy"] = _one_run(seconds, True, vehicle)
        except RuntimeError as err:
            result["mavproxy"] = {"error": str(err)}
    else:
        result["mavproxy"] = {"skipped": why or "not requested"}
    return result


if __name__ == "__main__":
    import json

    if len(sys.argv) == 5 and sys.argv[1] == "--serve-vehicle":
        serve_vehicle(sys.argv[2], sys.argv[3], sys.argv[4] == "lockstep")
    else:
        print(json.dumps(bench_mavlink_latency(float(sys.argv[1]) if len(sys.argv) > 1 else 10.0), indent=2))
