"""Anchors for the benchmarks: what this machine does with none of our code in the way.

These machines are noisy and differ from one another, so a figure alone does
not travel; its ratio to an anchor measured in the same run does (docs/design.md
§10). Each anchor does the same thing as the product with no work inside:

- ``bare_loop``: the product's ``Ticker`` (absolute deadlines, the same OS
  tuning) with an empty tick: the scheduler's own lateness and missed ticks;
- ``zenoh_rtt``: a message to another Python process and back, with the
  product's session settings (``drivers.zenoh.session``) and the product's
  receive style (callback subscriber, then a ``threading.Event``);
- ``udp_rtt``: a MAVLink message to another process over UDP with pymavlink
  and back (MANUAL_CONTROL out, the echo's TIMESYNC back);
- ``zenoh_responder``: the product's own pipeline with no control tick in it:
  the shipped simulator in lockstep, answered by a callback that decodes each
  telemetry sample and sends a zero command for it (the wire codec both ways,
  the simulator's publish and its command callback, its physics between
  samples). Over it, the loop's latency is what the tick itself costs;
- ``cpu_work``: a fixed piece of pure-Python float arithmetic (the kind of code
  a controller step and an RK4 step are), the anchor of compute figures
  (controller step cost, real-time factors);
- ``work_after_sleep``: one telemetry decode (``wire.decode_telemetry``, ~5 us
  hot) timed right after a sleep of 0, 0.3, 1 and 5 ms: what waking costs the
  first Python that runs (idle states, cold caches), the reason a loop that
  blocks between samples runs its tick slower than the same tick back to back;
- ``machine``: CPU model, cores, load average, Python and package versions;
- ``process_sample``: a process's resident memory and CPU time (``/proc``), for
  the memory and CPU-share figures.

The echo ends of the two round trips run as ``python -m
groundstation.bench.anchors zenoh-echo|udp-echo ...`` child processes.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import threading
import time
from importlib import metadata
from typing import Any

from drivers.host.ports import free_port
from groundstation.core.percentiles import percentile, percentiles

PACKAGES = ("numpy", "eclipse-zenoh", "pymavlink", "textual", "scipy", "matplotlib")


def _percentiles_us(samples_s: list[float]) -> dict[str, float]:
    us = [s * 1e6 for s in samples_s]
    p50, p99 = percentiles(us, 50, 99)
    return {"p50": p50, "p99": p99, "max": max(us), "n": len(us)}


def bare_loop(rate_hz: float, seconds: float, spin_us: float = 0.0, keep_samples: bool = False) -> dict[str, Any]:
    """The product's ticker at ``rate_hz`` for ``seconds`` with an empty tick (lateness in us);
    ``keep_samples`` adds every tick's lateness (``samples``) for pooling over interleaved cells."""
    from groundstation.runtime.timing import LatenessStats, Ticker

    stats = LatenessStats(window=max(4096, int(rate_hz * seconds) + 1))
    ticker = Ticker(1.0 / rate_hz, spin_s=spin_us * 1e-6)
    end = ticker.start_s + seconds
    while ticker.next_s < end:
        _, late_us, missed = ticker.wait()
        stats.add(late_us, missed)
    out: dict[str, Any] = {
        "p50_late_us": stats.percentile(50),
        "p99_late_us": stats.percentile(99),
        "max_late_us": stats.max_late_us,
        "missed": stats.missed,
        "ticks": stats.ticks,
    }
    if keep_samples:
        out["samples"] = stats.samples()
    return out


CPU_WORK_ITERATIONS = 2000


def cpu_work(repeats: int = 200) -> dict[str, float]:
    """Time of a fixed pure-Python float workload (``CPU_WORK_ITERATIONS`` multiply-adds, a sqrt
    and a sin each 16th), us per run: p50/p99 over ``repeats`` runs."""
    import math

    times: list[float] = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        x, v = 0.1, 0.0
        for k in range(CPU_WORK_ITERATIONS):
            v = 0.999 * v + 0.001 * (0.3 - x)
            x = x + 0.01 * v
            if not k & 15:
                x += 1e-9 * math.sin(math.sqrt(abs(x) + 1.0))
        times.append(time.perf_counter() - t0)
    return _percentiles_us(times)


def _echo(kind: str, port: int) -> subprocess.Popen[str]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "groundstation.bench.anchors", kind, str(port)],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    line = proc.stdout.readline() if proc.stdout else ""
    if "ready" not in line:
        proc.kill()
        raise RuntimeError(f"anchor echo {kind} did not start: {line!r}")
    return proc


