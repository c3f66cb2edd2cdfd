"""The control loop's status record, published on ``auv/<id>/loop/status`` (JSON, v1).

Fields (all SI; the TUI and scripts read exactly these):
``t_s, seq, id, vehicle, state, reason, controller, controllers, trajectory,
trajectory_running, trajectory_time_s, ref_depth_m, depth_m, depth_rate_m_s,
error_m, heave_force_n, saturated, disturbance_est_n, k_hat, info{feedforward_n, p_term_n,
d_term_n, disturbance_term_n, sign_term_n, disturbance_est_m_s2, k_hat, error_m,
error_rate_m_s, saturated} (the controller's heave terms),
commands[], gains{}, link{connected, rate_hz, sample_age_s, received, rejected,
dropped, sent}, loop{rate_hz, achieved_hz, ticks, missed, p50_late_us,
p99_late_us, max_late_us}, alarm (null | {text, since_s, acked}), log_path``, and for multi-axis
control: ``axes`` (the closed-loop axes), ``axis_sets`` (what ``set_axes`` accepts), ``has_position``,
``pose`` and ``ref_pose`` ({x_m, y_m, z_m, roll_rad, pitch_rad, yaw_rad}, angles wrapped to [-pi, pi)),
``axis`` ({name: {error, command, disturbance, disturbance_est}} for every axis under control:
error m / rad, command and disturbance (the observer's M_eta d_hat, or PID's integrator) N / N m),
``shortfall`` (commanded minus delivered body wrench [X, Y, Z, K, M, N]) and ``pilot``
({X_n, Y_n, N_nm, rates}: the pilot's open-loop wrench and set-point rates).
Reliability: ``control`` ({holder, tag, since_s, expires_in_s, previous, refused}: who is in
control, ``runtime.control_lease``), ``safety`` ({latched, grace_s, failsafes, dropouts, latches}: the
failsafe policy's counters, ``runtime.safety``) and ``operator`` ({rejected}: malformed requests).

``disturbance_est_n`` is the observer's disturbance estimate expressed as a
force, ``m_z * d_hat`` (N, positive down): extra buoyancy shows as negative.
``loop.achieved_hz`` is ticks per wall-clock second since the run started.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from groundstation.core.frames import ssa
from groundstation.core.types import LinkStats
from groundstation.logs.tick_record import TickRecord


@dataclass(frozen=True, slots=True)
class LoopView:
    """What the status shows besides the last tick: the loop's settings, modes and counters."""

    vehicle_id: str
    vehicle_name: str
    rate_hz: float
    controllers: tuple[str, ...]
    trajectory: str
    trajectory_running: bool
    trajectory_time_s: float
    gains: dict[str, Any]
    link: LinkStats
    ticks: int
    missed: int
    achieved_hz: float
    p50_late_us: float
    p99_late_us: float
    max_late_us: float
    alarm: dict[str, Any] | None
    log_path: str | None
    heave_mass_kg: float
    has_position: bool = False
    axis_sets: tuple[str, ...] = ()
    control: dict[str, Any] | None = None
    safety: dict[str, Any] | None = None
    operator: dict[str, Any] | None = None


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def _clean(obj: Any) -> Any:
    """Replace non-finite floats (anywhere in the record) by None: JSON has no NaN."""
    if isinstance(obj, float):
        return _finite(obj)
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def heave_info(r: TickRecord) -> dict[str, Any]:
    """The controller's heave terms by the status record's names (zeros when no controller ran)."""
    z = r.heave
    return {
        "feedforward_n": z.feedforward,
        "p_term_n": z.p_term,
        "d_term_n": z.d_term,
        "disturbance_term_n": z.disturbance_term,
        "sign_term_n": z.sign_term,
        "disturbance_est_m_s2": z.disturbance_est,
        "k_hat": r.k_hat,
        "error_m": z.error,
        "error_rate_m_s": z.error_rate,
        "saturated": r.control.saturated if r.control else False,
    }


def _pose(values: tuple[float, ...]) -> dict[str, float]:
    x, y, z, roll, pitch, yaw = values
    return {"x_m": x, "y_m": y, "z_m": z, "roll_rad": _wrap(roll), "pitch_rad": _wrap(pitch), "yaw_rad": _wrap(yaw)}


def _wrap(angle: float) -> float:
    return ssa(angle) if math.isfinite(angle) else math.nan


def axis_info(r: TickRecord) -> dict[str, dict[str, float]]:
    """Per controlled axis: error (angles wrapped), command, disturbance estimate (N / N m) and d_hat."""
    out = {}
    for name in r.axes:
        a = r.axis(name)
        out[name] = {
            "error": a.error,
            "command": a.command,
            "disturbance": -a.disturbance_term,
            "disturbance_est": a.disturbance_est,
        }
    return out


def build_status(r: TickRecord, v: LoopView) -> dict[str, Any]:
    """The status record of the tick ``r`` with the loop's view ``v``."""
    info, link = heave_info(r), v.link
    return _clean(
        {
            "t_s": r.t_s,
            "seq": r.tick,
            "id": v.vehicle_id,
            "vehicle": v.vehicle_name,
            "state": r.state,
            "reason": r.reason,
            "controller": r.controller,
            "controllers": list(v.controllers),
            "trajectory": v.trajectory,
            "trajectory_running": v.trajectory_running,
            "trajectory_time_s": v.trajectory_time_s,
            "ref_depth_m": r.reference.pose[2],
            "depth_m": _finite(r.estimate.depth_m),
            "depth_rate_m_s": _finite(r.estimate.depth_rate_m_s),
            "error_m": info["error_m"],
            "heave_force_n": r.heave_force_alloc_n,
            "saturated": r.saturated,
            # Xi_hat is an acceleration (eq. 26); times the heave mass it is the force offset
            # the observer attributes to disturbance (e.g. extra buoyancy, N, positive down).
            "disturbance_est_n": v.heave_mass_kg * info["disturbance_est_m_s2"],
            "k_hat": info["k_hat"],
            "info": info,
            "commands": list(r.command.commands),
            "gains": v.gains,
            "link": {
                "connected": link.connected,
                "rate_hz": link.rate_hz,
                "sample_age_s": _finite(link.sample_age_s),
                "received": link.received,
                "rejected": link.rejected,
                "dropped": link.dropped,
                "sent": link.sent,
            },
            "loop": {
                "rate_hz": v.rate_hz,
                "achieved_hz": v.achieved_hz,
                "ticks": v.ticks,
                "missed": v.missed,
                "p50_late_us": v.p50_late_us,
                "p99_late_us": v.p99_late_us,
                "max_late_us": v.max_late_us,
            },
            "alarm": v.alarm,
            "log_path": v.log_path,
            "axes": list(r.axes),
            "axis_sets": list(v.axis_sets),
            "has_position": v.has_position,
            "pose": _pose(r.estimate.eta),
            "ref_pose": _pose(r.reference.pose),
            "axis": axis_info(r),
            "shortfall": list(r.shortfall),
            "control": v.control,
            "safety": v.safety,
            "operator": v.operator,
            "pilot": {
                "X_n": r.pilot.body_wrench[0],
                "Y_n": r.pilot.body_wrench[1],
                "N_nm": r.pilot.body_wrench[5],
                "rates": list(r.pilot.rates),
            },
        }
    )
