"""``LoopStatus``: the loop's status record (``runtime.status``, which writes it) typed, read-only.

Every field of the record has its typed attribute here, so the TUI, scripts and tools read
attributes rather than string keys; ``LoopStatus.of`` is the one place that reads the keys.
A field the record lacks (an older loop) reads as NaN, empty, False or None.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

Pose = dict[str, float]
"""``{x_m, y_m, z_m, roll_rad, pitch_rad, yaw_rad}`` (NED; angles wrapped to [-pi, pi); NaN unknown)."""


def _num(v: Any) -> float:
    return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else math.nan


def _int(v: Any, default: int = 0) -> int:
    return int(v) if isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) else default


def _map(v: Any) -> Mapping[str, Any]:
    return v if isinstance(v, Mapping) else {}


def _pose(v: Any) -> Pose:
    return {k: _num(x) for k, x in _map(v).items()}


@dataclass(frozen=True)
class LinkStatus:
    """The vehicle link (``link``): up, its telemetry rate (Hz), the newest sample's age (s) and counters."""

    connected: bool
    rate_hz: float
    sample_age_s: float
    received: int
    rejected: int
    dropped: int
    sent: int

    @staticmethod
    def of(r: Mapping[str, Any]) -> LinkStatus:
        return LinkStatus(
            connected=bool(r.get("connected", False)),
            rate_hz=_num(r.get("rate_hz")),
            sample_age_s=_num(r.get("sample_age_s")),
            received=_int(r.get("received")),
            rejected=_int(r.get("rejected")),
            dropped=_int(r.get("dropped")),
            sent=_int(r.get("sent")),
        )


@dataclass(frozen=True)
class LoopTiming:
    """The loop's schedule (``loop``): its rate, the achieved rate (Hz), ticks, missed ticks, lateness (us)."""

    rate_hz: float
    achieved_hz: float
    ticks: int
    missed: int
    p50_late_us: float
    p99_late_us: float
    max_late_us: float

    @staticmethod
    def of(r: Mapping[str, Any]) -> LoopTiming:
        return LoopTiming(
            rate_hz=_num(r.get("rate_hz")),
            achieved_hz=_num(r.get("achieved_hz")),
            ticks=_int(r.get("ticks")),
            missed=_int(r.get("missed")),
            p50_late_us=_num(r.get("p50_late_us")),
            p99_late_us=_num(r.get("p99_late_us")),
            max_late_us=_num(r.get("max_late_us")),
        )


@dataclass(frozen=True)
class HeaveTerms:
    """The controller's heave terms (``info``): N, but ``disturbance_est_m_s2`` (Xi_hat, eq. 26) and the
    error (m) and its rate (m/s)."""

    feedforward_n: float
    p_term_n: float
    d_term_n: float
    disturbance_term_n: float
    sign_term_n: float
    disturbance_est_m_s2: float
    error_m: float
    error_rate_m_s: float

    @staticmethod
    def of(r: Mapping[str, Any]) -> HeaveTerms:
        return HeaveTerms(**{name: _num(r.get(name)) for name in HeaveTerms.__dataclass_fields__})


@dataclass(frozen=True)
class AxisTerms:
    """One controlled axis (``axis[name]``): error (m or rad), command and disturbance (N or N m)."""

    error: float
    command: float
    disturbance: float
    disturbance_est: float

    @staticmethod
    def of(r: Mapping[str, Any]) -> AxisTerms:
        return AxisTerms(**{name: _num(r.get(name)) for name in AxisTerms.__dataclass_fields__})


@dataclass(frozen=True)
class PilotInput:
    """The pilot's open-loop wrench (``pilot``): surge X, sway Y (N), yaw moment N (N m), and set-point rates."""

    x_n: float
    y_n: float
    n_nm: float
    rates: tuple[float, ...]

    @property
    def active(self) -> bool:
        """A stick or a set-point rate is off centre."""
        values = (self.x_n, self.y_n, self.n_nm, *self.rates)
        return any(math.isfinite(v) and v != 0.0 for v in values)

    @staticmethod
    def of(r: Mapping[str, Any]) -> PilotInput:
        rates = r.get("rates") or ()
        return PilotInput(_num(r.get("X_n")), _num(r.get("Y_n")), _num(r.get("N_nm")), tuple(map(_num, rates)))


