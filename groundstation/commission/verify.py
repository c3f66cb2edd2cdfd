"""Verifying on the vehicle: our loop as ``groundstation run`` flies the preset, then ArduSub's ALT_HOLD.

Both fly the same plan (``VerifyPlan``) from the surface:

1. down to ``depth_m`` and settle; ``hold`` scored;
2. a depth change of ``change_m`` (ours: ``hold`` to the new depth, as the
   operator's command makes it; ALT_HOLD: the throttle stick down, neutral at
   the new depth, as a pilot flies it); ``change`` scored (overshoot, time to
   within 1 cm, sd once settled);
3. on a simulator (SITL), ``SIM_BUOYANCY`` raised by ``step_n`` after settling
   (a payload dropped); ``step`` scored;
4. a 10 s sway input (ours: the operator's pilot command; ALT_HOLD: the
   lateral stick); ``sway`` scored (heading and depth).

ALT_HOLD is flown as a pilot flies it: engaged at the surface before arming,
the stick to descend, neutral to hold, never switched to from MANUAL while
diving. The depth scored is the simulator's true depth where SIM_STATE exists,
else the vehicle's EKF depth (``depth_source`` says which); every figure is a
standard deviation about the window's own mean, so ALT_HOLD's own target
offset does not count. The heave force is the one the ESCs were given
(SERVO_OUTPUT_RAW through the commissioned thrusters), the same measure for both.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from groundstation.commission.vehicle import CommissionAbort, Row, VehicleSession
from groundstation.core.params import VehicleParams
from groundstation.core.types import ThrusterCommand
from groundstation.firmware.rig import servo_heave_force_n
from groundstation.runtime.loop import ControlLoop

STICK_DOWN_Z = 300
"""MANUAL_CONTROL z the pilot holds to descend in ALT_HOLD (500 neutral): a gentle dive."""
SWAY_STICK = 300
"""MANUAL_CONTROL y of the sway input (of +-1000), and the operator's sway of ours (0.3)."""
STICK_LEAD_M = 0.03
"""The pilot lets the stick go this far above the wanted depth (the vehicle stops in a few cm)."""


@dataclass(frozen=True)
class VerifyPlan:
    """The verification flight (the same for ours and ALT_HOLD)."""

    depth_m: float = 1.0
    change_m: float = 0.4
    settle_s: float = 15.0
    hold_s: float = 10.0
    change_s: float = 12.0
    step_n: float = 15.0
    step_settle_s: float = 4.0
    step_s: float = 20.0
    sway_s: float = 10.0

    @property
    def duration_s(self) -> float:
        """About how long one controller's part lasts, s (without the surfacing)."""
        return self.settle_s + self.hold_s + self.change_s + self.step_settle_s + self.step_s + 5.0 + self.sway_s


def fly_ours(session: VehicleSession, loop: ControlLoop, plan: VerifyPlan, buoyancy_n: float | None) -> None:
    """Our loop (armed here) through the plan; ``buoyancy_n``: the simulator's SIM_BUOYANCY (None: no step)."""
    session.arm(loop, "ours-dive")
    session.fly(loop, plan.settle_s, "ours-dive")
    session.fly(loop, plan.hold_s, "ours-hold")
    if plan.change_m:
        loop.handle("hold", {"depth_m": plan.depth_m + plan.change_m}, loop.clock())
        session.fly(loop, plan.change_s, "ours-change")
    session.fly(loop, plan.step_settle_s, "ours-presettle")
    if buoyancy_n is not None:
        session.guard.change("SIM_BUOYANCY", buoyancy_n + plan.step_n)
        try:
            session.fly(loop, plan.step_s, "ours-step")
        finally:
            session.link.set_param("SIM_BUOYANCY", buoyancy_n)
        session.fly(loop, 5.0, "ours-recover")

    def sway() -> None:
        loop.handle("pilot", {"sway": SWAY_STICK / 1000.0, "timeout_s": 1.0}, loop.clock())

    sway()
    session.fly(loop, plan.sway_s, "ours-sway", each=sway)
    loop.handle("pilot", {"sway": 0.0}, loop.clock())
    session.fly(loop, 2.0, "ours-end")


