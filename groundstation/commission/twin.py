"""The twin: our simulator configured as the commissioned vehicle, for ``study.tune`` to search gains on.

The plant is the commissioned preset itself (the fitted heave and yaw model,
the measured thrusters); the sensors are the vehicle's as measured: depth
readings at the measured rate and noise, and what the MAVLink link adds on a
real vehicle, which the shipped simulator's telemetry does not carry
(``TwinLink``): the IMU's integrated vertical velocity (the true one, with the
measured bias and white noise integrated), the vehicle's own vertical speed
(the EKF's, with ``EKF_RATE_SD_M_S`` of noise), and the measured actuation
delay (each command acts ``delay_ticks`` control periods after it was sent).
The loop flies it as it flies the vehicle: the commissioned estimator and
actuation delay, in lockstep, in simulated time.

Cases (``twin_cases``): a hold; a net-buoyancy step (a payload dropped);
waves (heave force sines); a depth change. ``evaluate`` is the cost of one
controller's gains over them (``study.tune.cost_terms``), the job
``study.tune.tune`` maps over its workers.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.analysis.runs import TickSink, score
from groundstation.config.gains import controller_factory
from groundstation.config.load import load_vehicle
from groundstation.config.reference import reference_limits
from groundstation.control.estimation.depth_fusion import fusion_params
from groundstation.core import frames
from groundstation.core.types import ThrusterCommand
from groundstation.runtime.loop import ControlLoop, LoopConfig
from groundstation.runtime.safety import SafetyConfig
from groundstation.study.tune import FAILED_COST, KNOBS, cost_terms
from sim_vehicle.inproc import InProcessLink
from sim_vehicle.scenario import load_scenario

EKF_RATE_SD_M_S = 0.003
"""Noise of the vehicle's own vertical speed in the twin, m/s (ArduSub's EKF on its SITL: 3.2 mm/s)."""
BUOYANCY_STEP_N = 10.0
"""The twin's payload drop, N (a net-buoyancy step of the order of the SITL's +15 SIM_BUOYANCY: 9.4 N)."""
DEPTH_CHANGE_M = 0.4
TWIN_KNOBS = {c: tuple(k for k in KNOBS[c] if k.name != "kd_filter_hz") for c in ("pd", "rpd")}
"""What the twin's search moves: tune's knobs, without the D-term filter for PD and RPD (on a vehicle with an
IMU the rate is clean, and the filter only lags; the other controllers search tune's own knobs)."""


@dataclass(frozen=True)
class TwinSensors:
    """What the twin's link reports, as measured on the vehicle.

    Attributes:
        depth_rate_hz / depth_noise_m: the depth readings.
        imu_bias_m_s2 / imu_psd: the IMU's vertical acceleration bias and white-noise PSD ((m/s^2)^2/Hz).
        delay_ticks: control periods from a command to its effect.
    """

    depth_rate_hz: float = 10.0
    depth_noise_m: float = 0.012
    imu_bias_m_s2: float = 0.0
    imu_psd: float = 1e-8
    delay_ticks: int = 3


class TwinLink(InProcessLink):
    """The shipped in-process simulator with the vehicle's IMU, its own vertical speed and its actuation delay."""

    def __init__(self, *args: Any, sensors: TwinSensors, rng_seed: int = 0, **kwargs: Any) -> None:
        self._sensors = sensors
        self._rng = np.random.default_rng(rng_seed)
        self._imu_v = 0.0
        self._queue: list[ThrusterCommand] = []
        super().__init__(*args, **kwargs)

    def _publish(self) -> None:
        super()._publish()
        truth = self._truth[-1]
        eta, nu = truth.eta, truth.nu
        w = float(frames.rotation_matrix(eta[3], eta[4], eta[5])[2] @ np.asarray(nu[:3]))
        dt = self._period_steps * self._sim.dt_s
        s = self._sensors
        self._imu_v += (s.imu_bias_m_s2 + self._rng.standard_normal() * math.sqrt(s.imu_psd / dt)) * dt
        t = self._latest
        assert t is not None
        stamp = self._sim.time_s
        self._latest = replace(
            t,
            imu_velocity_down_m_s=w + self._imu_v,
            imu_stamp_s=stamp,
            vehicle_depth_rate_m_s=w + self._rng.standard_normal() * EKF_RATE_SD_M_S,
            vehicle_depth_rate_stamp_s=stamp,
        )

    def reset(self, depth_m: float = 0.0, seed: int | None = None) -> int:
        self._imu_v = 0.0
        self._queue = []
        return super().reset(depth_m, seed)

    def send(self, command: ThrusterCommand) -> None:
        """The command of ``delay_ticks`` periods ago acts now (neutral before there is one)."""
        self._queue.append(command)
        delayed = self._queue.pop(0) if len(self._queue) > self._sensors.delay_ticks else None
        n = self._sim.n_thrusters
        super().send(delayed or ThrusterCommand(command.seq, (0.0,) * n, -1, command.armed))


@dataclass(frozen=True)
class TwinCase:
    """One case flown on the twin: its scenario file, the reference and how long."""

    name: str
    scenario: str
    trajectory: str
    duration_s: float


def write_twin_files(out: Path, sensors: TwinSensors, depth_m: float) -> dict[str, TwinCase]:
    """The twin's scenario files and trajectories under ``out``; returns the cases by name."""
    out.mkdir(parents=True, exist_ok=True)
    base = out / "twin.toml"
    base.write_text(
        "# The twin's sensors, as measured on the vehicle by groundstation commission.\n"
        'name = "twin"\n'
        "[mismatch]\nmass_scale = 1.0\n"
        "[surface]\nhull_height_m = 0.3\n"
        f"[sensors.depth]\nrate_hz = {sensors.depth_rate_hz:.6g}\nlatency_s = 0.0\n"
        f"noise_m = {sensors.depth_noise_m:.6g}\nresolution_pa = 0.0\n"
        "[sensors.attitude]\nrate_hz = 100.0\nlatency_s = 0.0\nnoise_rad = 0.002\n"
        "rate_noise_rad_s = 0.002\ngyro_bias_rad_s = 0.0\n"
    )
    (out / "twin-step.toml").write_text(
        f'name = "twin-step"\nextends = "twin.toml"\n[[disturbance]]\nkind = "buoyancy"\nstart_s = 6.0\n'
        f"delta_n = {BUOYANCY_STEP_N:g}\n"
    )
    (out / "twin-waves.toml").write_text(
        'name = "twin-waves"\nextends = "twin.toml"\n[[disturbance]]\nkind = "force_sines"\nframe = "earth"\n'
        + "".join(
            f"[[disturbance.component]]\namplitude = [0.0, 0.0, {a}, 0.0, 0.0, 0.0]\nfrequency_hz = {f}\n"
            f"phase_rad = {p}\n"
            for a, f, p in ((3.0, 0.08, 0.0), (2.0, 0.2, 1.1), (1.0, 0.4, 2.3))
        )
    )
    change = out / "twin-change.csv"
    z1 = depth_m + DEPTH_CHANGE_M
    change.write_text(f"t_s,depth_m\n0.000,{depth_m:.4f}\n5.000,{depth_m:.4f}\n8.000,{z1:.4f}\n20.000,{z1:.4f}\n")
    hold = f"hold:{depth_m:.4f}"
    return {
        "hold": TwinCase("hold", str(base), hold, 15.0),
        "step": TwinCase("step", str(out / "twin-step.toml"), hold, 20.0),
        "waves": TwinCase("waves", str(out / "twin-waves.toml"), hold, 20.0),
        "change": TwinCase("change", str(base), str(change), 18.0),
    }


@dataclass(frozen=True)
class TwinSetting:
    """One tuning problem on the twin (the fields ``study.tune.tune`` reads, and the twin's own)."""

    vehicle: str
    controller: str
    cases: tuple[str, ...]
    case_specs: tuple[TwinCase, ...]
    sensors: TwinSensors
    depth_m: float
    fusion: Mapping[str, Any] = field(default_factory=dict)
    actuation_delay_s: float = 0.0
    seeds: tuple[int, ...] = (1001,)
    weights: Mapping[str, float] = field(default_factory=lambda: {"hf": 0.25, "tv": 0.25})
    rate_hz: float = 100.0
    duration_s: float = 25.0


def fly_twin(setting: TwinSetting, gains: Mapping[str, Any], case: TwinCase, seed: int) -> dict[str, Any]:
    """One run of ``setting.controller`` with ``gains`` on the twin; its metrics (``failed`` if it left ARMED)."""
    params = load_vehicle(setting.vehicle)
    scenario = load_scenario(case.scenario)
    link = TwinLink(
        params,
        scenario,
        seed=seed,
        control_period_s=1.0 / setting.rate_hz,
        sensors=setting.sensors,
        rng_seed=seed,
    )
    first = link.reset(depth_m=setting.depth_m, seed=seed)
    make, names = controller_factory(params, setting.vehicle, None)

    def factory(name: str, overrides: Mapping[str, Any] | None = None, axes: Any = "z") -> Any:
        extra = dict(gains) if name == setting.controller else {}
        return make(name, {**extra, **dict(overrides or {})}, axes)

    cfg = LoopConfig(
        rate_hz=setting.rate_hz,
        lockstep=True,
        controller=setting.controller,
        controllers=names,
        trajectory=case.trajectory,
        vehicle_id="twin",
        vehicle_name=params.name,
        fusion=fusion_params(dict(setting.fusion)),
        actuation_delay_s=setting.actuation_delay_s,
        reference_limits=reference_limits(setting.vehicle, params),  # depth changes shaped as run shapes them
        safety=SafetyConfig(stale_after_s=1.0),
    )
    sink = TickSink(params.n_thrusters)
    loop = ControlLoop(link, params, factory, cfg, recorder=sink, truth_depth=link.truth_depth, clock=link.clock)
    if not loop.expect_lockstep_sample(first):
        return {"failed": "the twin's first sample never came"}
    ok, reason = loop.arm_when_ready(timeout_s=10.0)
    if not ok:
        return {"failed": f"could not arm: {reason}"}
    summary = loop.run(case.duration_s)
    loop.finish()
    if summary.final_state != "ARMED" or loop.failsafe_count:
        return {"failed": f"left ARMED ({loop.safety.reason})"}
    metrics, _ = score(sink, params, setting.rate_hz)
    return metrics


def evaluate(job: tuple[TwinSetting, dict[str, Any]]) -> dict[str, float]:
    """Mean cost terms of the gains over the setting's cases and seeds (module level: runs in the workers)."""
    setting, gains = job
    specs = {c.name: c for c in setting.case_specs}
    terms = []
    for name in setting.cases:
        for seed in setting.seeds:
            try:
                metrics = fly_twin(setting, gains, specs[name], seed)
            except (RuntimeError, ValueError, ArithmeticError) as err:
                metrics = {"failed": str(err)}
            if "failed" in metrics:
                return {"rmse_mm": math.nan, "hf": math.nan, "tv": math.nan, "cost": FAILED_COST, "failed": 1.0}
            terms.append(cost_terms(metrics, setting.weights))
    return {k: float(np.mean([t[k] for t in terms])) for k in terms[0]}