@dataclass(frozen=True)
class Alarm:
    """The alarm banner (``alarm``): its text, since when (loop time, s), acknowledged."""

    text: str
    since_s: float
    acked: bool

    @staticmethod
    def of(r: Any) -> Alarm | None:
        if not isinstance(r, Mapping):
            return None
        return Alarm(str(r.get("text", "")), _num(r.get("since_s")), bool(r.get("acked", False)))


@dataclass(frozen=True)
class ControlRequest:
    """A take-over request waiting for the holder (``control.request``): who, their tag, seconds left."""

    by: str
    tag: str
    in_s: float


@dataclass(frozen=True)
class ControlLease:
    """Who is in control (``control``, ``runtime.control_lease``): None fields when nobody holds it."""

    holder: str | None
    tag: str | None
    since_s: float
    expires_in_s: float
    previous: str | None
    refused: int
    request: ControlRequest | None

    @staticmethod
    def of(r: Mapping[str, Any]) -> ControlLease:
        req = r.get("request")
        request = (
            ControlRequest(str(req.get("by", "")), str(req.get("tag", "")), _num(req.get("in_s")))
            if isinstance(req, Mapping)
            else None
        )
        return ControlLease(
            holder=r.get("holder"),
            tag=r.get("tag"),
            since_s=_num(r.get("since_s")),
            expires_in_s=_num(r.get("expires_in_s")),
            previous=r.get("previous"),
            refused=_int(r.get("refused")),
            request=request,
        )


