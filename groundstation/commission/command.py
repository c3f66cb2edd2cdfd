"""``groundstation commission --vehicle BASE --link URL --out DIR``: the stages in order, resumable, safe.

``run_commission`` flies the stages of ``groundstation.commission`` on one
``VehicleSession``, keeping every stage's result in ``DIR/commission.json`` as
soon as it is done (a second run reuses them; ``--fresh`` flies everything
again), with a progress bar and ETA over the whole plan. Bad input is one line
each and nothing is flown: a vehicle that does not answer, a preset for
another frame, a link without IMU, a depth range outside the vehicle's limits.
Whatever ends it (done, an abort, the e-stop, Ctrl-C, SIGTERM) the vehicle session's
``close`` disarms the vehicle and puts back every parameter it changed.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from types import FrameType
from typing import Any

from drivers.host.realtime import LOOP_THREADS_PRIORITY, inherited_fifo
from drivers.mavlink.link import GCS_SYSTEM_ID
from drivers.mavlink.telemetry import ARDUSUB_PA_PER_M
from groundstation.analysis.progress import Progress
from groundstation.commission import checks, measure, model, twin, verify, write
from groundstation.commission.flights import FlightPlan, Flights, pd_gains
from groundstation.commission.vehicle import CommissionAbort, VehicleSession
from groundstation.config.flight import resolve_flight
from groundstation.config.gains import controller_factory, load_gains
from groundstation.config.load import ConfigError, depth_rating_m, list_vehicles, load_vehicle, vehicle_path
from groundstation.config.reference import reference_limits
from groundstation.control.estimation.depth_fusion import fusion_params
from groundstation.core.imu import GRAVITY_M_S2
from groundstation.core.model import heave_params
from groundstation.core.types import parse_axes
from groundstation.identify.fit import IdentifyError
from groundstation.runtime.ardusub_setup import mavlink_link_options
from groundstation.runtime.loop import LoopConfig
from groundstation.runtime.safety import SafetyConfig
from groundstation.runtime.timing import tune_process

STATE_FILE = "commission.json"
PLAN_S = {"checks": 15, "measure": 85, "identify": 80, "identify-yaw": 65, "tune": 150, "verify": 190}
"""About how long each stage takes, s (the progress bar's ETA)."""
IMU_PSD_FLOOR = 1e-8
"""The smallest IMU noise PSD the estimator is given ((m/s^2)^2/Hz). The filter's density is the
accelerometer's own noise, measured at rest (the first differences with the thrusters running are
mostly the vehicle's true acceleration, which the IMU measures, not its error); ArduSub's SITL's
accelerometer is nearly exact (3e-9 at rest), and floored here it held the buoyancy step at
0.32-0.38 x ALT_HOLD where the 1e-7 that scored best against the true depth held it at 0.36-0.69 x."""
IMU_BIAS_PSD = 1e-11
"""The bias random walk the written filter gets ((m/s^2)^2/s): a steady accelerometer bias, as ArduSub's
SITL's is. A flight of minutes cannot measure a bias that drifts over longer: scored against the true
depth at the commissioning flight's holds (which follow open-loop excitations) 1e-9 scored best on both
frames, yet held the buoyancy step at 0.46-0.57 x ALT_HOLD on the Heavy where 1e-11 held it at 0.39-0.41 x;
the flight's scores are reported beside it."""
WC_YAW_RAD_S = 2.0
"""The commissioned yaw gains: PD at this bandwidth on the written preset's yaw inertia (the fitted one
when its fit is trusted, else the base's), as the yaw excitation flew. On ArduSub's SITL 4 rad/s
held the BlueROV2's heading through the sway input better (2.2-2.4 deg sd against 3.1-4.2) at no cost
to depth, but cost the Heavy's buoyancy step (0.47-0.55 x ALT_HOLD against 0.35-0.43, twice the heave
force sd): both frames' yaw fits were untrusted, so the gains stood on the base's inertia, which on
the Heavy is above the fit's whole interval."""
START_WC_RAD_S = 6.0
START_WO_RAD_S = 20.0
"""Where the search of RPD's and PD's heave gains starts on the fitted mass: the best configuration measured
on ArduSub's SITL (``ardusub_sitl_imu.toml``: PD wc 6 rad/s, observer 20 rad/s)."""
MIN_GAIN = 0.03
"""A search result is kept only if it costs this much less than the start on the twin (its noise)."""
COMMISSIONED_AXES = "z,yaw"
"""The axes the written preset closes by default: the ones commissioning identifies (heave and yaw; x, y
need a position fix; ArduSub's MANUAL stabilises none of them). ``--axes`` asks for more."""
REACHED_NOT_IDENTIFIED = {"vectored_6dof": "roll and pitch"}
"""Axes a frame's allocation reaches that commissioning does not identify. On the BlueROV2 Heavy's frame,
closed on the base preset's roll/pitch model, they limit-cycled on ArduSub's SITL (8 Hz, 4 N m of
torque sd: its vertical thrusters act on a 0.25 m arm where the Heavy preset has 0.12 m for pitch, and
with the 42 ms delay the observer's loop gain was too high); the Heavy is stable in roll and pitch by
its buoyancy."""
SERVO_RATE_HZ = 50.0
"""SERVO_OUTPUT_RAW rate asked for while commissioning (the heave and yaw fits read it; the link's own is 10 Hz)."""


class Say:
    """One-line messages on standard error, prefixed."""

    def __call__(self, text: str) -> None:
        sys.stderr.write(f"groundstation commission: {text}\n")
        sys.stderr.flush()


say = Say()


def _load_state(path: Path, base: str, fresh: bool) -> dict[str, Any]:
    if fresh or not path.is_file():
        return {}
    state = json.loads(path.read_text())
    return state if state.get("base") == base else {}


def _save(path: Path, state: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(state, indent=1, default=float))
    tmp.replace(path)


class PlanProgress:
    """The progress bar over the plan's seconds, advanced by a thread from the stage being flown; it
    appears once the checks have passed (a refused vehicle gets its one line, nothing else)."""

    def __init__(self, stages: list[str]) -> None:
        self.stages = stages
        self.total = sum(PLAN_S[s] for s in stages)
        self.progress: Progress | None = None
        self.done = 0.0
        self.stage = ""
        self.t0 = time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="commission-progress", daemon=True)

    def start(self, stage: str) -> None:
        if self.stage:
            self.done += PLAN_S.get(self.stage, 0)
        self.stage, self.t0 = stage, time.monotonic()
        if self.progress is None and stage != "checks":
            self.progress = Progress("commission", self.total, "s of the plan")
            self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(1.0):
            now = min(time.monotonic() - self.t0, 0.95 * PLAN_S.get(self.stage, 0))
            if self.progress is not None:
                self.progress.set(self.done + now)

    def close(self, complete: bool) -> None:
        self._stop.set()
        if self.progress is None:
            return
        self._thread.join(timeout=2.0)
        if complete:
            self.progress.set(self.total)
        self.progress.close()