def surface(session: VehicleSession, timeout_s: float = 60.0, depth_m: float = 0.3) -> None:
    """Disarm and let the vehicle float up (positive buoyancy) until it is shallower than ``depth_m``.

    Raises:
        CommissionAbort: it does not come up in ``timeout_s`` (then it is negatively buoyant: fly it up).
    """
    session.phase = "surfacing"
    n = session.params.n_thrusters
    session.link.send(ThrusterCommand(0, (0.0,) * n, -1, False))  # the loop no longer wants it armed
    ok, reason = session.link.request_arm(False, 2.0)
    if not ok:
        raise CommissionAbort(f"could not disarm to surface: {reason}")
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        session.poll_operator()
        session.check()
        t = session.link.latest()
        if t is not None and t.depth_m < depth_m:
            time.sleep(2.0)  # the vehicle comes to rest
            return
        time.sleep(0.1)
    raise CommissionAbort(f"the vehicle did not float up within {timeout_s:.0f} s: is it negatively buoyant?")


def _sticks_until(session: VehicleSession, phase: str, z: int, y: int, until: Any, timeout_s: float) -> None:
    """Pilot sticks at ~50 Hz until ``until()`` or ``timeout_s`` (the e-stop is obeyed)."""
    session.phase = phase
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and not until():
        session.poll_operator()
        session.check()
        if not session.link.stats().detail.get("vehicle_armed"):
            raise CommissionAbort(f"{phase}: the vehicle disarmed in ALT_HOLD")
        session.link.send_sticks(y=y, z=z)
        time.sleep(0.02)


def _depth_reading(session: VehicleSession) -> float:
    t = session.link.latest()
    return t.depth_m if t is not None else math.nan


def fly_althold(session: VehicleSession, plan: VerifyPlan, buoyancy_n: float | None) -> None:
    """ArduSub's ALT_HOLD through the plan, flown as a pilot flies it (module docstring)."""
    link = session.link
    ok, reason = link.request_mode("ALT_HOLD", 3.0)
    if not ok:
        raise CommissionAbort(f"the vehicle refused ALT_HOLD: {reason}")
    ok, reason = link.request_arm(True, 3.0, keep_mode=True)
    if not ok:
        raise CommissionAbort(f"the vehicle would not arm in ALT_HOLD: {reason}")
    never = lambda: False  # noqa: E731
    try:
        target = plan.depth_m - STICK_LEAD_M
        _sticks_until(session, "alt-dive", STICK_DOWN_Z, 0, lambda: _depth_reading(session) >= target, 60.0)
        _sticks_until(session, "alt-dive", 500, 0, never, plan.settle_s)
        _sticks_until(session, "alt-hold", 500, 0, never, plan.hold_s)
        if plan.change_m:
            target = plan.depth_m + plan.change_m - STICK_LEAD_M
            t0 = time.monotonic()
            _sticks_until(session, "alt-change", STICK_DOWN_Z, 0, lambda: _depth_reading(session) >= target, 30.0)
            _sticks_until(session, "alt-change", 500, 0, never, max(0.0, plan.change_s - (time.monotonic() - t0)))
        _sticks_until(session, "alt-presettle", 500, 0, never, plan.step_settle_s)
        if buoyancy_n is not None:
            session.guard.change("SIM_BUOYANCY", buoyancy_n + plan.step_n)
            try:
                _sticks_until(session, "alt-step", 500, 0, never, plan.step_s)
            finally:
                link.set_param("SIM_BUOYANCY", buoyancy_n)
            _sticks_until(session, "alt-recover", 500, 0, never, 5.0)
        _sticks_until(session, "alt-sway", 500, SWAY_STICK, never, plan.sway_s)
        _sticks_until(session, "alt-end", 500, 0, never, 2.0)
    finally:
        link.send_sticks()
        link.request_arm(False, 2.0)
        link.request_mode("MANUAL", 2.0)


# ---- scoring ---------------------------------------------------------------------------------------


def _depths(rows: Sequence[Row], truth: bool) -> np.ndarray:
    return np.array([r.truth_m if truth else r.ekf_depth_m for r in rows], dtype=float)