def _stop(proc: subprocess.Popen[str]) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=5.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def zenoh_rtt(n: int = 2000, payload_bytes: int = 100, gap_s: float = 0.0) -> dict[str, float]:
    """Round trip of ``n`` messages to a zenoh echo process, us (p50/p99/max).

    ``gap_s``: idle time between one reply and the next ping (0: back to back). With a gap like
    the product's between samples (a lockstep simulator steps its physics between them), both ends'
    threads go to sleep between messages as the product's do, and each message pays the wake-ups.

    The product's settings on both ends: ``drivers.zenoh.session`` sessions (the echo listens like
    the simulator, this end connects like the loop), express publishers with blocking congestion
    control (the lockstep link's), callback subscribers; this end hands the reply to the waiting
    thread with a ``threading.Event`` as the link hands telemetry to the loop."""
    import zenoh

    from drivers.zenoh.session import open_session

    port = free_port()
    proc = _echo("zenoh-echo", port)
    got = threading.Event()
    try:
        with open_session(connect=[f"tcp/127.0.0.1:{port}"]) as session:
            sub = session.declare_subscriber("anchor/pong", lambda _s: got.set())
            pub = session.declare_publisher(
                "anchor/ping", express=True, congestion_control=zenoh.CongestionControl.BLOCK
            )
            payload = bytes(payload_bytes)
            rtts: list[float] = []
            for i in range(n + 50):
                got.clear()
                if gap_s > 0:
                    time.sleep(gap_s)
                t0 = time.perf_counter()
                pub.put(payload)
                if not got.wait(2.0):
                    continue
                if i >= 50:  # warm-up
                    rtts.append(time.perf_counter() - t0)
            sub.undeclare()
    finally:
        _stop(proc)
    if not rtts:
        raise RuntimeError("zenoh anchor: no round trip completed")
    return _percentiles_us(rtts)


SLEEP_GAPS_S = (0.0, 0.0003, 0.001, 0.005)


def work_after_sleep(n: int = 1000, gaps_s: tuple[float, ...] = SLEEP_GAPS_S) -> dict[str, float]:
    """p50 us of one ``wire.decode_telemetry`` right after ``time.sleep(gap)``, per gap (keys: the gap in
    us, "0" back to back)."""
    from drivers.zenoh import wire
    from groundstation.core.types import Telemetry

    sample = Telemetry(
        seq=1,
        depth_m=1.0,
        depth_stamp_s=1.0,
        roll_rad=0.0,
        pitch_rad=0.0,
        yaw_rad=0.0,
        roll_rate_rad_s=0.0,
        pitch_rate_rad_s=0.0,
        yaw_rate_rad_s=0.0,
        attitude_stamp_s=1.0,
        received_s=1.0,
    )
    data = wire.encode_telemetry(sample, 1.0)
    out: dict[str, float] = {}
    for gap in gaps_s:
        times = []
        for _ in range(n):
            if gap > 0.0:
                time.sleep(gap)
            t0 = time.perf_counter()
            wire.decode_telemetry(data, 1.0)
            times.append(time.perf_counter() - t0)
        out[f"{gap * 1e6:.0f}"] = percentile([t * 1e6 for t in times], 50)
    return out


def zenoh_responder(seconds: float = 5.0, vehicle: str = "leonard") -> dict[str, float]:
    """Sample -> command latency of the shipped simulator in lockstep (measured by it, as the loop's is)
    answered by a minimal responder: decode the sample, encode a zero command for its seq, put. us
    (p50/p99/max, ``n`` commands). The same session settings and publisher as ``ZenohLink``'s lockstep
    use; the answer runs on zenoh's receiving thread as the loop's lockstep tick does (``OnSample``)."""
    import zenoh

    from drivers.zenoh import wire
    from drivers.zenoh.session import open_session
    from drivers.zenoh.sim_admin import sim_admin
    from groundstation.config.load import load_vehicle
    from groundstation.core.types import ThrusterCommand
    from groundstation.launch.sim_process import SimProcess

    zeros = (0.0,) * load_vehicle(vehicle).n_thrusters
    answered = [0]
    with (
        SimProcess(vehicle=vehicle, vehicle_id="anchor", seed=1, lockstep=True) as sim,
        open_session(connect=[sim.endpoint]) as session,
    ):
        pub = session.declare_publisher(
            wire.key("anchor", wire.COMMAND), express=True, congestion_control=zenoh.CongestionControl.BLOCK
        )

        stopping = threading.Event()

        def answer(sample: Any) -> None:
            if stopping.is_set():
                return
            t = wire.decode_telemetry(sample.payload.to_bytes(), received_s=time.monotonic())
            try:
                pub.put(wire.encode_command(ThrusterCommand(answered[0], zeros, t.seq, False)))
            except zenoh.ZError:  # the session is closing under a sample still in flight
                return
            answered[0] += 1

        sub = session.declare_subscriber(wire.key("anchor", wire.TELEMETRY), answer)
        sim_admin(session, "anchor", "reset")  # publishes the starting sample now that we listen
        time.sleep(seconds)
        latency = sim_admin(session, "anchor", "status")["status"].get("latency_us", {})
        stopping.set()
        sub.undeclare()
    if not answered[0] or "p50" not in latency:
        raise RuntimeError("zenoh responder anchor: the simulator was not answered")
    return {k: float(latency[k]) for k in ("p50", "p99", "max") if k in latency} | {"n": answered[0]}


