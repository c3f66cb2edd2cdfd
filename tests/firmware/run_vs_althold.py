"""``groundstation run --vehicle X`` with no tuning flags against ArduSub's ALT_HOLD, on the real firmware.

One ArduSub SITL per run (``--model vectored`` or ``vectored_6dof``), then:

1. ``groundstation run --vehicle X --link mavlink:udpin:127.0.0.1:PORT --trajectory hold:D --arm``
   in its own process, nothing else on its command line but where to log and listen: the
   preset's defaults (axes, estimator, delay, gains, real time) are what it flies. It dives,
   settles, holds (scored), ``SIM_BUOYANCY`` goes up by the step (scored), back, then a 10 s
   sway input through the operator's pilot command (scored), then it is shut down;
2. the vehicle floats up; ArduSub's ALT_HOLD flown as a pilot flies it (engaged at the surface,
   the stick down to the depth, neutral; ``commission.verify.fly_althold``), the same hold,
   step and sway (the lateral stick).

Both are scored on the simulator's true depth and heading (SIM_STATE, sampled at 50 Hz through
SITL's TCP port): the sd of each window about its own mean, the heave force the ESCs were given
(SERVO_OUTPUT_RAW in each part's .tlog, through the preset's thrusters) and the error's zero
crossings per second (a limit cycle crosses often). Writes ``OUT/results.json``.

    .venv/bin/python -m tests.firmware.run_vs_althold --vehicle ardusub_sitl --runs 5 --out runs/run-vs-althold
"""

from __future__ import annotations

import argparse
import json
import math
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from drivers.ardusub.mixing import ardusub_frame
from drivers.ardusub.sitl import MODELS, SitlAdmin, SitlProcess, free_instance
from drivers.host.ports import free_port
from drivers.host.realtime import LOOP_THREADS_PRIORITY, inherited_fifo
from drivers.mavlink.connection import mavlink_connection
from drivers.mavlink.link import MavlinkLink
from groundstation.commission import verify
from groundstation.commission.checks import allocation_flips
from groundstation.commission.vehicle import VehicleSession
from groundstation.config.flight import resolve_flight
from groundstation.config.load import load_vehicle
from groundstation.firmware.rig import servo_heave_force_n
from tests.firmware.sitl_args import add_param_option, boot_params

ROOT = Path(__file__).resolve().parents[2]


