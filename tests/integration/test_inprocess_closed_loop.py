"""In-process closed loop (no network): controller -> allocation -> thrusters -> plant.

The plant is the heave path of the shared model with the TRUE parameters
(RK4, 2 ms substeps), each thruster's static curve and first-order lag, and
the paper's reference profile. Cases (design.md §6): nominal (true = nominal)
and disturbed (net buoyancy +100 %, heave damping +90 %, on the plant only;
the controllers keep the nominal parameters and the same PD gains).

Measured RMSE of true depth, m (default gains, 100 Hz loop, 70 ms thruster lag):

    exact sensing     nominal PD / RPD      disturbed PD / RPD    ratio
    leonard           0.00043 / 0.00007     0.0465 / 0.00125      37
    bluerov2          0.00043 / 0.00011     0.0756 / 0.00205      37
    bluerov2_heavy    0.00040 / 0.00004     0.0289 / 0.00054      54

    2 mm RMS depth noise at 50 Hz (20 Hz), 10 ms latency, Kalman depth rate:
    leonard           0.00043 / 0.00089     0.0464 / 0.00209      22  (20 Hz: 17)
    bluerov2          0.00045 / 0.00092     0.0756 / 0.00216      35  (20 Hz: 28)
    bluerov2_heavy    0.00051 / 0.00102     0.0289 / 0.00171      17  (20 Hz: 12)

(Paper, Table I, real robot: PD 0.0036 / RPD 0.00095 nominal, 0.0789 / 0.0047
disturbed.) With noise the nominal RPD is above the PD: the observer passes
sensor noise into Xi_hat, while the simulated nominal plant has no model error
for it to remove.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from groundstation.config.load import load_vehicle
from groundstation.control import allocation
from groundstation.core import model
from groundstation.control.interface import PoseMeasurement, delivered_heave_n, heave_wrench
from groundstation.control.registry import make_controller
from groundstation.control.rpd6 import make_six_dof_controller
from groundstation.control.estimator import DepthRateEstimator
from groundstation.core.params import VehicleParams, with_disturbance
from groundstation.core.types import PoseReference
from groundstation.control.reference import paper_profile
from groundstation.core.thruster import thrust_from_command, thrust_lag_step

RATE_HZ = 100.0
SUBSTEPS = 5
PRESETS = ("leonard", "bluerov2", "bluerov2_heavy")


def disturbed(p: VehicleParams) -> VehicleParams:
    """The paper's perturbed case: two floaters (+100 % net buoyancy), a plate (+90 % Z damping)."""
    return with_disturbance(p, p.net_buoyancy_n, [1.0, 1.0, 1.9, 1.0, 1.0, 1.0])


@dataclass
class Sensing:
    """Depth sensor model for the noisy variant (None noise = exact z, z_dot every tick)."""

    noise_m: float = 0.0
    rate_hz: float = RATE_HZ
    latency_s: float = 0.0
    seed: int = 1


class HeavePlant:
    """True heave dynamics with per-thruster curve and lag (zero-order hold per tick)."""

    def __init__(self, true_params: VehicleParams) -> None:
        self.hp = model.heave_params(true_params)
        self.tp = true_params.thruster
        self.heave_row = np.asarray(true_params.allocation)[2]
        self.thrust = [0.0] * true_params.n_thrusters
        self.z = self.w = 0.0

    def _accel(self, w: float, force: float) -> float:
        return model.heave_acceleration(self.hp, w, force)

    def advance(self, commands: tuple[float, ...], dt: float) -> None:
        target = [thrust_from_command(self.tp, u) for u in commands]
        h = dt / SUBSTEPS
        for _ in range(SUBSTEPS):
            self.thrust = [thrust_lag_step(self.tp, f, t, h) for f, t in zip(self.thrust, target)]
            force = float(self.heave_row @ self.thrust)
            z, w = self.z, self.w
            k1z, k1w = w, self._accel(w, force)
            k2z, k2w = w + h / 2 * k1w, self._accel(w + h / 2 * k1w, force)
            k3z, k3w = w + h / 2 * k2w, self._accel(w + h / 2 * k2w, force)
            k4z, k4w = w + h * k3w, self._accel(w + h * k3w, force)
            self.z = z + h / 6 * (k1z + 2 * k2z + 2 * k3z + k4z)
            self.w = w + h / 6 * (k1w + 2 * k2w + 2 * k3w + k4w)


class Sensor:
    """Samples depth at its rate (delayed, noisy) and feeds the depth-rate estimator."""

    def __init__(self, s: Sensing) -> None:
        self.s = s
        self.rng = np.random.default_rng(s.seed)
        self.est = DepthRateEstimator()
        self.history: list[float] = []
        self.next_sample_s = 0.0
        self.last_s = 0.0

    def measure(self, t: float, plant: HeavePlant) -> PoseMeasurement:
        if self.s.noise_m == 0.0 and self.s.rate_hz == RATE_HZ and self.s.latency_s == 0.0:
            return PoseMeasurement.heave(plant.z, plant.w)
        self.history.append(plant.z)
        while self.next_sample_s <= t + 1e-9:
            lag_ticks = int(round(self.s.latency_s * RATE_HZ))
            z = self.history[max(0, len(self.history) - 1 - lag_ticks)]
            self.est.update(z + self.s.noise_m * self.rng.standard_normal(), self.next_sample_s - self.last_s)
            self.last_s = self.next_sample_s
            self.next_sample_s += 1.0 / self.s.rate_hz
        self.est.predict(t - self.last_s)
        self.last_s = t
        return PoseMeasurement.heave(self.est.depth_m, self.est.depth_rate_m_s)


