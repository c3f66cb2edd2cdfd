"""What commissioning flies to measure and to identify (``VehicleSession`` does the flying safely).

Every closed-loop part is PD on the base preset (wc = ``PD_WC_RAD_S``,
critically damped, on the preset's heave mass: robust to a wrong mass), the
depth estimate as the link gives it by default (the vehicle's EKF rate fused
with the readings). Open-loop parts are short throttle-axis inputs (the
per-thruster commands whose ArduSub mix is that axis, as ``calibrate`` flies
them) between PD holds, inside the depth range.

- ``rest``: disarmed at the surface: the IMU at rest;
- ``dive`` and ``hold``: a minimum-jerk dive to mid-range, a hold (depth noise, offsets, IMU in a hold);
- ``delay``: throttle pulses (the command -> IMU response time);
- ``zone``: small throttle inputs either side of neutral (the ESCs' zero zone);
- ``steps``: throttle steps (the heave thrust map per unit mass);
- ``heave`` / ``yaw``: the identification excitations of ``identify.excitation``, from where the
  vehicle is, recorded in the commissioning flight's ``.tlog`` (the fits read it).

All of it is one flight on one control loop (``dive_and_hold`` starts it, ``play`` gives it the
excitations): nothing stops sending pilot input between the parts.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from drivers.ardusub.mixing import AXES, mix
from groundstation.commission import measure
from groundstation.commission.vehicle import CommissionAbort, VehicleSession
from groundstation.config.gains import controller_factory
from groundstation.control.estimation.depth_fusion import FusionParams
from groundstation.core.model import heave_params, yaw_params
from groundstation.core.params import VehicleParams
from groundstation.identify.excitation import (
    ExcitationSpec,
    YawExcitationSpec,
    excitation_waypoints,
    yaw_excitation_waypoints,
)
from groundstation.logs.csv_recorder import Recorder
from groundstation.runtime.loop import ControlLoop, LoopConfig
from groundstation.runtime.safety import SafetyConfig

PD_WC_RAD_S = 2.0
"""Bandwidth of the commissioning flights' PD on the base preset's model (heave and yaw)."""
THROTTLE = AXES.index("throttle")
DELAY_LEVEL = 0.15
ZONE_LEVELS_US = (15, 22, 30, 38)
STEP_LEVELS = (0.0, 0.15, -0.15, 0.25, -0.25, 0.35, -0.35)
DIVE_SPEED_M_S = 0.25


@dataclass(frozen=True)
class FlightPlan:
    """Where and how fast commissioning flies.

    Attributes:
        min_depth_m, max_depth_m: the depth range (the envelope is 0.3 m wider each way).
        rate_hz: control rate.
        max_speed_m_s: fastest depth rate of the heave excitation.
        max_yaw_rate_deg_s: fastest heading rate of the yaw excitation.
        short: the short variant (CI): fewer, shorter parts.
    """

    min_depth_m: float = 0.6
    max_depth_m: float = 1.6
    rate_hz: float = 100.0
    max_speed_m_s: float = 0.3
    max_yaw_rate_deg_s: float = 35.0
    short: bool = False

    @property
    def mid_m(self) -> float:
        """Mid-range depth, where the holds and the steps start."""
        return 0.5 * (self.min_depth_m + self.max_depth_m)

    @property
    def envelope(self) -> tuple[float, float]:
        """The loop's depth envelope, m (FAILSAFE outside it)."""
        return (-0.5, self.max_depth_m + 0.3)

    def heave_spec(self) -> ExcitationSpec:
        """The heave excitation (identify's, shorter holds)."""
        if self.short:
            return ExcitationSpec(
                self.min_depth_m,
                self.max_depth_m,
                self.max_speed_m_s,
                speeds_m_s_fraction=(0.5, 1.0),
                chirp_durations_s=(1.5, 1.0, 0.8),
                hold_s=2.5,
            )
        return ExcitationSpec(
            self.min_depth_m, self.max_depth_m, self.max_speed_m_s, speeds_m_s_fraction=(0.4, 0.7, 1.0), hold_s=3.0
        )

    def yaw_spec(self, center_deg: float) -> YawExcitationSpec:
        """The yaw excitation about the heading the vehicle has."""
        if self.short:
            return YawExcitationSpec(
                self.mid_m,
                center_deg,
                max_rate_deg_s=self.max_yaw_rate_deg_s,
                speeds_fraction=(0.5, 1.0),
                quick_durations_s=(1.8, 1.4),
                hold_s=2.0,
            )
        return YawExcitationSpec(
            self.mid_m, center_deg, max_rate_deg_s=self.max_yaw_rate_deg_s, speeds_fraction=(0.4, 0.7, 1.0), hold_s=2.5
        )


