"""A trajectory file loaded mid-run, against the same run's unloaded ticks (``bench.json`` ``trajectory_load``).

The loop as ``groundstation run`` starts it (a process of its own, RPD holding 0.3 m
at 100 Hz, against a real-time simulator process over zenoh) first runs
``UNLOADED_S`` of loop time untouched (the anchor: the missed ticks the machine's load
gives by itself), then an operator asks it over zenoh to load a waypoint file of
``ROWS_23MB`` rows (23 MB, ``set_reference``) and it runs until ``AFTER_S`` after the
answer (the figure). ``missed_minus_unloaded`` is the figure's missed ticks minus the
anchor's, scaled to the same number of ticks; ``failsafes`` and ``set_point_kept``
say whether the load disturbed the vehicle (a FAILSAFE re-holds the depth it finds).
Both with and without ``--realtime``.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from drivers.host.ports import free_endpoint
from groundstation.client.loop import LoopClient
from groundstation.launch.sim_process import SimProcess

ROWS_23MB = 1_500_000
"""Rows of ``write_waypoints``'s file for 23 MB (``t_s,z_m``, 0.01 s apart)."""

HOLD_M = 0.3
UNLOADED_S = 5.0
AFTER_S = 2.0


def write_waypoints(path: Path, rows: int = ROWS_23MB) -> Path:
    """A ``t_s,z_m`` waypoint file of ``rows`` rows 0.01 s apart between 0.3 and 0.5 m (23 MB at
    ``ROWS_23MB``)."""
    i = np.arange(rows)
    with open(path, "w", encoding="utf-8") as f:
        f.write("t_s,z_m\n")
        for lo in range(0, rows, 100_000):
            k = i[lo : lo + 100_000]
            f.write(
                "".join(
                    f"{a:.2f},{b:.4f}\n" for a, b in zip((k * 0.01).tolist(), (0.3 + 0.2 * (k % 2000) / 2000).tolist())
                )
            )
    return path


def load_mid_run(csv: Path, realtime: bool, unloaded_s: float = UNLOADED_S, after_s: float = AFTER_S) -> dict[str, Any]:
    """One run (module docstring): the unloaded window, the load, and what the statuses said."""
    vehicle_id = f"load{os.getpid()}{'rt' if realtime else ''}"
    endpoint = free_endpoint()
    statuses: list[dict[str, Any]] = []
    with SimProcess(vehicle_id=vehicle_id, seed=1) as sim:
        cmd = [
            sys.executable,
            "-m",
            "groundstation.cli",
            "run",
            "--id",
            vehicle_id,
            "--connect",
            sim.endpoint,
            "--listen",
            endpoint,
            "--arm",
            "--trajectory",
            f"hold:{HOLD_M}",
            "--no-log",
            *(["--realtime"] if realtime else []),
        ]
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            with LoopClient(vehicle_id, [endpoint], request_timeout_s=120.0).open(wait_s=60.0) as client:
                client.set_listeners(statuses.append, None)
                start = client.wait_status(lambda s: s.get("state") == "ARMED" and s["t_s"] > 1.0, 120.0)
                if start is None:
                    raise RuntimeError("trajectory load bench: the loop did not arm")
                t0 = start["t_s"]
                before = client.wait_status(lambda s: s["t_s"] >= t0 + unloaded_s, 120.0)
                if before is None:
                    raise RuntimeError("trajectory load bench: no status after the unloaded window")
                n_before = len(statuses)
                ok, reason = client.request("set_reference", trajectory=str(csv))
                answered = client.latest() or before
                t1 = answered["t_s"]
                after = client.wait_status(lambda s: s["t_s"] >= t1 + after_s, 120.0)
                if after is None:
                    raise RuntimeError("trajectory load bench: no status after the load")
                during = statuses[n_before:]
                client.request("shutdown")
        finally:
            try:
                proc.wait(30.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        tuning = next(
            (line for line in (proc.stdout.read() if proc.stdout else "").splitlines() if "tuning=" in line), ""
        )
    unloaded = _window(start, before)
    loading = _window(before, after)
    scale = loading["ticks"] / unloaded["ticks"] if unloaded["ticks"] else 0.0
    return {
        "realtime": realtime,
        "tuning": tuning.split("tuning=", 1)[-1].split(" ", 1)[0] if tuning else "",
        "unloaded": unloaded,
        "loading": {**loading, "answer_after_s": t1 - before["t_s"]},
        "missed_minus_unloaded": loading["missed"] - unloaded["missed"] * scale,
        "answer": {"ok": ok, "reason": reason},
        "failsafes": after["safety"]["failsafes"] - start["safety"]["failsafes"],
        "states": sorted({s["state"] for s in during}),
        "set_point_kept": all(abs(s["ref_depth_m"] - HOLD_M) < 1e-9 for s in during),
        "loadavg": list(os.getloadavg()),
    }


def _window(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    """Ticks, missed ticks and loop time between two statuses."""
    return {
        "ticks": b["loop"]["ticks"] - a["loop"]["ticks"],
        "missed": b["loop"]["missed"] - a["loop"]["missed"],
        "seconds": b["t_s"] - a["t_s"],
        "max_late_us": b["loop"]["max_late_us"],
    }


def bench_trajectory_load(folder: Path, rounds: int = 2, rows: int = ROWS_23MB) -> dict[str, Any]:
    """``trajectory_load``: ``rounds`` runs with and without ``--realtime`` (interleaved), each run's
    figure beside its own unloaded anchor; the worst of each mode's runs in ``worst``. The file
    (``rows`` rows, written in ``folder``) is removed after."""
    csv = write_waypoints(folder / "trajectory-load-waypoints.csv", rows)
    runs: list[dict[str, Any]] = []
    try:
        for _ in range(max(1, rounds)):
            for realtime in (False, True):
                runs.append(load_mid_run(csv, realtime))
        size = csv.stat().st_size
    finally:
        csv.unlink(missing_ok=True)
    out: dict[str, Any] = {"file_bytes": size, "rows": rows, "runs": runs, "worst": {}}
    for mode, realtime in (("normal", False), ("realtime", True)):
        mine = [r for r in runs if r["realtime"] is realtime]
        out["worst"][mode] = {
            "missed_minus_unloaded": max(r["missed_minus_unloaded"] for r in mine),
            "failsafes": max(r["failsafes"] for r in mine),
            "set_point_kept": all(r["set_point_kept"] for r in mine),
            "answer_after_s": max(r["loading"]["answer_after_s"] for r in mine),
        }
    return out