def fly(preset: str, kind: str, case: str, sensing: Sensing | None = None) -> float:
    """RMSE (m) of the true depth against the paper profile, the loop at 100 Hz."""
    nominal = load_vehicle(preset)
    plant = HeavePlant(nominal if case == "nominal" else disturbed(nominal))
    ctrl = make_controller(kind, nominal)
    alloc = allocation.make_allocator(nominal)
    sensor = Sensor(sensing or Sensing())
    traj, dt = paper_profile(), 1.0 / RATE_HZ
    sq_err, n = 0.0, int(round(traj.duration_s * RATE_HZ))
    for k in range(n):
        meas = sensor.measure(k * dt, plant)
        if k == 0:
            ctrl.reset(meas, None)  # armed from zero thrust (the loop's --arm)
        out = ctrl.step(meas, PoseReference.heave(traj.sample(k * dt)), dt)
        res = allocation.allocate(alloc, out.wrench_body)
        ctrl.notify_applied(tuple(res.achieved_wrench.tolist()), res.saturated)
        plant.advance(res.commands, dt)
        sq_err += (plant.z - traj.sample((k + 1) * dt).depth_m) ** 2
    return math.sqrt(sq_err / n)


@pytest.fixture(scope="module", params=PRESETS)
def rmse(request: pytest.FixtureRequest) -> dict[tuple[str, str], float]:
    preset = request.param
    return {(kind, case): fly(preset, kind, case) for kind in ("pd", "rpd") for case in ("nominal", "disturbed")}


def test_both_controllers_track_the_paper_profile_on_the_nominal_plant(rmse: dict[tuple[str, str], float]) -> None:
    assert rmse["pd", "nominal"] < 1.5e-3
    assert rmse["rpd", "nominal"] < 1.0e-3


def test_rpd_is_at_least_5x_better_than_pd_when_disturbed(rmse: dict[tuple[str, str], float]) -> None:
    assert rmse["pd", "disturbed"] > 0.02  # the disturbance really hurts the PD
    assert rmse["rpd", "disturbed"] < 0.0047  # the paper's RPD figure (Table I)
    assert rmse["pd", "disturbed"] > 5.0 * rmse["rpd", "disturbed"]


NOISY = Sensing(noise_m=0.002, rate_hz=50.0, latency_s=0.01, seed=3)


def test_noisy_sensing_rpd_still_beats_pd_by_5x_when_disturbed() -> None:
    pd_d, rpd_d = fly("leonard", "pd", "disturbed", NOISY), fly("leonard", "rpd", "disturbed", NOISY)
    assert rpd_d < 0.0047 and pd_d > 5.0 * rpd_d


def test_noisy_sensing_rpd_nominal_stays_near_the_noise_floor() -> None:
    assert fly("leonard", "rpd", "nominal", NOISY) < 2.0e-3


def test_six_dof_rpd_holds_pose_against_buoyancy_and_a_current_force() -> None:
    """Full 6-DOF plant (RK4 on body_acceleration), all axes active, leonard."""
    nominal = load_vehicle("leonard")
    true = disturbed(nominal)
    external = np.array([4.0, -3.0, 0.0, 0.0, 0.0, 0.5])  # body wrench, N / N m

    def run(kind: str) -> float:
        ctrl = make_six_dof_controller(nominal, kind, axes="all")  # type: ignore[arg-type]
        alloc = allocation.make_allocator(nominal)
        b = np.asarray(true.allocation)
        from groundstation.core import frames
        hold = np.array([0.0, 0.0, 0.3, 0.0, 0.0, 0.2])
        eta, nu, dt = hold.copy(), np.zeros(6), 0.01
        ref = PoseReference.hold(hold)
        ctrl.reset(PoseMeasurement(tuple(eta.tolist()), (0.0,) * 6))
        errs = []
        for k in range(1500):
            m = PoseMeasurement(tuple(eta.tolist()), tuple((frames.jacobian(eta) @ nu).tolist()))
            tau = ctrl.step(m, ref, dt).wrench_body
            res = allocation.allocate(alloc, tau)
            ctrl.notify_applied(tuple(res.achieved_wrench.tolist()), res.saturated)
            tau_true = b @ res.forces_n

            def f(x: np.ndarray) -> np.ndarray:
                return np.concatenate([frames.jacobian(x[:6]) @ x[6:],
                                       model.body_acceleration(true, x[:6], x[6:], tau_true, external)])
            x = np.concatenate([eta, nu])
            k1 = f(x); k2 = f(x + dt / 2 * k1); k3 = f(x + dt / 2 * k2); k4 = f(x + dt * k3)  # noqa: E702
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            eta, nu = x[:6], x[6:]
            if k * dt > 10.0:
                errs.append(np.linalg.norm(eta[:3] - hold[:3]))
        return float(np.sqrt(np.mean(np.square(errs))))

    pd_err, rpd_err = run("pd"), run("rpd")
    assert pd_err > 0.05 and rpd_err < 0.1 * pd_err