def pd_gains(params: VehicleParams, wc: float = PD_WC_RAD_S) -> dict[str, float]:
    """PD gains at bandwidth ``wc``, critically damped, on ``params``' heave and yaw models."""
    m, iz = heave_params(params).mass_kg, yaw_params(params).mass_kg
    return {
        "kp_n_m": m * wc * wc,
        "kd_n_s_m": 2.0 * m * wc,
        "kp_yaw_nm_rad": iz * wc * wc,
        "kd_yaw_nm_s_rad": 2.0 * iz * wc,
    }


def move_waypoints(z0: float, z1: float, hold_s: float, speed_m_s: float = DIVE_SPEED_M_S) -> list[tuple[float, float]]:
    """(t, depth) of a minimum-jerk move from ``z0`` to ``z1`` at a peak speed ``speed_m_s``, then a hold."""
    duration = max(3.0, 1.875 * abs(z1 - z0) / speed_m_s)
    return [(0.0, z0), (duration, z1), (duration + hold_s, z1)]


def write_csv(path: Path, header: str, points: Sequence[Sequence[float]]) -> Path:
    """A ``--trajectory`` CSV of waypoints."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(header + "\n")
        for t, *values in points:
            fh.write(",".join([f"{t:.3f}", *(f"{v:.4f}" for v in values)]) + "\n")
    return path


@dataclass
class Flights:
    """The commissioning flights on one session (``VehicleSession``) for the base preset ``params``."""

    session: VehicleSession
    params: VehicleParams
    vehicle: str
    plan: FlightPlan
    out_dir: Path
    results: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self._make, _ = controller_factory(self.params, self.vehicle, None)
        self._gains = pd_gains(self.params)
        self.loop: ControlLoop | None = None

    # ---- helpers ---------------------------------------------------------------------------------
    def _factory(self, name: str, overrides: Mapping[str, Any] | None = None, axes: Any = "z") -> Any:
        return self._make("pd", {**self._gains, **dict(overrides or {})}, axes)

    def _loop(self, trajectory: str, axes: str = "z", log: Path | None = None) -> ControlLoop:
        cfg = LoopConfig(
            rate_hz=self.plan.rate_hz,
            controller="pd",
            controllers=("pd",),
            trajectory=trajectory,
            axes=axes,
            vehicle_id="commission",
            vehicle_name=self.params.name,
            fusion=FusionParams(),
            shape_depth_changes=False,  # the measurements and excitations are flown as designed
            safety=SafetyConfig(
                stale_after_s=0.5, min_depth_m=self.plan.envelope[0], max_depth_m=self.plan.envelope[1]
            ),
        )
        recorder = Recorder(log, self.params.n_thrusters) if log is not None else None
        return self.session.make_loop(self._factory, cfg, recorder)

    def _axis_commands(self, level: float) -> tuple[float, ...]:
        axes = [0.0] * 6
        axes[THROTTLE] = level
        return mix(self.session.link.encoder.mixer, axes)

    def _depth(self) -> float:
        t = self.session.link.latest()
        return t.depth_m if t is not None else math.nan

    def _range(self) -> tuple[float, float]:
        return (self.plan.min_depth_m - 0.2, self.plan.max_depth_m + 0.2)

    # ---- the flights -------------------------------------------------------------------------------
    def rest(self, seconds: float = 5.0) -> None:
        """Disarmed at the surface: the IMU at rest (phase ``rest``)."""
        s = self.session
        s.phase = "rest"
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            s.poll_operator()
            s.check()
            time.sleep(0.05)

    def dive_and_hold(self, hold_s: float) -> ControlLoop:
        """Arm, dive to mid-range (minimum jerk), hold ``hold_s``; returns the loop (still armed).

        The one loop of the whole flight (depth and heading held, ``z,yaw``): the measurements, then
        the excitations (``play``), with no gap between them for ArduSub's pilot-input failsafe.
        """
        z0 = max(0.0, self._depth()) if math.isfinite(self._depth()) else 0.0
        points = move_waypoints(z0, self.plan.mid_m, 1e4)
        path = write_csv(self.out_dir / "flights" / "dive.csv", "t_s,depth_m", points)
        loop = self._loop(str(path), "z,yaw", self.out_dir / "flights" / "flight.csv")
        self.loop = loop
        self.session.arm(loop, "dive")
        self.session.fly(loop, points[1][0] + 3.0, "dive")
        self.session.fly(loop, hold_s, "hold")
        return loop

    def play(self, path: Path, duration_s: float, phase: str) -> tuple[float, float]:
        """Play the trajectory ``path`` on the flight's loop (loaded off its thread, started when loaded,
        bound to where the vehicle is); returns its (unix start, unix end)."""
        loop = self.loop
        assert loop is not None
        loop.handle("set_reference", {"trajectory": str(path)}, loop.clock())
        end = time.monotonic() + 10.0
        while loop.reference.spec != str(path):
            if time.monotonic() > end:
                raise CommissionAbort(f"{phase}: the trajectory {path} did not load")
            self.session.fly(loop, 0.1, f"{phase}-load")
        ok, reason = loop.handle("start_trajectory", {}, loop.clock())
        if not ok:
            raise CommissionAbort(f"{phase}: {reason}")
        t0 = time.time()
        self.session.fly(loop, duration_s, phase)
        return t0, time.time()

    def pulses(self, loop: ControlLoop, count: int = 4, pulse_s: float = 0.35, between_s: float = 1.5) -> list[float]:
        """Throttle pulses between PD holds; returns the host times the pulses' commands were first sent."""
        edges = []
        for k in range(count):
            self.session.fly(loop, between_s, "delay-hold")
            level = DELAY_LEVEL if k % 2 == 0 else -DELAY_LEVEL
            edges.append(time.monotonic())
            self.session.raw(self._axis_commands(level), pulse_s, "delay", level, self._range())
        self.session.fly(loop, between_s, "delay-hold")
        return edges

    def zone(self, loop: ControlLoop, hold_s: float = 1.5, input_s: float = 0.7) -> list[measure.ZoneWindow]:
        """Small throttle inputs either side of neutral, each after a PD hold; returns their windows."""
        levels = [0.0] + [s * us / measure.PWM_PER_AXIS_US for us in ZONE_LEVELS_US for s in (1.0, -1.0)] + [0.0]
        if self.plan.short:
            levels = [0.0, 15 / 400, -15 / 400, 38 / 400, -38 / 400, 0.0]
        windows = []
        for k, level in enumerate(levels):
            self.session.fly(loop, hold_s, "zone-hold")
            phase = f"zone{k}"
            self.session.raw(self._axis_commands(level), input_s, phase, level, self._range())
            accel, noise = measure.window_accel(self.session.rows_in(phase))
            windows.append((level, accel, noise))
        neutral = [a for lv, a, _ in windows if lv == 0.0]
        base = sum(neutral) / len(neutral)
        return [measure.ZoneWindow(lv, a - base, n) for lv, a, n in windows if lv != 0.0]

    def steps(self, loop: ControlLoop, hold_s: float = 2.5, step_s: float = 1.2) -> list[tuple[float, str]]:
        """Throttle steps between PD holds; returns (level, phase label) of each step flown."""
        levels = STEP_LEVELS[:5] if self.plan.short else STEP_LEVELS
        flown = []
        for k, level in enumerate(levels):
            self.session.fly(loop, hold_s, "steps-hold")
            phase = f"step{k}"
            self.session.raw(self._axis_commands(level), step_s, phase, level, self._range())
            flown.append((level, phase))
        self.session.fly(loop, hold_s, "steps-hold")
        return flown

    def heave_excitation(self) -> tuple[float, float]:
        """The heave excitation from where the vehicle is (heading held); returns (unix start, unix end)."""
        spec = self.plan.heave_spec()
        points = excitation_waypoints(spec)
        z0 = self._depth()
        points[0] = (0.0, z0 if math.isfinite(z0) else spec.min_depth_m)
        path = write_csv(self.out_dir / "flights" / "heave.excitation.csv", "t_s,depth_m", points)
        return self.play(path, points[-1][0], "heave")

    def yaw_excitation(self) -> tuple[float, float]:
        """The yaw excitation about the present heading, depth held; returns (unix start, unix end)."""
        t = self.session.link.latest()
        center = math.degrees(t.yaw_rad) if t is not None else 0.0
        spec = self.plan.yaw_spec(center)
        points = yaw_excitation_waypoints(spec)
        z0 = self._depth()
        points[0] = (0.0, z0 if math.isfinite(z0) else spec.depth_m, center)
        path = write_csv(self.out_dir / "flights" / "yaw.excitation.csv", "t_s,z_m,yaw_deg", points)
        return self.play(path, points[-1][0], "yaw")

    def end(self) -> None:
        """Close the flight's log (the vehicle is disarmed by the caller)."""
        if self.loop is not None and self.loop.recorder is not None:
            self.loop.recorder.close()