def udp_rtt(n: int = 2000, gap_s: float = 0.0) -> dict[str, float]:
    """Round trip of ``n`` MAVLink messages to a pymavlink echo process over UDP, us; ``gap_s`` idle
    between one reply and the next message, as ``zenoh_rtt``'s."""
    from drivers.mavlink.connection import mavlink_connection

    port = free_port()
    proc = _echo("udp-echo", port)
    rtts: list[float] = []
    try:
        gcs = mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=200, source_component=190)
        gcs.port.settimeout(2.0)
        for i in range(n + 50):
            if gap_s > 0:
                time.sleep(gap_s)
            t0 = time.perf_counter()
            gcs.mav.manual_control_send(1, 0, 0, 500, 0, 0)
            msg = gcs.recv_match(type="TIMESYNC", blocking=True, timeout=2.0)
            if msg is not None and i >= 50:
                rtts.append(time.perf_counter() - t0)
        gcs.close()
    finally:
        _stop(proc)
    if not rtts:
        raise RuntimeError("udp anchor: no round trip completed")
    return _percentiles_us(rtts)


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict[str, Any]:
    """What the figures were measured on."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    try:
        usable: int | None = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        usable = None
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "cores_usable": usable,
        "loadavg": list(os.getloadavg()),
        "python": platform.python_version(),
        "implementation": platform.python_implementation(),
        "platform": platform.platform(),
        "packages": versions,
    }


def cpu_times() -> dict[str, float]:
    """This machine's CPU time so far by kind, s (``/proc/stat``: user, nice, system, idle, iowait,
    irq, softirq, steal); empty where unavailable. Two readings give the shares over an interval."""
    names = ("user", "nice", "system", "idle", "iowait", "irq", "softirq", "steal")
    try:
        with open("/proc/stat", encoding="utf-8") as fh:
            fields = fh.readline().split()[1 : 1 + len(names)]
        tick = os.sysconf("SC_CLK_TCK")
        return {n: int(v) / tick for n, v in zip(names, fields)}
    except (OSError, ValueError):
        return {}


def cpu_shares(before: dict[str, float], after: dict[str, float]) -> dict[str, float]:
    """Each kind's share of the machine's CPU time between two ``cpu_times`` readings (0-1); ``steal``
    is the time the hypervisor gave this VM's CPUs to others, ``busy`` everything but idle and iowait."""
    delta = {k: after[k] - before.get(k, 0.0) for k in after}
    total = sum(delta.values())
    if total <= 0:
        return {}
    shares = {k: v / total for k, v in delta.items()}
    shares["busy"] = 1.0 - shares.get("idle", 0.0) - shares.get("iowait", 0.0)
    return shares


def process_sample(pid: int | None = None) -> dict[str, float]:
    """``{"rss_mb", "cpu_s"}`` of process ``pid`` (default this one) from ``/proc`` (Linux); NaN where
    unavailable. ``cpu_s`` is user + system time; two samples give a CPU share over the interval."""
    pid = os.getpid() if pid is None else pid
    rss_mb = cpu_s = float("nan")
    try:
        with open(f"/proc/{pid}/status", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    rss_mb = int(line.split()[1]) / 1024.0
                    break
        with open(f"/proc/{pid}/stat", encoding="utf-8") as fh:
            fields = fh.read().rsplit(")", 1)[1].split()
        cpu_s = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime
    except (OSError, ValueError, IndexError):
        pass
    return {"rss_mb": rss_mb, "cpu_s": cpu_s}


# --------------------------------------------------------------------------- echo ends (child processes)


def _zenoh_echo(port: int) -> None:
    import zenoh

    from drivers.zenoh.session import open_session

    with open_session(listen=[f"tcp/127.0.0.1:{port}"]) as session:
        pub = session.declare_publisher("anchor/pong", express=True, congestion_control=zenoh.CongestionControl.BLOCK)
        sub = session.declare_subscriber("anchor/ping", lambda s: pub.put(s.payload.to_bytes()))
        print("ready", flush=True)
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
        finally:
            sub.undeclare()


def _udp_echo(port: int) -> None:
    from drivers.mavlink.connection import mavlink_connection

    veh = mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1)
    print("ready", flush=True)
    while True:
        msg = veh.recv_match(blocking=True, timeout=1.0)
        if msg is not None and msg.get_type() == "MANUAL_CONTROL":
            veh.mav.timesync_send(0, 0)


def main(argv: list[str] | None = None) -> None:
    """Entry of the echo child processes."""
    ap = argparse.ArgumentParser(description="bench anchor echo ends")
    ap.add_argument("kind", choices=("zenoh-echo", "udp-echo"))
    ap.add_argument("port", type=int)
    args = ap.parse_args(argv)
    import signal

    signal.signal(signal.SIGTERM, lambda *_: os._exit(0))
    (_zenoh_echo if args.kind == "zenoh-echo" else _udp_echo)(args.port)


if __name__ == "__main__":
    main()