def _start_gains(controller: str, params: Any) -> dict[str, Any]:
    """The search's start: for PD and RPD the best configuration measured on the SITL, on the fitted mass."""
    m = heave_params(params).mass_kg
    pd = {"kp_n_m": m * START_WC_RAD_S**2, "kd_n_s_m": 2.0 * m * START_WC_RAD_S, "kd_filter_hz": 0.0}
    pd.update(_yaw_gains(params))
    if controller == "pd":
        return pd
    if controller == "rpd":
        wo = START_WO_RAD_S
        return {**pd, "k1": 2.0 * wo, "k2": wo * wo, "mu1": 0.05, "gamma": 0.1, "k_hat_max": 0.5}
    return {}


def _flip_note(fc: checks.FrameCheck, params: Any) -> str:
    if not fc.flipped:
        return f"frame {fc.frame}, MOT_n_DIRECTION {list(fc.directions)}: every thruster as the preset has it"
    names = ", ".join(params.thruster_names[i] for i in fc.flipped)
    return (
        f"frame {fc.frame}, MOT_n_DIRECTION {list(fc.directions)}: the preset counts thrusters {names} the other "
        "way round (their positive command is the motor's negative output): harmless, the link's mixer comes "
        "from the preset's allocation"
    )


def _checks(session: VehicleSession, args: argparse.Namespace, base: Any, state: dict[str, Any]) -> dict[str, Any]:
    """Link and frame checks; raises ``CommissionAbort`` with every problem (nothing flown)."""
    link = session.link
    facts = checks.gather_facts(link, have_key=session.signing_key is not None, ekf_s=args.ekf_timeout)
    problems = checks.link_problems(facts, args.link, GCS_SYSTEM_ID, args.set_gcs_sysid)
    fc, frame_problems = checks.frame_check(facts, base, args.vehicle) if facts.heartbeat else (None, [])
    problems += frame_problems
    if facts.heartbeat:
        problems += checks.depth_problems(args.min_depth, args.max_depth, depth_rating_m(args.vehicle), facts.fence)
    if problems:
        raise CommissionAbort("\n".join(problems))
    notes = []
    if checks.sysid_fix_needed(facts, GCS_SYSTEM_ID):
        session.guard.change(facts.gcs_param, GCS_SYSTEM_ID)
        notes.append(
            f"{facts.gcs_param} was {facts.gcs_sysid:.0f}: set to {GCS_SYSTEM_ID} for the command, put back at the end"
        )
    rates = ", ".join(
        f"{k} {facts.delivered_hz.get(k, 0):.0f}/{facts.requested_hz.get(k, 0):.0f} Hz" for k in checks.CHECKED_STREAMS
    )
    notes += [
        f"heartbeat from the vehicle; streams delivered/asked: {rates}",
        f"EKF vertical velocity valid; HIGHRES_IMU present; {facts.gcs_param} {GCS_SYSTEM_ID} pilots",
        "signing: "
        + (
            "on (the vehicle signs, we sign)"
            if facts.vehicle_signs and facts.have_key
            else "off (anyone on this network can command the vehicle: see docs/ardusub/signing.md)"
        ),
    ]
    assert fc is not None
    notes.append(_flip_note(fc, base))
    if facts.sitl:
        notes.append(
            "the vehicle is a simulator (SITL): scored on its true depth (SIM_STATE), buoyancy steps by SIM_BUOYANCY"
        )
    return {
        "notes": notes,
        "frame": fc.frame,
        "motor_directions": list(fc.directions),
        "flipped": list(fc.flipped),
        "sitl": facts.sitl,
        "gcs_param": facts.gcs_param,
    }


def _measure(flights: Flights, base: Any, short: bool) -> Callable[[], dict[str, Any]]:
    """Fly the measurements (the flight's loop stays armed for the excitations); returns what computes
    their results from the recorded samples, once the vehicle is safe at the surface."""
    flights.rest(3.0 if short else 5.0)
    loop = flights.dive_and_hold(8.0 if short else 12.0)
    edges = flights.pulses(loop, 2 if short else 4)
    zone_windows = flights.zone(loop)
    flown = flights.steps(loop)
    return lambda: _measured(flights, base, edges, zone_windows, flown)