@dataclass(frozen=True)
class LoopStatus:
    """One status record of the control loop (20 Hz). SI units, NED (z depth, positive down).

    Attributes:
        t_s: loop time, s.
        seq: the tick it describes.
        vehicle_id, vehicle: the loop's vehicle id (zenoh namespace) and its preset's name.
        state: ``DISARMED``, ``ARMED`` or ``FAILSAFE``; ``reason``: why.
        controller: the active controller; ``controllers``: those ``set_controller`` accepts.
        axes: the closed-loop axes, e.g. ``("z", "yaw")``; ``axis_sets``: what ``set_axes`` accepts.
        trajectory: the loaded reference spec; ``trajectory_running``, ``trajectory_time_s``.
        depth_m, ref_depth_m, error_m: estimated depth, its reference, depth - reference, m (NaN unknown).
        depth_rate_m_s: the estimated depth rate, m/s.
        heave_force_n: earth heave force delivered, N; ``saturated``: the thrusters were at a limit.
        disturbance_est_n: the observer's disturbance estimate as a force (m_z d_hat, eq. 26), N.
        k_hat: K_hat of the sign term (eq. 28), N.
        info: the controller's heave terms; ``axis``: every controlled axis's terms.
        commands: the thruster commands sent (-1..1).
        gains: the active controller's gains.
        link, loop: the vehicle link and the loop's schedule.
        has_position: the vehicle reports a position fix.
        pose, ref_pose: estimated and reference pose (``Pose``).
        shortfall: commanded minus delivered body wrench [X, Y, Z, K, M, N] (N, N m).
        pilot: the pilot's open-loop input.
        control: who is in control (None from a loop without the lease).
        safety: the failsafe policy's counters (``latched``, ``grace_s``, ``failsafes``, ...).
        operator_rejected: malformed operator requests rejected.
        alarm: the alarm banner as the record holds it (``{text, since_s, acked}``), or None;
            ``alarm_info`` the same typed.
        log_path: the run log.
        raw: the whole record as received (every field of ``runtime.status``).
    """

    t_s: float
    seq: int
    state: str
    reason: str
    controller: str
    controllers: tuple[str, ...]
    axes: tuple[str, ...]
    trajectory: str
    trajectory_running: bool
    trajectory_time_s: float
    depth_m: float
    ref_depth_m: float
    error_m: float
    heave_force_n: float
    saturated: bool
    disturbance_est_n: float
    k_hat: float
    gains: dict[str, Any]
    pose: Pose
    ref_pose: Pose
    alarm: dict[str, Any] | None
    log_path: str | None
    vehicle_id: str = ""
    vehicle: str = ""
    depth_rate_m_s: float = math.nan
    info: HeaveTerms = field(default_factory=lambda: HeaveTerms.of({}))
    axis: dict[str, AxisTerms] = field(default_factory=dict)
    commands: tuple[float, ...] = ()
    link: LinkStatus = field(default_factory=lambda: LinkStatus.of({}))
    loop: LoopTiming = field(default_factory=lambda: LoopTiming.of({}))
    axis_sets: tuple[str, ...] = ()
    has_position: bool = False
    shortfall: tuple[float, ...] = ()
    pilot: PilotInput = field(default_factory=lambda: PilotInput.of({}))
    control: ControlLease | None = None
    safety: dict[str, Any] = field(default_factory=dict)
    operator_rejected: int = 0
    raw: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    @property
    def alarm_info(self) -> Alarm | None:
        """The alarm banner, typed (None without one)."""
        return Alarm.of(self.alarm)

    @property
    def armed(self) -> bool:
        """The loop is ARMED (controlling)."""
        return self.state == "ARMED"

    @staticmethod
    def of(record: Mapping[str, Any]) -> LoopStatus:
        """The typed view of a status record (missing fields: NaN, empty)."""
        r = record
        axes = r.get("axes") or ("z",)
        control = r.get("control")
        return LoopStatus(
            t_s=_num(r.get("t_s")),
            seq=_int(r.get("seq"), -1),
            state=str(r.get("state", "")),
            reason=str(r.get("reason") or ""),
            controller=str(r.get("controller") or ""),
            controllers=tuple(r.get("controllers") or ()),
            axes=tuple(axes.split(",") if isinstance(axes, str) else axes),
            trajectory=str(r.get("trajectory") or ""),
            trajectory_running=bool(r.get("trajectory_running", False)),
            trajectory_time_s=_num(r.get("trajectory_time_s")),
            depth_m=_num(r.get("depth_m")),
            ref_depth_m=_num(r.get("ref_depth_m")),
            error_m=_num(r.get("error_m")),
            heave_force_n=_num(r.get("heave_force_n")),
            saturated=bool(r.get("saturated", False)),
            disturbance_est_n=_num(r.get("disturbance_est_n")),
            k_hat=_num(r.get("k_hat")),
            gains=dict(r.get("gains") or {}),
            pose=_pose(r.get("pose")),
            ref_pose=_pose(r.get("ref_pose")),
            alarm=dict(r["alarm"]) if isinstance(r.get("alarm"), Mapping) else None,
            log_path=r.get("log_path"),
            vehicle_id=str(r.get("id") or ""),
            vehicle=str(r.get("vehicle") or ""),
            depth_rate_m_s=_num(r.get("depth_rate_m_s")),
            info=HeaveTerms.of(_map(r.get("info"))),
            axis={str(k): AxisTerms.of(_map(v)) for k, v in _map(r.get("axis")).items()},
            commands=tuple(_num(c) for c in r.get("commands") or ()),
            link=LinkStatus.of(_map(r.get("link"))),
            loop=LoopTiming.of(_map(r.get("loop"))),
            axis_sets=tuple(r.get("axis_sets") or ()),
            has_position=bool(r.get("has_position", False)),
            shortfall=tuple(_num(v) for v in r.get("shortfall") or ()),
            pilot=PilotInput.of(_map(r.get("pilot"))),
            control=ControlLease.of(control) if isinstance(control, Mapping) else None,
            safety=dict(_map(r.get("safety"))),
            operator_rejected=_int(_map(r.get("operator")).get("rejected")),
            raw=dict(r),
        )