class Truth(threading.Thread):
    """SIM_STATE's true depth and heading every 20 ms, with the phase label in force (unix time)."""

    def __init__(self, admin: SitlAdmin) -> None:
        super().__init__(name="truth", daemon=True)
        self.admin, self.phase, self.rows = admin, "", []
        self.session: VehicleSession | None = None
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.wait(0.02):
            phase = self.session.phase if self.session is not None else self.phase
            self.rows.append((time.time(), phase, self.admin.truth_down_m, self.admin.truth_yaw_rad))

    def stop(self) -> None:
        self._halt.set()
        self.join(2.0)

    def save(self, path: Path) -> None:
        """The rows as CSV (unix time, phase, true depth m, true yaw rad), to score estimators offline."""
        with open(path, "w") as fh:
            fh.write("t_unix_s,phase,truth_depth_m,truth_yaw_rad\n")
            fh.writelines(f"{t:.3f},{ph},{z:.5f},{y:.5f}\n" for t, ph, z, y in self.rows)

    def window(self, phase: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        sel = [r for r in self.rows if r[1] == phase]
        a = np.array([(r[0], r[2], r[3]) for r in sel], dtype=float).reshape(-1, 3)
        return a[:, 0], a[:, 1], a[:, 2]


def servo_series(tlog: Path) -> tuple[np.ndarray, list[tuple[int, ...]]]:
    """(unix time, PWM tuple) of every SERVO_OUTPUT_RAW from the vehicle (system 1) in a .tlog."""
    conn = mavlink_connection(str(tlog))
    t, pwm = [], []
    while True:
        msg = conn.recv_match(type="SERVO_OUTPUT_RAW")
        if msg is None:
            break
        if msg.get_srcSystem() == 1:
            t.append(msg._timestamp)
            pwm.append(tuple(int(getattr(msg, f"servo{i}_raw")) for i in range(1, 17)))
    return np.array(t), pwm


def score(
    truth: Truth, phase: str, servo: tuple[np.ndarray, list[tuple[int, ...]]], params: Any, zone: int, dirs: Any
) -> dict[str, float]:
    t, z, yaw = truth.window(phase)
    ok = np.isfinite(z)
    z, yaw, t = z[ok], yaw[ok], t[ok]
    if z.size < 10:
        return {}
    e = z - z.mean()
    crossings = int(np.count_nonzero(np.diff(np.sign(e)) != 0))
    st, pw = servo
    sel = (st >= t[0]) & (st <= t[-1])
    force = np.array([servo_heave_force_n(params, p, zone, dirs) for p, s in zip(pw, sel) if s])
    return {
        "depth_sd_mm": 1e3 * float(np.std(z)),
        "depth_max_dev_mm": 1e3 * float(np.max(np.abs(e))),
        "heading_sd_deg": math.degrees(float(np.std(np.unwrap(yaw)))),
        "force_sd_n": float(np.std(force)) if force.size > 2 else math.nan,
        "crossings_per_s": crossings / float(t[-1] - t[0]) if t[-1] > t[0] else math.nan,
        "samples": int(z.size),
    }


def first_dive(truth: Truth, tolerance_m: float = 0.01) -> dict[str, float]:
    """The dive after arming, on the true depth: from the moment the vehicle first moved 1 cm, its
    overshoot beyond the depth it then held (the mean of the scored hold: the true depth differs from
    the depth asked by the depth sensor's offset) and when it last was more than ``tolerance_m`` from it."""
    t_dive, z_dive, _ = truth.window("ours-dive")
    _, z_hold, _ = truth.window("ours-hold")
    ok = np.isfinite(z_dive)
    t, z = t_dive[ok], z_dive[ok]
    moved = np.nonzero(z > z[0] + 0.01)[0] if z.size else np.array([], dtype=int)
    if not moved.size or not np.isfinite(z_hold).any():
        return {}
    held = float(np.nanmean(z_hold))
    t, z = t[moved[0] :] - t[moved[0]], z[moved[0] :]
    out = np.nonzero(np.abs(z - held) > tolerance_m)[0]
    return {
        "overshoot_mm": 1e3 * max(0.0, float(z.max()) - held),
        "within_1cm_s": float(t[out[-1]]) if out.size else 0.0,
        "held_m": held,
    }


def armed_after_s(run_csv: Path) -> float:
    """Seconds from the loop's first logged tick to its arming (what it waited for: the reason in the log)."""
    from groundstation.logs.csv_recorder import read_log

    try:
        cols = read_log(run_csv)
        t = [float(v) for v in cols["t_s"]]
    except (OSError, KeyError, ValueError):
        return math.nan
    armed = next((t[i] for i, ev in enumerate(cols["event"]) if "->ARMED" in ev), math.nan)
    return armed - t[0] if t else math.nan


def wait_ekf(port: int, params: Any, timeout_s: float = 90.0) -> None:
    """The firmware's EKF vertical velocity valid (then the link closes again)."""
    with MavlinkLink(f"udpin:127.0.0.1:{port}", params=params, rate_hz=10.0) as link:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if link.stats().detail.get("ekf_vz_valid") == 1.0:
                return
            time.sleep(0.2)
    raise TimeoutError("the firmware's EKF did not become ready")


def one_run(args: argparse.Namespace, k: int, out: Path) -> dict[str, Any]:
    params = load_vehicle(args.vehicle)
    frame = MODELS[args.model][0]
    flips, _ = allocation_flips(params.allocation, ardusub_frame(frame).factors)
    dirs = tuple(-1.0 if i in flips else 1.0 for i in range(params.n_thrusters))
    zone = resolve_flight(args.vehicle, "mavlink:x", {}).esc_zone_us or 25
    run_dir = out / f"run{k}"
    run_dir.mkdir(parents=True, exist_ok=True)
    port = free_port(socket.SOCK_DGRAM)
    sitl = SitlProcess(
        port,
        free_instance(),
        {
            "MAV_GCS_SYSID": 200.0,
            "JS_GAIN_DEFAULT": 1.0,
            "SIM_BUOYANCY": args.buoyancy,
            **boot_params(args.param),
        },
        log_path=run_dir / "sitl.log",
        model=args.model,
    )
    sitl.start()
    result: dict[str, Any] = {"run": k, "load_before": os.getloadavg()}
    try:
        deadline = time.monotonic() + 60.0
        while f"SERIAL1 on TCP port {sitl.admin_port}" not in (
            sitl.log_path.read_text(errors="replace") if sitl.log_path.exists() else ""
        ):
            if time.monotonic() > deadline:
                raise TimeoutError("SITL did not open its TCP port")
            time.sleep(0.1)
        admin = SitlAdmin(sitl.instance)
        truth = Truth(admin)
        truth.start()
        try:
            wait_ekf(port, params)
            time.sleep(args.warmup)  # the firmware running (its IMU settling) before either controller flies
            endpoint = f"tcp/127.0.0.1:{free_port()}"
            cmd = [
                args.groundstation,
                "run",
                "--vehicle",
                args.vehicle,
                "--link",
                f"mavlink:udpin:127.0.0.1:{port}",
                "--trajectory",
                f"hold:{args.depth}",
                "--arm",
                "--headless",
                "--id",
                f"acc{k}",
                "--listen",
                endpoint,
                "--connect",
                f"tcp/127.0.0.1:{free_port()}",
                "--log",
                str(run_dir / "run.csv"),
                *args.run_arg,
            ]
            result["command"] = " ".join(cmd)
            with open(run_dir / "run.out", "w") as fh:
                proc = subprocess.Popen(cmd, stdout=fh, stderr=subprocess.STDOUT)
            from groundstation.client import GroundStation

            with GroundStation.connect(f"acc{k}", endpoint, timeout_s=60.0) as gs:
                gs.wait_until(lambda s: s.armed, timeout_s=30.0)
                truth.phase = "ours-dive"
                time.sleep(args.settle)
                truth.phase = "ours-hold"
                time.sleep(10.0)
                admin.set_param("SIM_BUOYANCY", args.buoyancy + args.step)
                truth.phase = "ours-step"
                time.sleep(args.window)
                admin.set_param("SIM_BUOYANCY", args.buoyancy)
                truth.phase = "ours-recover"
                time.sleep(8.0)
                truth.phase = "ours-sway"
                end = time.monotonic() + 10.0
                while time.monotonic() < end:
                    gs.pilot(timeout_s=1.0, sway=0.3)
                    time.sleep(0.4)
                truth.phase = "ours-end"
                gs.pilot(timeout_s=0.5, sway=0.0)
                time.sleep(2.0)
                try:
                    gs.shutdown()
                except Exception:  # noqa: BLE001 - the loop may be gone before it answers
                    pass
            proc.wait(timeout=30.0)
            result["run_exit"] = proc.returncode
            # ALT_HOLD, as a pilot flies it, on the same firmware run
            session = VehicleSession(
                f"udpin:127.0.0.1:{port}", params, run_dir, rate_hz=100.0, tlog_path=run_dir / "althold.tlog"
            )
            truth.session = session
            try:
                if not session.link.wait_connected(10.0):
                    raise TimeoutError("no heartbeat for ALT_HOLD")
                plan = verify.VerifyPlan(
                    depth_m=args.depth,
                    change_m=0.0,
                    settle_s=args.settle - 10.0,
                    hold_s=10.0,
                    step_n=args.step,
                    step_settle_s=0.0,
                    step_s=args.window,
                    sway_s=10.0,
                )
                verify.surface(session)
                verify.fly_althold(session, plan, args.buoyancy)
            finally:
                truth.session = None
                session.close()
        finally:
            truth.stop()
            admin.close()
        truth.save(run_dir / "truth.csv")
        ours_servo = servo_series(run_dir / "run.tlog")
        alt_servo = servo_series(run_dir / "althold.tlog")
        for who, servo in (("ours", ours_servo), ("alt", alt_servo)):
            result[who] = {
                ph: score(truth, f"{who}-{ph}", servo, params, zone, dirs) for ph in ("hold", "step", "sway")
            }
        result["ours"]["first_dive"] = first_dive(truth)
        result["ours"]["armed_after_s"] = armed_after_s(run_dir / "run.csv")
        for ph in ("hold", "step", "sway"):
            a, b = result["ours"][ph], result["alt"][ph]
            if a and b:
                result[f"{ph}_ratio"] = a["depth_sd_mm"] / b["depth_sd_mm"]
        result["header"] = [
            ln for ln in (run_dir / "run.out").read_text().splitlines() if "settings:" in ln or "tuning=" in ln
        ]
        result["load_after"] = os.getloadavg()
    finally:
        sitl.close()
    return result


def summary(r: dict[str, Any]) -> str:
    """One line: the step's depth sd ratio, heading sd (step, sway) and force sd, ours / ALT_HOLD, and the load."""
    nan = math.nan

    def pair(phase: str, key: str) -> str:
        a, b = r.get("ours", {}).get(phase, {}), r.get("alt", {}).get(phase, {})
        return f"{a.get(key, nan):.2f} / {b.get(key, nan):.2f}"

    dive = r.get("ours", {}).get("first_dive", {})
    return (
        f"step depth sd {pair('step', 'depth_sd_mm')} mm = {r.get('step_ratio', nan):.2f}x; "
        f"first dive (armed after {r.get('ours', {}).get('armed_after_s', nan):.1f} s) overshoot "
        f"{dive.get('overshoot_mm', nan):.1f} mm, within 1 cm after {dive.get('within_1cm_s', nan):.1f} s; "
        f"heading sd step {pair('step', 'heading_sd_deg')} deg, sway {pair('sway', 'heading_sd_deg')} deg; "
        f"force sd {pair('step', 'force_sd_n')} N; load {r['load_before'][0]:.1f}-{r.get('load_after', [nan])[0]:.1f}"
    )


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--vehicle", required=True)
    p.add_argument("--model", default="vectored", choices=sorted(MODELS))
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--depth", type=float, default=1.0)
    p.add_argument("--buoyancy", type=float, default=1.0)
    p.add_argument("--step", type=float, default=15.0)
    p.add_argument("--settle", type=float, default=25.0)
    p.add_argument("--window", type=float, default=25.0)
    p.add_argument("--warmup", type=float, default=0.0, help="seconds the firmware runs before ours flies, s")
    p.add_argument("--out", required=True)
    p.add_argument(
        "--groundstation", default=str(ROOT / ".venv/bin/groundstation"), help="the command to run (diagnosis)"
    )
    p.add_argument("--run-arg", action="append", default=[], help="one more argument for groundstation run (diagnosis)")
    add_param_option(p)
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"realtime: {inherited_fifo(LOOP_THREADS_PRIORITY)}", flush=True)  # the firmware and our threads, as run's
    results = []
    for k in range(1, args.runs + 1):
        r = one_run(args, k, out)
        results.append(r)
        (out / "results.json").write_text(json.dumps(results, indent=1, default=float))
        print(f"run {k}: {summary(r)}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