def _measured(
    flights: Flights, base: Any, edges: list[float], zone_windows: list[Any], flown: list[tuple[float, str]]
) -> dict[str, Any]:
    """The measurements' results (module ``measure``) from the recorded samples."""
    rest = measure.imu_noise(flights.session.rows_in("rest"))
    depth = measure.depth_noise(flights.session.rows_in("hold"))
    delays = measure.actuation_delay(flights.session.rows, edges)
    good = sorted(d for d in delays if math.isfinite(d))
    if not good:
        raise CommissionAbort("actuation delay: no throttle pulse showed in the IMU (are the thrusters on?)")
    zone_us = measure.zero_zone(zone_windows)
    steps = measure.step_forces([(lv, flights.session.rows_in(ph)) for lv, ph in flown])
    step_rows = [flights.session.rows_in(ph) for _, ph in flown]
    imu_hold = measure.imu_noise(step_rows)
    flown_rows = [r for r in flights.session.rows if r.phase not in ("", "rest") and r.telemetry.vehicle_armed]
    accel_psd = max(rest.psd, IMU_PSD_FLOOR) if math.isfinite(rest.psd) else IMU_PSD_FLOOR
    choice = measure.choose_estimator(flown_rows, depth.sd_m, accel_candidates=(accel_psd,))
    scale = _depth_scale(flights)
    zone_axis = (zone_us if math.isfinite(zone_us) else 0.0) / measure.PWM_PER_AXIS_US
    tmap = measure.thrust_map(steps, zone_axis)
    tf = model.thruster_model(base, tmap, steps, zone_us if math.isfinite(zone_us) else 0.0)
    return {
        "imu_bias_m_s2": rest.bias_m_s2,
        "imu_sd_m_s2": rest.sd_m_s2,
        "imu_hold_sd_m_s2": imu_hold.sd_m_s2,
        "imu_interval_s": imu_hold.interval_s,
        "imu_white_psd": imu_hold.psd,
        "imu_rest_psd": rest.psd,
        "imu_accel_psd": choice.accel_psd,
        "imu_bias_psd": IMU_BIAS_PSD,
        "estimator_scores_m": {f"{a:g}/{b:g}": v for (a, b), v in choice.scores_m.items()},
        "estimator_scored_on": choice.scored_on,
        "depth_sd_m": depth.sd_m,
        "depth_rate_hz": depth.rate_hz,
        "depth_offset_ekf_m": depth.offset_ekf_m,
        "depth_offset_truth_m": depth.offset_truth_m,
        **scale,
        "actuation_delays_s": delays,
        "actuation_delay_s": good[len(good) // 2],
        "zone_windows": [(w.level, w.accel_change_m_s2, w.noise_m_s2) for w in zone_windows],
        "zone_us": zone_us if math.isfinite(zone_us) else 0.0,
        "zone_measured": math.isfinite(zone_us),
        "step_levels": list(steps.levels),
        "step_force_per_kg": list(steps.force_per_mass),
        "step_drag_per_kg": steps.drag_per_mass,
        "k_up_n": tf.k_up_n,
        "k_down_n": tf.k_down_n,
        "max_forward_n": tf.max_forward_n,
        "max_reverse_n": tf.max_reverse_n,
        "steps_mass_kg": tf.mass_kg,
        "steps_drag_n_s2_m2": tf.drag_n_s2_m2,
        "thrust_anchor": tf.anchor,
    }


def _thrusters_file(out: Path, base_ref: str, base: Any, m: dict[str, Any]) -> Path:
    tf = model.ThrusterFit(
        m["max_forward_n"],
        m["max_reverse_n"],
        m["k_up_n"],
        m["k_down_n"],
        m["steps_mass_kg"],
        m["steps_drag_n_s2_m2"],
        m["zone_us"],
        m["thrust_anchor"],
    )
    path = out / "flights" / "thrusters.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(model.thruster_overlay(base_ref, base, tf, 0.0))
    return path


def _fit_job(job: tuple[str, Any]) -> Any:
    """One fit in a worker process (module level): ("heave" | "heave-depth" | "yaw", its arguments)."""
    import warnings

    kind, a = job
    fit = {"heave": model.fit_heave_imu, "heave-depth": model.fit_heave, "yaw": model.fit_yaw}[kind]
    warnings.simplefilter("ignore", RuntimeWarning)  # a trial step that overflows is the solver's to reject
    try:
        return kind, fit(*a), None
    except (IdentifyError, ValueError) as err:
        return kind, None, str(err)


def _fit_args(
    kind: str, thrusters: Path, state: dict[str, Any], args: argparse.Namespace, base: Any
) -> tuple[Any, ...]:
    ident, m = state["identify"], state["measure"]
    tlog = Path(ident["tlog"])
    dirs = model.flip_directions(base.n_thrusters, state["checks"]["flipped"])
    if kind == "heave":
        return (tlog, thrusters, tuple(ident["heave_window"]), m["zone_us"], dirs)
    if kind == "heave-depth":
        return (tlog, thrusters, tuple(ident["heave_window"]), m["zone_us"], args.min_depth, dirs)
    return (tlog, thrusters, tuple(ident["yaw_window"]), m["zone_us"], dirs)


def _fit_result(future: Any) -> Any:
    """The fit, or ``CommissionAbort`` when it failed its guards."""
    kind, fit, err = future.result()
    if err is not None:
        raise CommissionAbort(f"the {kind} fit failed its guards: {err}")
    return fit


class FitPool:
    """Two worker processes for the fits, below the loop and the vehicle's own software (nice 10).

    They start at once (``__init__``), while nothing flies: starting them between two flights took
    seconds on a busy machine, long enough for ArduSub's pilot-input failsafe (3 s without
    MANUAL_CONTROL). On an abort they are stopped at once: the vehicle is made safe first, not
    after a fit has finished.
    """

    def __init__(self) -> None:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        self.pool = ProcessPoolExecutor(max_workers=2, mp_context=ctx, initializer=os.nice, initargs=(10,))
        for f in [self.pool.submit(_warm) for _ in range(2)]:
            f.result()

    def submit(self, fn: Callable[..., Any], *args: Any) -> Any:
        return self.pool.submit(fn, *args)

    def close(self, aborted: bool) -> None:
        if aborted:
            for proc in list(getattr(self.pool, "_processes", {}).values()):
                proc.terminate()
            self.pool.shutdown(wait=False, cancel_futures=True)
        else:
            self.pool.shutdown(wait=True)


def _warm() -> None:
    """Nothing: starts a worker (and imports what the fits need)."""
    import groundstation.commission.model  # noqa: F401


def _flush_tlog(session: VehicleSession) -> None:
    if session.link.tlog is not None:
        session.link.tlog.flush()


def _twin_sensors(m: dict[str, Any], rate_hz: float) -> twin.TwinSensors:
    return twin.TwinSensors(
        depth_rate_hz=m["depth_rate_hz"] if math.isfinite(m["depth_rate_hz"]) else 10.0,
        depth_noise_m=m["depth_sd_m"],
        imu_bias_m_s2=m["imu_bias_m_s2"],
        imu_psd=m["imu_accel_psd"],
        delay_ticks=max(0, int(round(m["actuation_delay_s"] * rate_hz))),
    )


def _estimator(m: dict[str, Any]) -> dict[str, Any]:
    return {
        "mode": "imu",
        "imu_accel_psd": float(m["imu_accel_psd"]),
        "imu_bias_psd": float(m.get("imu_bias_psd", IMU_BIAS_PSD)),
        "imu_depth_sd_m": float(m["depth_sd_m"]),
    }


def _estimator_source(m: dict[str, Any]) -> str:
    """Where the written filter's noise figures came from (its [estimator] comment)."""
    rest = m.get("imu_rest_psd", math.nan)
    return (
        f"the accelerometer's noise density at rest ({rest:.3g}: sd^2 x sample interval), at least "
        f"{IMU_PSD_FLOOR:g}; with thrusters running its samples vary by {m['imu_hold_sd_m_s2']:.3g} m/s^2, "
        "mostly the vehicle's own acceleration"
    )


def _bias_source(m: dict[str, Any]) -> str:
    """Where the written filter's bias random walk came from (its [estimator] comment)."""
    scores = m.get("estimator_scores_m", {})
    shown = ", ".join(f"{k.split('/')[-1]} {1e3 * v:.2f} mm" for k, v in sorted(scores.items(), key=lambda kv: kv[1]))
    return (
        f"a steady bias (a flight of minutes cannot measure its drift); the flight's scores, not used: "
        f"{m.get('estimator_scored_on', '')} ({shown})"
    )


def _axes_source(frame: str) -> str:
    """Why the written preset closes ``COMMISSIONED_AXES`` on ``frame`` (its [control] axes comment)."""
    why = "the axes commissioning identifies (ArduSub's MANUAL stabilises nothing)"
    if frame in REACHED_NOT_IDENTIFIED:
        why += (
            f"; {REACHED_NOT_IDENTIFIED[frame]} are reachable but not identified: closed on the base's model they "
            "limit-cycled on ArduSub's SITL (--axes z,roll,pitch,yaw once they are identified)"
        )
    return why


YAW_GAINS = ("kp_yaw_nm_rad", "kd_yaw_nm_s_rad")


def _yaw_gains(params: Any) -> dict[str, float]:
    """PD on the yaw axis at ``WC_YAW_RAD_S``, critically damped, on ``params``' yaw inertia (I_z - N_r)."""
    pd = pd_gains(params, WC_YAW_RAD_S)
    return {k: pd[k] for k in YAW_GAINS}


def _on_written_yaw(gains: dict[str, Any], preset: Path) -> dict[str, Any]:
    """Each controller's tuned gains with the yaw gains on the yaw inertia ``preset`` was written with.

    The twin tunes heave while the yaw fit still runs, so the search starts (and keeps) yaw gains on
    the base's inertia; once the fit is written (where trusted) they are set on it."""
    yaw = _yaw_gains(load_vehicle(preset))
    return {c: {**g, **{k: yaw[k] for k in YAW_GAINS if k in g}} for c, g in gains.items()}


def _tune(preset: Path, m: dict[str, Any], args: argparse.Namespace, out: Path) -> dict[str, Any]:
    """RPD and its rivals tuned on the twin with the same budget; returns each one's gains and costs."""
    from groundstation.analysis.pool import WorkerPool

    sensors = _twin_sensors(m, args.rate)
    depth = 0.5 * (args.min_depth + args.max_depth)
    cases = twin.write_twin_files(out / "twin", sensors, depth)
    names = ("hold", "step", "change") if args.short else tuple(cases)
    params = load_vehicle(preset)
    results: dict[str, Any] = {"cases": list(names), "budget": args.budget, "controllers": {}}
    with WorkerPool(args.workers) as workers:  # one set of worker processes for every controller's search
        for controller in ("rpd", *args.rivals):
            setting = twin.TwinSetting(
                vehicle=str(preset),
                controller=controller,
                cases=names,
                case_specs=tuple(cases.values()),
                sensors=sensors,
                depth_m=depth,
                fusion=_estimator(m),
                actuation_delay_s=m["actuation_delay_s"],
                rate_hz=args.rate,
            )
            results["controllers"][controller] = _tune_one(setting, _start_gains(controller, params), args, workers)
    return results


def _tune_one(
    setting: twin.TwinSetting, start: dict[str, Any], args: argparse.Namespace, workers: Any
) -> dict[str, Any]:
    """One controller searched on the twin over ``workers``: its gains (the start's unless 3 % better), costs."""
    from groundstation.study.tune import Search
    from groundstation.study.tune import tune as cma_tune

    knobs = twin.TWIN_KNOBS.get(setting.controller)
    res = cma_tune(
        setting,
        args.budget,
        label=f"tune {setting.controller} on the twin",
        runner=workers,
        evaluate_fn=twin.evaluate,
        start=start,
        knobs=knobs,
    )
    better = res.terms["cost"] < (1.0 - MIN_GAIN) * res.start_terms["cost"]
    return {
        "gains": res.gains if better else Search(setting, start, knobs).gains([0.0] * 9),
        "cost": res.terms["cost"],
        "rmse_mm": res.terms["rmse_mm"],
        "start_cost": res.start_terms["cost"],
        "evaluations": res.evaluations,
        "kept": "tuned" if better else f"start (the search's best is not {100 * MIN_GAIN:.0f} % better on the twin)",
    }


def _write_preset(
    path: Path,
    args: argparse.Namespace,
    base: Any,
    state: dict[str, Any],
    heave: Any,
    yaw: Any,
    gains: dict[str, Any],
    gains_source: str,
) -> None:
    m, chk = state["measure"], state["checks"]
    zone = int(round(m["zone_us"]))
    k_mean = 0.5 * (m["k_up_n"] + m["k_down_n"])
    ardusub: dict[str, Any] = {}
    if not chk["flipped"]:
        ardusub = {"frame": chk["frame"], "motor_directions": [int(d) for d in chk["motor_directions"]]}
    ardusub["heave_map"] = {
        "quadratic_n": round(k_mean, 3),
        "zone": zone / measure.PWM_PER_AXIS_US,
        "method": f"groundstation commission: throttle steps, F_up = k a|a|, k up {m['k_up_n']:.2f} N, down "
        f"{m['k_down_n']:.2f} N ({m['thrust_anchor']})",
    }
    sources = {
        "thrusters": f"throttle steps; {m['thrust_anchor']}",
        "ardusub.frame": "FRAME_CONFIG read from the vehicle",
        "ardusub.motor_directions": "MOT_n_DIRECTION read from the vehicle",
        "axes": "--axes" if args.axes != "auto" else _axes_source(chk["frame"]),
        "estimator.mode": "the IMU-aided depth estimate (HIGHRES_IMU present)",
        "estimator.imu_accel_psd": _estimator_source(m),
        "estimator.imu_bias_psd": _bias_source(m),
        "estimator.imu_depth_sd_m": f"depth reading noise at a hold ({m['depth_rate_hz']:.1f} Hz readings)",
        "link.actuation_delay_s": f"median of {len(m['actuation_delays_s'])} throttle pulses, "
        "command -> half-way IMU response",
        "link.esc_zone_us": "small throttle inputs either side of neutral"
        if m.get("zone_measured")
        else "not resolved: 0 kept",
        "link.realtime": "a loop on a real link runs real time",
        "link.down_correction_s": "the tilt correction the flights (and the estimator's choice) were recorded with",
    }
    axes = args.axes if args.axes != "auto" else COMMISSIONED_AXES
    commission = {
        "base": args.vehicle,
        "link": args.link,
        "imu_bias_m_s2": m["imu_bias_m_s2"],
        "imu_rest_sd_m_s2": m["imu_sd_m_s2"],
        "depth_offset_ekf_m": m["depth_offset_ekf_m"],
        "depth_offset_truth_m": m["depth_offset_truth_m"],
        "actuation_delays_s": [float(d) for d in m["actuation_delays_s"]],
        "steps_mass_kg": m["steps_mass_kg"],
        "k_up_n": m["k_up_n"],
        "k_down_n": m["k_down_n"],
        "thrusters_flipped": [base.thruster_names[i] for i in chk["flipped"]],
    }
    text = write.preset_text(
        name=args.name,
        base_ref=args.vehicle if args.vehicle in list_vehicles() else str(vehicle_path(args.vehicle).resolve()),
        base=base,
        heave=heave,
        yaw=yaw,
        thrusters={
            "description": f"measured by groundstation commission: u|u| beyond a {zone} us zero zone",
            "max_forward_n": m["max_forward_n"],
            "max_reverse_n": m["max_reverse_n"],
        },
        ardusub=ardusub,
        estimator=_estimator(m),
        link={
            "actuation_delay_s": round(float(m["actuation_delay_s"]), 3),
            "esc_zone_us": zone,
            "realtime": True,
            "down_correction_s": args.down_correction,
        },
        axes=axes,
        gains=gains,
        gains_source=gains_source,
        commission=commission,
        sources=sources,
    )
    path.write_text(text)


def _verify(session: VehicleSession, preset: Path, args: argparse.Namespace, state: dict[str, Any]) -> dict[str, Any]:
    """The written preset flown as ``run`` flies it, then ALT_HOLD as a pilot; scored."""
    params = load_vehicle(preset)
    settings = resolve_flight(preset, args.link, {})
    tlog = _next_tlog(Path(args.out))
    link_options = {
        **mavlink_link_options(preset, params, settings.wrench_mapping),
        "down_correction_s": settings.down_correction_s,
    }
    session.switch_vehicle(params, link_options, str(tlog.relative_to(Path(args.out))))
    make, names = controller_factory(params, str(preset), settings.gains_file, settings.inline_gains)
    plan = verify.VerifyPlan(depth_m=args.verify_depth or 0.5 * (args.min_depth + args.max_depth))
    if args.short:
        plan = verify.VerifyPlan(plan.depth_m, 0.3, 12.0, 6.0, 10.0, plan.step_n, 3.0, 10.0, 5.0)
    cfg = LoopConfig(
        rate_hz=args.rate,
        controller="rpd",
        controllers=names,
        trajectory=f"hold:{plan.depth_m}",
        axes=settings.axes,
        vehicle_id=args.id,
        vehicle_name=params.name,
        fusion=fusion_params(settings.fusion),
        actuation_delay_s=settings.actuation_delay_s,
        reference_limits=reference_limits(preset, params),  # depth changes shaped as run shapes them
        safety=SafetyConfig(stale_after_s=0.5, max_depth_m=args.max_depth + 0.6),
    )
    sitl = bool(state["checks"].get("sitl"))
    buoyancy = session.link.read_param("SIM_BUOYANCY") if sitl else None
    loop = session.make_loop(make, cfg)
    loop.log_event(f"settings: {settings.header()}")
    verify.fly_ours(session, loop, plan, buoyancy)
    verify.surface(session)
    verify.fly_althold(session, plan, buoyancy)
    zone = int(state["measure"]["zone_us"])
    dirs = model.flip_directions(params.n_thrusters, state["checks"]["flipped"])
    scores = verify.score_all(session, params, zone, plan, sitl, dirs)
    scores["plan"] = plan.__dict__
    scores["settings"] = settings.header()
    return scores


def run_commission(args: argparse.Namespace) -> int:
    """The command (module docstring); returns an exit code."""
    out = Path(args.out)
    args.name = args.name or f"{Path(args.vehicle).stem}-commissioned"
    args.rivals = tuple(r for r in (args.rivals.split(",") if isinstance(args.rivals, str) else args.rivals) if r)
    try:
        base = load_vehicle(args.vehicle)
        rating = depth_rating_m(args.vehicle)
        # the link's tilt correction as the base flies it: the flights, and the written preset, use it
        args.down_correction = resolve_flight(args.vehicle, args.link, {}).down_correction_s
    except ConfigError as err:
        say(str(err))
        return 2
    problems = checks.depth_problems(args.min_depth, args.max_depth, rating, {})
    if args.axes != "auto":
        try:
            parse_axes(args.axes)
        except ValueError as err:
            problems.append(f"--axes: {err}")
    if problems:
        for p in problems:
            say(p)
        return 2
    state_path = out / STATE_FILE
    state = _load_state(state_path, args.vehicle, args.fresh)
    state.update(base=args.vehicle, link=args.link, name=args.name, date=_dt.date.today().isoformat())
    state.setdefault("timing", {})
    if args.realtime:  # before any thread starts: the link's and zenoh's threads inherit it
        got = inherited_fifo(LOOP_THREADS_PRIORITY)
        if not got.startswith("SCHED_FIFO"):
            say(f"real-time scheduling refused by the OS ({got}); flying on the normal scheduler")
    operator, zsession = _operator(args)
    try:
        session = VehicleSession(
            args.link.removeprefix("mavlink:"),
            base,
            out,
            rate_hz=args.rate,
            link_options={
                **mavlink_link_options(args.vehicle, base, "auto"),
                "down_correction_s": args.down_correction,
            },
            signing_key_file=args.signing_key,
            operator=operator,
            tlog_path=_next_tlog(out),
        )
    except Exception as err:  # noqa: BLE001 - a bad URL or key: one line
        say(f"cannot open the link {args.link}: {err}")
        _close_operator(operator, zsession)
        return 2
    handlers = _install_signals(session)
    stages = [s for s in PLAN_S if not (s in state and s != "checks")]
    progress = PlanProgress(stages)
    code = 1
    try:
        code = _stages(session, args, base, state, state_path, progress, out)
    except CommissionAbort as err:
        for line in str(err).splitlines():
            say(line)
        code = 2 if "checks" not in state else 3
    finally:
        progress.close(code == 0 and "verify" in state)
        problems = session.close()
        for p in problems:
            say(f"could not restore: {p}")
        _restore_signals(handlers)
        _close_operator(operator, zsession)
        _save(state_path, state)
    return code


def _stages(
    session: VehicleSession,
    args: argparse.Namespace,
    base: Any,
    state: dict[str, Any],
    state_path: Path,
    progress: PlanProgress,
    out: Path,
) -> int:
    def timed(name: str, fn: Callable[[], Any]) -> Any:
        progress.start(name)
        t0 = time.monotonic()
        result = fn()
        state["timing"][name] = round(time.monotonic() - t0, 1)
        return result

    base_ref = args.vehicle if args.vehicle in list_vehicles() else str(vehicle_path(args.vehicle).resolve())
    state["checks"] = timed("checks", lambda: _checks(session, args, base, state))
    _save(state_path, state)
    if state["checks"]["sitl"]:
        session.enable_truth()
    session.remember_mode()
    session.link.request_stream("SERVO_OUTPUT_RAW", SERVO_RATE_HZ)  # the fits read the ESCs' PWM
    tuned = tune_process(args.realtime)
    say(f"checks passed ({', '.join(tuned) or 'normal scheduling'}); e-stop: groundstation tui --id {args.id}")
    flights = Flights(
        session, base, args.vehicle, FlightPlan(args.min_depth, args.max_depth, args.rate, short=args.short), out
    )
    pool = FitPool()  # its workers start now, disarmed at the surface
    aborted = True
    try:
        code = _flown(session, args, base, state, state_path, out, flights, timed, base_ref, pool)
        aborted = False
        return code
    finally:
        pool.close(aborted)


def _flown(
    session: VehicleSession,
    args: argparse.Namespace,
    base: Any,
    state: dict[str, Any],
    state_path: Path,
    out: Path,
    flights: Flights,
    timed: Callable[[str, Callable[[], Any]], Any],
    base_ref: str,
    pool: FitPool,
) -> int:
    """The stages from the measurements on (the fits' pool is started)."""
    ident = state.setdefault("identify", {})
    preset = out / f"{args.name}.toml"
    if not ("measure" in state and "heave_window" in ident and "yaw_window" in ident):  # one flight
        if session.link.tlog is not None:
            ident["tlog"] = str(session.link.tlog.path)
        measured = timed("measure", lambda: _measure(flights, base, args.short))
        ident["heave_window"] = list(timed("identify", flights.heave_excitation))
        ident["yaw_window"] = list(timed("identify-yaw", flights.yaw_excitation))
        verify.surface(session)  # the vehicle floats at the surface, disarmed, while the fits and the twin run
        flights.end()
        _flush_tlog(session)
        state["measure"] = measured()
        _save(state_path, state)
        _say_measure(state["measure"])
        _say_water(state["measure"])
    thrusters = _thrusters_file(out, base_ref, base, state["measure"])
    heave_job = pool.submit(_fit_job, ("heave", _fit_args("heave", thrusters, state, args, base)))
    yaw_job = pool.submit(_fit_job, ("yaw", _fit_args("yaw", thrusters, state, args, base)))
    heave = _fit_result(heave_job)
    ident["heave"] = model.fit_summary(heave)
    _save(state_path, state)
    _say_fit(heave, None, base)
    start = {c: _start_gains(c, base) for c in ("rpd", "pd")}
    _write_preset(preset, args, base, state, heave, None, start, "the search's start (not yet tuned)")
    if "tune" not in state:
        state["tune"] = timed("tune", lambda: _tune(preset, state["measure"], args, out))
        _save(state_path, state)
    # the depth readings' fit is a cross-check the tuning does not need: it starts once the tuning is done
    # (the twin's runs and the yaw fit have the cores until then) and ends while the vehicle verifies
    depth_job = pool.submit(_fit_job, ("heave-depth", _fit_args("heave-depth", thrusters, state, args, base)))
    yaw = _fit_result(yaw_job)
    ident["yaw"] = model.fit_summary(yaw)
    _say_fit(None, yaw, base)
    _save(state_path, state)
    gains = {c: _gains_table(c, r["gains"]) for c, r in state["tune"]["controllers"].items()}
    source = f"tuned on the twin ({state['tune']['budget']} runs each)"
    _write_preset(preset, args, base, state, heave, yaw, gains, source)
    gains = _on_written_yaw(gains, preset)  # read back: the yaw inertia the preset flies with
    _write_preset(preset, args, base, state, heave, yaw, gains, source)
    say(f"wrote {preset}")
    if not args.no_verify:
        state["verify"] = timed("verify", lambda: _verify(session, preset, args, state))
        _save(state_path, state)
    kind, depth_fit, err = depth_job.result()
    ident["heave_depth"] = model.fit_summary(depth_fit) if depth_fit is not None else {"_error": err}
    _save(state_path, state)
    (out / "report.md").write_text(write.report_text(state, preset))
    say(f"wrote {out / 'report.md'}")
    ver = state.get("verify", {})
    if "step_ratio" in ver or "hold_ratio" in ver:
        key = "step" if "step_ratio" in ver else "hold"
        say(
            f"verified: {key} depth sd ours {ver['ours'][key]['depth_sd_mm']:.2f} mm, ALT_HOLD "
            f"{ver['alt'][key]['depth_sd_mm']:.2f} mm ({ver[f'{key}_ratio']:.2f}x, {ver['depth_source']})"
        )
    return 0


def _gains_table(controller: str, gains: dict[str, Any]) -> dict[str, Any]:
    """The tuned gains as a preset table (plain numbers and flags)."""
    return {k: (float(v) if isinstance(v, int | float) and not isinstance(v, bool) else v) for k, v in gains.items()}


def _depth_scale(flights: Flights) -> dict[str, Any]:
    """The depth readings' scale against the IMU through the heave excitation (``measure.depth_scale``),
    with the water's specific gravity it implies: what the link computed depth with, times the scale."""
    detail = flights.session.link.stats().detail
    density = float(detail.get("water_density_kg_m3", math.nan))
    computed_for = density * GRAVITY_M_S2 / ARDUSUB_PA_PER_M
    try:
        scale = measure.depth_scale(flights.session.rows_in("heave"))
    except ValueError as err:
        return {"depth_scale": math.nan, "depth_scale_stderr": math.nan, "depth_scale_note": str(err)}
    return {
        "depth_scale": scale.ratio,
        "depth_scale_stderr": scale.stderr,
        "depth_specific_gravity": computed_for,
        "water_specific_gravity": computed_for * scale.ratio,
        "water_differs": scale.water_differs(),
    }


def _say_water(m: dict[str, Any]) -> None:
    """One line when the depth's water is not the vehicle's (``measure.DepthScale.water_differs``)."""
    if not m.get("water_differs"):
        return
    say(
        f"the depth readings move {100.0 * (m['depth_scale'] - 1.0):+.1f} % "
        f"(+-{100.0 * m['depth_scale_stderr']:.1f}) against the IMU's motion: the depth is computed for water "
        f"of specific gravity {m['depth_specific_gravity']:.3f} and the vehicle's is about "
        f"{m['water_specific_gravity']:.3f}; set BARO_SPEC_GRAV to it (fresh water 1.000, sea water about 1.024) "
        "and commission again: with the wrong water every depth change is that much off, and the depth "
        "estimate, which trusts the IMU, creeps after each one"
    )


def _say_measure(m: dict[str, Any]) -> None:
    say(
        f"measured: IMU bias {m['imu_bias_m_s2']:+.4f} m/s^2, noise {m['imu_hold_sd_m_s2']:.4f} m/s^2 (hold); "
        f"depth noise {1e3 * m['depth_sd_m']:.1f} mm at {m['depth_rate_hz']:.1f} Hz; actuation delay "
        f"{1e3 * m['actuation_delay_s']:.0f} ms; zero zone {m['zone_us']:.0f} us; heave thrust up "
        f"{m['k_up_n']:.1f} N / down {m['k_down_n']:.1f} N at full throttle"
    )


def _say_fit(heave: Any, yaw: Any, base: Any) -> None:
    if heave is not None:
        e = heave.estimates
        m = e["mass_kg"]
        say(
            f"heave: m + m_A {m.value:.3f} kg [{m.interval[0]:.3f}, {m.interval[1]:.3f}], "
            f"B - W {e['net_buoyancy_n'].value:.3f} N, drag {e['linear_damping_n_s_m'].value:.2f} N s/m + "
            f"{e['quadratic_damping_n_s2_m2'].value:.1f} N s^2/m^2"
        )
        if m.value <= base.mass_kg:
            say(
                f"the preset's mass_kg {base.mass_kg:g} kg is above the fitted total {m.value:.3f} kg: the "
                "preset's mass is wrong (weigh the vehicle); the fitted total is written as its mass"
            )
    if yaw is not None:
        y = yaw.estimates
        say(
            f"yaw: I_z - N_r {y['inertia_kg_m2'].value:.4f} kg m^2, "
            f"drag {y['quadratic_damping_n_m_s2_rad2'].value:.3f} N m s^2/rad^2"
        )


def _next_tlog(out: Path) -> Path:
    """``DIR/flights/session-N.tlog``, N one more than the last (a resumed run keeps the earlier ones)."""
    folder = out / "flights"
    folder.mkdir(parents=True, exist_ok=True)
    n = 1 + max(
        (int(p.stem.split("-")[-1]) for p in folder.glob("session-*.tlog") if p.stem.split("-")[-1].isdigit()),
        default=0,
    )
    return folder / f"session-{n}.tlog"


def _operator(args: argparse.Namespace) -> tuple[Any, Any]:
    """A zenoh operator port for the TUI's e-stop (None if zenoh cannot open: then Ctrl-C only)."""
    from drivers.zenoh.session import DEFAULT_LOOP_ENDPOINT, open_session
    from groundstation.runtime.operator import ZenohOperatorPort

    try:
        zs = open_session(
            listen=args.listen or [DEFAULT_LOOP_ENDPOINT], connect=[], lease_ms=1000, config_file=args.zenoh_config
        )
    except Exception as err:  # noqa: BLE001
        say(f"no operator port (the TUI's e-stop): {err}; Ctrl-C stops the command")
        return None, None
    return ZenohOperatorPort(zs, args.id), zs


def _close_operator(operator: Any, zsession: Any) -> None:
    if operator is not None:
        operator.close()
    if zsession is not None:
        zsession.close()


def _install_signals(session: VehicleSession) -> dict[int, Any]:
    if threading.current_thread() is not threading.main_thread():
        return {}

    def stop(signum: int, frame: FrameType | None) -> None:
        session.abort("Ctrl-C" if signum == signal.SIGINT else "SIGTERM")

    return {s: signal.signal(s, stop) for s in (signal.SIGINT, signal.SIGTERM)}


def _restore_signals(handlers: dict[int, Any]) -> None:
    for s, h in handlers.items():
        signal.signal(s, h)


def run_from_args(args: argparse.Namespace) -> int:
    """CLI entry."""
    if not str(args.link).startswith("mavlink:"):
        say(f"--link {args.link!r}: expected mavlink:URL (commissioning flies a vehicle over MAVLink)")
        return 2
    return run_commission(args)


__all__ = ["load_gains", "pd_gains", "run_commission", "run_from_args"]
