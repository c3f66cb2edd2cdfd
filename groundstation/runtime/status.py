"""The control loop's status record, published on ``auv/<id>/loop/status`` (JSON, v1).

Fields (all SI; the TUI and scripts read exactly these):
``t_s, seq, id, vehicle, state, reason, controller, controllers, trajectory,
trajectory_running, trajectory_time_s, ref_depth_m, depth_m, depth_rate_m_s,
error_m, heave_force_n, saturated, disturbance_est_n, k_hat, info{feedforward_n, p_term_n,
d_term_n, disturbance_term_n, sign_term_n, disturbance_est_m_s2, k_hat, error_m,
error_rate_m_s, saturated} (the controller's heave terms),
commands[], gains{}, link{connected, rate_hz, sample_age_s, received, rejected,
dropped, sent}, loop{rate_hz, achieved_hz, ticks, missed, p50_late_us,
p99_late_us, max_late_us}, alarm (null | {text, since_s, acked}), log_path``.

``disturbance_est_n`` is the observer's disturbance estimate expressed as a
force, ``m_z * d_hat`` (N, positive down): extra buoyancy shows as negative.
``loop.achieved_hz`` is ticks per wall-clock second since the run started.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from groundstation.control.interface import IDLE, ControlOutput

from groundstation.core.model import heave_params

if TYPE_CHECKING:
    from groundstation.runtime.loop import ControlLoop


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


def heave_info(out: ControlOutput | None) -> dict[str, Any]:
    """The controller's heave terms by the status record's names (zeros when no controller ran)."""
    z = out.heave if out is not None else IDLE
    return {"feedforward_n": z.feedforward, "p_term_n": z.p_term, "d_term_n": z.d_term,
            "disturbance_term_n": z.disturbance_term, "sign_term_n": z.sign_term,
            "disturbance_est_m_s2": z.disturbance_est, "k_hat": out.k_hat if out is not None else 0.0,
            "error_m": z.error, "error_rate_m_s": z.error_rate,
            "saturated": out.saturated if out is not None else False}


def build_status(loop: "ControlLoop") -> dict[str, Any]:
    """Assemble the status record from the loop's current state."""
    link = loop.link.stats()
    s = loop.stats
    hp = heave_params(loop.params)
    info = heave_info(loop.info)
    elapsed = loop.clock() - loop.started_s
    return _clean({
        "t_s": loop.t_s,
        "seq": loop.tick_count,
        "id": loop.cfg.vehicle_id,
        "vehicle": loop.cfg.vehicle_name or loop.params.name,
        "state": loop.safety.state.value,
        "reason": loop.safety.reason,
        "controller": loop.controller_name,
        "controllers": list(loop.cfg.controllers),
        "trajectory": loop.trajectory_spec,
        "trajectory_running": loop.trajectory_running,
        "trajectory_time_s": loop.trajectory_t_s,
        "ref_depth_m": loop.ref.depth_m,
        "depth_m": _finite(loop.estimator.depth_m),
        "depth_rate_m_s": _finite(loop.estimator.depth_rate_m_s),
        "error_m": info["error_m"],
        "heave_force_n": loop.last_force_n,
        "saturated": loop.saturated,
        # Xi_hat is an acceleration (eq. 26); times the heave mass it is the force offset
        # the observer attributes to disturbance (e.g. extra buoyancy, N, positive down).
        "disturbance_est_n": hp.mass_kg * info["disturbance_est_m_s2"],
        "k_hat": info["k_hat"],
        "info": info,
        "commands": list(loop.commands),
        "gains": loop.controller.gains(),
        "link": {
            "connected": link.connected, "rate_hz": link.rate_hz,
            "sample_age_s": _finite(link.sample_age_s), "received": link.received,
            "rejected": link.rejected, "dropped": link.dropped, "sent": link.sent,
        },
        "loop": {
            "rate_hz": loop.cfg.rate_hz,
            "achieved_hz": s.ticks / elapsed if elapsed > 0 else 0.0,
            "ticks": s.ticks, "missed": s.missed,
            "p50_late_us": s.percentile(50), "p99_late_us": s.percentile(99),
            "max_late_us": s.max_late_us,
        },
        "alarm": loop.alarm,
        "log_path": str(loop.recorder.path) if loop.recorder is not None else None,
    })
