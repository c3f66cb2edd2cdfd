"""``groundstation soak --duration S``: hours of operation, with the figures a user needs.

Runs the real-time simulator (its own process), the control loop (``groundstation run
--arm``, its own process, logging every tick) and a headless TUI client (``LoopClient``:
the status subscription and the operator requests the TUI makes: it takes control, the
loop flies the paper profile, then the client nudges the set-point 0.1 m down or up
every ``--cycle`` seconds, and after a latched FAILSAFE it re-arms, as an operator
would). Beside them, for each report period, a bare-loop anchor (``anchors.bare_loop``: the same ticker with an
empty tick,
in its own process, at the loop's priority) measures what this machine does to any loop at that time.

Priorities (``--priority``): ``embedded`` (default) gives every process the
priority of the embedded default (``launch.priority``: the loop ``--realtime``,
SCHED_FIFO 50 with its zenoh I/O threads at 45, the simulator ``--realtime`` at
40, the client nice +10), as a user running ``groundstation`` would have;
``normal`` runs all of them on the normal scheduler (how the first soaks ran).

Per period (``--report-every``, default one hour) and in total: ticks run and missed
(the loop's, from its status) against the anchor's missed ticks, lateness p99 (from the
log's ``late_us`` of the period's ticks), FAILSAFE entries (latched, and transients that
resumed), zenoh reconnects (the loop's liveliness as the client saw it, the vehicle
link's ``connected`` as the loop reported it), the loop's resident memory at start and
end and its slope (least squares over samples every 10 s, MB/h), log rows written
against ticks, the logs' sizes (the CSV, the MCAP segments) and the machine's load
average (min / mean / max of the 1-minute figure, sampled every 10 s). At the end the
MCAP set is read back (``logs.mcap_log``): its ticks, and whether each appears
exactly once. Written to ``OUT/soak.json`` and printed as a table.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from drivers.host.ports import free_port
from drivers.host.realtime import thread_policies
from groundstation.cli import values
from groundstation.core.percentiles import percentile
from groundstation.launch.embedded import ChildProcess
from groundstation.launch.priority import LOOP_ARGS, SIM_ARGS, lower_priority
from groundstation.launch.sim_process import SimProcess
from groundstation.tui.client import LoopClient

RSS_EVERY_S = 10.0
PRIORITIES = ("embedded", "normal")
"""The choices of ``--priority``."""


def rss_mb(pid: int) -> float:
    """Resident memory of process ``pid``, MB (NaN when it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except (OSError, ValueError, IndexError):
        pass
    return math.nan


def slope_per_hour(samples: list[tuple[float, float]]) -> float:
    """Least-squares slope of (t s, value) samples, per hour (NaN with fewer than 3)."""
    pts = [(t, v) for t, v in samples if math.isfinite(v)]
    if len(pts) < 3:
        return math.nan
    n = len(pts)
    mt, mv = sum(t for t, _ in pts) / n, sum(v for _, v in pts) / n
    var = sum((t - mt) ** 2 for t, _ in pts)
    return 3600.0 * sum((t - mt) * (v - mv) for t, v in pts) / var if var > 0 else math.nan


class LogTail:
    """Reads the rows a growing CSV log gained since the last call (complete lines only)."""

    def __init__(self, path: Path) -> None:
        self.path, self._pos, self._partial = path, 0, b""
        self.header: list[str] | None = None
        self.rows = 0

    def new_rows(self) -> list[list[str]]:
        if not self.path.exists():
            return []
        with open(self.path, "rb") as f:
            f.seek(self._pos)
            data = f.read()
            self._pos = f.tell()
        lines = (self._partial + data).split(b"\n")
        self._partial = lines.pop()
        out = []
        for raw in lines:
            cells = raw.decode("utf-8", "replace").rstrip("\r").split(",")
            if not cells or cells[0].startswith("#"):
                continue
            if self.header is None:
                self.header = cells
            elif cells != self.header and len(cells) > 3:
                out.append(cells)
        self.rows += len(out)
        return out


@dataclass
class Period:
    """One report period's figures."""

    start_s: float
    end_s: float
    ticks: int = 0
    missed: int = 0
    anchor_ticks: int = 0
    anchor_missed: int = 0
    anchor_p99_late_us: float = math.nan
    p99_late_us: float = math.nan
    failsafes: int = 0
    latched: int = 0
    resumed: int = 0
    loop_reconnects: int = 0
    vehicle_reconnects: int = 0
    rss_start_mb: float = math.nan
    rss_end_mb: float = math.nan
    rss_slope_mb_h: float = math.nan
    rows_logged: int = 0
    log_bytes: int = 0
    mcap_bytes: int = 0
    rearms: int = 0
    load_min: float = math.nan
    load_mean: float = math.nan
    load_max: float = math.nan
    rss: list[tuple[float, float]] = field(default_factory=list, repr=False)
    load: list[float] = field(default_factory=list, repr=False)


class Watch:
    """What the headless client sees: status counters and reconnects (zenoh callback threads)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.status: dict[str, Any] = {}
        self.loop_reconnects = 0
        self.vehicle_reconnects = 0
        self._alive: bool | None = None
        self._vehicle: bool | None = None

    def on_status(self, status: dict[str, Any]) -> None:
        with self.lock:
            connected = bool((status.get("link") or {}).get("connected"))
            if self._vehicle is False and connected:
                self.vehicle_reconnects += 1
            self._vehicle, self.status = connected, status

    def on_presence(self, alive: bool) -> None:
        with self.lock:
            if self._alive is False and alive:
                self.loop_reconnects += 1
            self._alive = alive

    def snapshot(self) -> tuple[dict[str, Any], int, int]:
        with self.lock:
            return self.status, self.loop_reconnects, self.vehicle_reconnects


def _anchor(rate_hz: float, seconds: float, realtime: bool) -> subprocess.Popen[str]:
    code = (
        "import json; from groundstation.runtime.timing import tune_process; "
        f"tune_process({realtime!r}); from groundstation.bench.anchors import bare_loop; "
        f"print(json.dumps(bare_loop({rate_hz!r}, {seconds!r})))"
    )
    return subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)


def _anchor_result(proc: subprocess.Popen[str] | None) -> dict[str, float]:
    if proc is None:
        return {}
    try:
        out, _ = proc.communicate(timeout=60.0)
        return json.loads(out.strip().splitlines()[-1])
    except (subprocess.TimeoutExpired, ValueError, IndexError):
        proc.kill()
        return {}


def run_soak(
    duration_s: float,
    out: Path,
    report_every_s: float = 3600.0,
    rate_hz: float = 100.0,
    vehicle: str = "leonard",
    cycle_s: float = 80.0,
    quiet: bool = False,
    loop_args: tuple[str, ...] = (),
    priority: str = "embedded",
    lower_client: bool = True,
) -> dict[str, Any]:
    """Run the soak (module docstring); returns the report (also written to ``OUT/soak.json``).

    ``loop_args``: more ``groundstation run`` options (e.g. ``--stale-after 0.2``).
    ``priority``: ``embedded`` (the embedded default's priorities) or ``normal`` (module docstring).
    ``lower_client``: with ``embedded``, lower this thread's priority (nice +10) once the children run, as
    the TUI does (a test keeps its own thread's priority: it cannot be raised back unprivileged).
    """
    if priority not in PRIORITIES:
        raise ValueError(f"--priority {priority!r}: expected one of {', '.join(PRIORITIES)}")
    embedded = priority == "embedded"
    out.mkdir(parents=True, exist_ok=True)
    vid = f"soak{free_port() % 10000}"
    log = out / "soak.csv"
    loop_ep = f"tcp/127.0.0.1:{free_port()}"
    sim = SimProcess(
        vehicle, "nominal", vid, seed=1, output_path=out / "sim.txt", extra_args=list(SIM_ARGS) if embedded else None
    ).start()
    loop = ChildProcess(
        [
            sys.executable,
            "-m",
            "groundstation.cli",
            "run",
            "--vehicle",
            vehicle,
            "--id",
            vid,
            "--connect",
            sim.endpoint,
            "--listen",
            loop_ep,
            "--arm",
            "--trajectory",
            "paper",
            "--rate",
            f"{rate_hz:g}",
            "--log",
            str(log),
            "--headless",
            *(LOOP_ARGS if embedded else ()),
            *loop_args,
        ],
        out / "loop.txt",
    ).start()
    client_tuning = (
        lower_priority() if embedded and lower_client else "normal"
    )  # as the TUI does; the children keep theirs
    watch, tail = Watch(), LogTail(log)
    client = LoopClient(vid, [loop_ep], name="soak-client")
    periods: list[Period] = []
    t0 = time.monotonic()
    say = (lambda *a: None) if quiet else (lambda *a: print(*a, flush=True))
    try:
        client.open(wait_s=60.0)
        client.set_listeners(watch.on_status, watch.on_presence)
        if client.wait_status(lambda s: s.get("state") == "ARMED", 60.0) is None:
            raise RuntimeError(f"the loop did not arm; its output:\n{loop.tail()}")
        client.take_control()
        pid = loop.pid
        assert pid is not None
        scheduling = {
            "loop": _policies(pid),
            "sim": _policies(sim.proc.pid if sim.proc else None),
            "client": client_tuning,
        }
        next_cycle, nudges = time.monotonic() + cycle_s, 0
        base_status, base_loop_rc, base_veh_rc = watch.snapshot()
        prev = {
            "ticks": (base_status.get("loop") or {}).get("ticks", 0),
            "missed": (base_status.get("loop") or {}).get("missed", 0),
            "safety": dict(base_status.get("safety") or {}),
            "loop_rc": base_loop_rc,
            "veh_rc": base_veh_rc,
        }
        while time.monotonic() - t0 < duration_s:
            start = time.monotonic() - t0
            length = min(report_every_s, duration_s - start)
            period = Period(start, start + length)
            anchor = _anchor(rate_hz, max(1.0, length - 2.0), embedded)
            late: list[float] = []
            period.rss.append((start, rss_mb(pid)))
            period.load.append(os.getloadavg()[0])
            next_rss = time.monotonic() + RSS_EVERY_S
            while time.monotonic() - t0 < period.end_s:
                time.sleep(min(1.0, max(0.05, period.end_s - (time.monotonic() - t0))))
                for row in tail.new_rows():
                    late.append(_cell(tail.header, row, "late_us"))
                if time.monotonic() >= next_rss:
                    period.rss.append((time.monotonic() - t0, rss_mb(pid)))
                    period.load.append(os.getloadavg()[0])
                    next_rss += RSS_EVERY_S
                if time.monotonic() >= next_cycle:  # the operator moves the set-point, down then up
                    nudges += 1
                    client.request("nudge", delta_m=0.1 if nudges % 2 else -0.1)
                    next_cycle += cycle_s
                status_now = watch.snapshot()[0]
                if status_now.get("state") == "FAILSAFE" and (status_now.get("safety") or {}).get("latched"):
                    if client.request("arm")[0]:  # the operator re-arms: the soak counts latches per hour
                        period.rearms += 1
                if not loop.running() or (sim.proc is not None and sim.proc.poll() is not None):
                    raise RuntimeError(f"a process died; loop output:\n{loop.tail()}")
            period.rss.append((time.monotonic() - t0, rss_mb(pid)))
            status, loop_rc, veh_rc = watch.snapshot()
            lp, sf = status.get("loop") or {}, status.get("safety") or {}
            period.ticks, period.missed = lp.get("ticks", 0) - prev["ticks"], lp.get("missed", 0) - prev["missed"]
            period.failsafes = sf.get("failsafes", 0) - prev["safety"].get("failsafes", 0)
            period.latched = sf.get("latches", 0) - prev["safety"].get("latches", 0)
            period.resumed = sf.get("dropouts", 0) - prev["safety"].get("dropouts", 0)
            period.loop_reconnects, period.vehicle_reconnects = loop_rc - prev["loop_rc"], veh_rc - prev["veh_rc"]
            prev = {
                "ticks": lp.get("ticks", 0),
                "missed": lp.get("missed", 0),
                "safety": dict(sf),
                "loop_rc": loop_rc,
                "veh_rc": veh_rc,
            }
            finite = [x for x in late if math.isfinite(x)]
            period.p99_late_us = _p99(finite)
            period.rows_logged = len(late)
            period.log_bytes = log.stat().st_size if log.exists() else 0
            period.mcap_bytes = _mcap_bytes(log)
            period.load_min, period.load_max = min(period.load), max(period.load)
            period.load_mean = sum(period.load) / len(period.load)
            period.rss_start_mb, period.rss_end_mb = period.rss[0][1], period.rss[-1][1]
            period.rss_slope_mb_h = slope_per_hour(period.rss)
            a = _anchor_result(anchor)
            period.anchor_ticks, period.anchor_missed = int(a.get("ticks", 0)), int(a.get("missed", 0))
            period.anchor_p99_late_us = float(a.get("p99_late_us", math.nan))
            periods.append(period)
            say(_row(period))
    finally:
        final = _stop(client, loop, sim)
    rows_total = tail.rows + len(tail.new_rows())
    all_rss = [p for per in periods for p in per.rss]
    all_load = [x for per in periods for x in per.load]
    report = {
        "duration_s": time.monotonic() - t0,
        "rate_hz": rate_hz,
        "vehicle": vehicle,
        "priority": priority,
        "scheduling": scheduling if periods else {},
        "periods": [{k: v for k, v in asdict(p).items() if k not in ("rss", "load")} for p in periods],
        "total": {
            "ticks": final.get("ticks"),
            "loop_args": list(loop_args),
            "rows_logged": rows_total,
            "missed": sum(p.missed for p in periods),
            "anchor_missed": sum(p.anchor_missed for p in periods),
            "failsafes": sum(p.failsafes for p in periods),
            "latched": sum(p.latched for p in periods),
            "resumed": sum(p.resumed for p in periods),
            "rearms": sum(p.rearms for p in periods),
            "loop_reconnects": sum(p.loop_reconnects for p in periods),
            "vehicle_reconnects": sum(p.vehicle_reconnects for p in periods),
            "rss_start_mb": all_rss[0][1] if all_rss else math.nan,
            "rss_end_mb": all_rss[-1][1] if all_rss else math.nan,
            "rss_slope_mb_h": slope_per_hour(all_rss),
            "log_bytes": log.stat().st_size if log.exists() else 0,
            "final_state": final.get("state"),
            "mcap_bytes": _mcap_bytes(log),
            **_mcap_readback(log),
            "load_min": min(all_load, default=math.nan),
            "load_max": max(all_load, default=math.nan),
            "load_mean": sum(all_load) / len(all_load) if all_load else math.nan,
        },
        "rss_samples": all_rss,
    }
    (out / "soak.json").write_text(json.dumps(report, indent=2) + "\n")
    say(_total(report["total"]))
    return report


def _policies(pid: int | None) -> dict[str, int]:
    """How many of process ``pid``'s threads run on each scheduler: ``{"SCHED_FIFO 50": 1, "normal": 9}``."""
    counts: dict[str, int] = {}
    for policy, prio in (thread_policies(pid) if pid else {}).values():
        name = "normal" if policy == os.SCHED_OTHER else f"{'SCHED_FIFO' if policy == os.SCHED_FIFO else policy} {prio}"
        counts[name] = counts.get(name, 0) + 1
    return counts


def _mcap_files(log: Path) -> list[Path]:
    """The MCAP segments beside the CSV ``log``: ``STEM.mcap``, ``STEM.001.mcap``, ... (the naming of
    ``logs.mcap_recorder.segment_path``; this layer does not import the runtime)."""
    first = log.with_suffix(".mcap")
    return sorted(first.parent.glob(f"{first.stem}.[0-9][0-9][0-9].mcap")) if first.exists() else []


def _mcap_bytes(log: Path) -> int:
    mcap = log.with_suffix(".mcap")
    return sum(p.stat().st_size for p in [mcap, *_mcap_files(log)] if p.exists())


_READBACK = """
import json, sys
from groundstation.logs.mcap_log import McapContents, messages
contents, ticks = McapContents(), []
try:
    for channel, message in messages(sys.argv[1], contents):
        if channel.topic == "/tick":
            ticks.append(int(json.loads(message.data)["tick"]))
except ValueError as err:
    print(json.dumps({"mcap_error": str(err)}))
    sys.exit(0)
distinct = set(ticks)
print(json.dumps({"mcap_segments": len(contents.segments), "mcap_ticks": len(ticks),
                  "mcap_duplicate_ticks": len(ticks) - len(distinct),
                  "mcap_missing_ticks": (max(distinct) - min(distinct) + 1 - len(distinct)) if distinct else 0,
                  "mcap_complete": contents.complete}))
"""


def _mcap_readback(log: Path) -> dict[str, Any]:
    """The MCAP set read back (``logs.mcap_log``, in a child process: its memory and CPU are not the
    soak's): segments, ticks, ticks appearing more than once, gaps in the tick numbers."""
    mcap = log.with_suffix(".mcap")
    if not mcap.exists():
        return {}
    try:
        done = subprocess.run(
            [sys.executable, "-c", _READBACK, str(mcap)], capture_output=True, text=True, timeout=1800.0
        )
        return dict(json.loads(done.stdout.strip().splitlines()[-1]))
    except (subprocess.TimeoutExpired, ValueError, IndexError) as err:
        return {"mcap_error": f"read-back failed: {err}"}


def _p99(samples: list[float]) -> float:
    """The 99th percentile (nearest rank, ``core.percentiles``), NaN if empty."""
    return percentile(samples, 99, empty=math.nan)


def _cell(header: list[str] | None, row: list[str], name: str) -> float:
    try:
        return float(row[header.index(name)]) if header else math.nan
    except (ValueError, IndexError):
        return math.nan


def _stop(client: LoopClient, loop: ChildProcess, sim: SimProcess) -> dict[str, Any]:
    """Shut the loop down through the operator interface; its last line gives ticks and state."""
    final: dict[str, Any] = {}
    try:
        if client.latest() is not None:
            client.request("shutdown", timeout_s=10.0)
        deadline = time.monotonic() + 30.0
        while loop.running() and time.monotonic() < deadline:
            time.sleep(0.2)
    finally:
        client.close()
        loop.stop()
        sim.stop()
    for line in loop.tail(40).splitlines():
        if "done ticks=" in line:
            for item in line.split():
                key, _, value = item.partition("=")
                if key in ("ticks", "missed"):
                    final[key] = int(value)
                elif key == "state":
                    final["state"] = value
    return final


HEAD = (
    f"{'period':>13} {'ticks':>8} {'missed':>6} {'anchor':>6} {'p99 us':>7} {'anch p99':>8} {'FS':>3} "
    f"{'latch':>5} {'resum':>5} {'rearm':>5} {'reconn':>6} {'RSS MB':>13} {'MB/h':>6} {'rows':>8} {'csv MB':>7} "
    f"{'mcap MB':>7} {'load min/mean/max':>17}"
)


def _row(p: Period) -> str:
    return (
        f"{p.start_s:6.0f}-{p.end_s:<6.0f} {p.ticks:8d} {p.missed:6d} {p.anchor_missed:6d} {p.p99_late_us:7.0f} "
        f"{p.anchor_p99_late_us:8.0f} {p.failsafes:3d} {p.latched:5d} {p.resumed:5d} {p.rearms:5d} "
        f"{p.loop_reconnects + p.vehicle_reconnects:6d} {p.rss_start_mb:6.1f}->{p.rss_end_mb:<6.1f} "
        f"{p.rss_slope_mb_h:6.2f} {p.rows_logged:8d} {p.log_bytes / 1e6:7.1f} {p.mcap_bytes / 1e6:7.1f} "
        f"{p.load_min:5.1f}/{p.load_mean:5.1f}/{p.load_max:5.1f}"
    )


def _total(t: dict[str, Any]) -> str:
    return (
        f"total: ticks {t['ticks']} rows logged {t['rows_logged']} missed {t['missed']} (anchor "
        f"{t['anchor_missed']}) FAILSAFE {t['failsafes']} (latched {t['latched']}, resumed {t['resumed']}, "
        f"re-armed {t['rearms']}) "
        f"reconnects loop {t['loop_reconnects']} vehicle {t['vehicle_reconnects']} RSS {t['rss_start_mb']:.1f}"
        f" -> {t['rss_end_mb']:.1f} MB, slope {t['rss_slope_mb_h']:.2f} MB/h, log {t['log_bytes'] / 1e6:.1f} MB "
        f"CSV + {t['mcap_bytes'] / 1e6:.1f} MB MCAP in {t.get('mcap_segments', 0)} segments ({t.get('mcap_ticks')} "
        f"ticks, {t.get('mcap_duplicate_ticks')} twice, {t.get('mcap_missing_ticks')} missing), load "
        f"{t['load_min']:.1f}/{t['load_mean']:.1f}/{t['load_max']:.1f}, final state {t['final_state']}"
    )


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--duration", type=values.positive, required=True, help="how long to run, s")
    p.add_argument("--report-every", type=values.positive, default=3600.0, help="report period, s (default 3600)")
    p.add_argument("--rate", type=values.rate_hz, default=100.0, help="control rate, Hz (default 100)")
    p.add_argument("--vehicle", default="leonard", type=values.vehicle_name)
    p.add_argument("--cycle", type=values.positive, default=80.0, help="nudge the set-point every S s (default 80)")
    p.add_argument("--stale-after", type=values.positive, default=None, metavar="S", help="the loop's --stale-after")
    p.add_argument("--grace", type=values.non_negative, default=None, metavar="S", help="the loop's --grace")
    p.add_argument(
        "--priority",
        choices=PRIORITIES,
        default="embedded",
        help="embedded: the embedded default's priorities (loop and simulator real-time where "
        "permitted, client nice +10); normal: all on the normal scheduler (default embedded)",
    )
    p.add_argument("--out", default="out/soak")


def run_from_args(args: argparse.Namespace) -> int:
    print(HEAD, flush=True)
    loop_args = [
        *(("--stale-after", str(args.stale_after)) if args.stale_after else ()),
        *(("--grace", str(args.grace)) if args.grace is not None else ()),
    ]
    report = run_soak(
        args.duration,
        Path(args.out),
        args.report_every,
        args.rate,
        args.vehicle,
        args.cycle,
        loop_args=tuple(loop_args),
        priority=args.priority,
    )
    t = report["total"]
    return 0 if t["final_state"] is not None else 1