def _sd(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.std(x)) if x.size > 1 else math.nan


def heading_sd_deg(rows: Sequence[Row]) -> float:
    """Standard deviation of the vehicle's heading (ATTITUDE yaw, unwrapped), deg."""
    yaw = np.unwrap(np.array([r.telemetry.yaw_rad for r in rows], dtype=float))
    return math.degrees(_sd(yaw))


def force_sd_n(
    rows: Sequence[Row], params: VehicleParams, zone_us: int, directions: Sequence[float] | None = None
) -> float:
    """Standard deviation of the heave force the ESCs were given, N."""
    f = np.array([servo_heave_force_n(params, r.servo, zone_us, directions) for r in rows], dtype=float)
    return _sd(f)


@dataclass(frozen=True)
class PhaseScore:
    """One scored window."""

    depth_sd_mm: float
    depth_mean_m: float
    heading_sd_deg: float
    force_sd_n: float
    crossings_per_s: float
    samples: int


def crossings_per_s(rows: Sequence[Row], z: np.ndarray) -> float:
    """How often the depth crosses its window mean, per second (a limit cycle crosses often)."""
    ok = np.isfinite(z)
    if ok.sum() < 3:
        return math.nan
    t = np.array([r.t_s for r in rows])[ok]
    e = z[ok] - float(np.mean(z[ok]))
    span = float(t[-1] - t[0])
    return int(np.count_nonzero(np.diff(np.sign(e)) != 0)) / span if span > 0 else math.nan


def score_phase(
    rows: Sequence[Row], truth: bool, params: VehicleParams, zone_us: int, directions: Sequence[float] | None = None
) -> PhaseScore:
    """The window's depth sd (true or EKF depth), heading sd, heave force sd and mean crossings."""
    z = _depths(rows, truth)
    return PhaseScore(
        1e3 * _sd(z),
        float(np.nanmean(z)) if np.isfinite(z).any() else math.nan,
        heading_sd_deg(rows),
        force_sd_n(rows, params, zone_us, directions),
        crossings_per_s(rows, z),
        len(rows),
    )


def score_change(rows: Sequence[Row], truth: bool, target_m: float | None) -> dict[str, float]:
    """A depth change: overshoot past the depth it settles at (or ``target_m``), time to within 1 cm, mm and s."""
    if len(rows) < 10:
        return {}
    z = _depths(rows, truth)
    t = np.array([r.t_s for r in rows]) - rows[0].t_s
    final = float(np.nanmean(z[t >= t[-1] - 4.0])) if target_m is None else target_m
    overshoot = float(np.nanmax(z) - final)
    outside = np.nonzero(np.abs(z - final) > 0.01)[0]
    settle = float(t[outside[-1]]) if outside.size else 0.0
    return {"overshoot_mm": 1e3 * max(0.0, overshoot), "within_1cm_s": settle, "final_m": final}


def score_all(
    session: VehicleSession,
    params: VehicleParams,
    zone_us: int,
    plan: VerifyPlan,
    truth: bool,
    directions: Sequence[float] | None = None,
) -> dict[str, Any]:
    """Every window of both controllers, and the ratios ours / ALT_HOLD."""
    out: dict[str, Any] = {"depth_source": "true depth (SIM_STATE)" if truth else "the vehicle's EKF depth"}
    for who in ("ours", "alt"):
        res: dict[str, Any] = {}
        for phase in ("hold", "step", "sway"):
            rows = session.rows_in(f"{who}-{phase}")
            if rows:
                res[phase] = asdict(score_phase(rows, truth, params, zone_us, directions))
        rows = session.rows_in(f"{who}-change")
        res["change"] = score_change(rows, truth, None)  # about where each settles (a sensor offset is not overshoot)
        out[who] = res
    for phase in ("hold", "step", "sway"):
        a, b = out["ours"].get(phase), out["alt"].get(phase)
        if a and b and b["depth_sd_mm"] > 0:
            out[f"{phase}_ratio"] = a["depth_sd_mm"] / b["depth_sd_mm"]
    return out
