"""The simulated vehicle's physics: RK4 on the shared 6-DOF model, thrusters, surface, disturbances.

State (design.md §1): pose ``eta = [x, y, z, roll, pitch, yaw]`` (NED, z =
depth of the body origin, positive down) and body velocity ``nu = [u, v, w, p,
q, r]``. Each physics step integrates

    eta_dot = J(eta) nu                                   (paper eq. 1)
    nu_dot  = body_acceleration(true params, eta, nu_r, tau, external) + current term

with classic RK4 (``groundstation.core.model`` is the one model; the plant adds
only what the controller's model does not know):

- thrusters: each thruster's thrust follows the static T200-class curve of its
  command (deadband, asymmetric saturation, ``thrust_from_command``) through a
  first-order lag (``thrust_lag_step``), held constant over one physics step
  (a zero-order hold, as an ESC updates); tau = B @ thrust (``allocation``).
- surface: the hull occupies ``hull_height_m`` below the body origin; when the
  origin rises above the surface (z < 0) the displaced volume, and so the
  buoyancy at the centre of buoyancy, falls linearly, reaching zero at
  z = -hull_height_m. A positively buoyant vehicle therefore floats at rest at
  z = -hull_height_m (1 - W / B), a few millimetres above the surface.
- current: the model sees the relative velocity ``nu_r = nu - [R^T V_c, 0]``
  (Fossen's irrotational current, constant over a step); ``d/dt (R^T V_c) =
  -omega x (R^T V_c)`` is added back so the state stays the absolute velocity.
- timed disturbances from the scenario (``sim_vehicle.scenario``): buoyancy and
  damping changes swap the true parameters at their boundaries; external
  force steps and sines enter as an external wrench.

Pure: no clocks, no I/O; ``advance(duration_s)`` moves simulated time.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from groundstation.core import frames, model
from groundstation.core.params import VehicleParams, with_disturbance
from groundstation.core.thruster import thrust_from_command, thrust_lag_step
from sim_vehicle.scenario import Disturbance, Scenario

FloatArray = NDArray[np.float64]
Rows = tuple[tuple[float, float, float], ...]
_LAG_SNAP_N = 1e-9
"""Once a thruster is this close to its steady thrust it is set to it (ends the lag work)."""


class Plant:
    """Rigid-body plant of the simulated vehicle.

    Args:
        true_params: the plant's parameters at t = 0 (usually ``scenario.true_params(preset)``).
        scenario: timed disturbances and the hull height (sensors are not used here).
        seed: seeds the Gauss-Markov currents.
        physics_dt_s: fixed RK4 step, s (default 1 ms).
        initial_depth_m: z at reset, m.
    """

    def __init__(
        self,
        true_params: VehicleParams,
        scenario: Scenario | None = None,
        seed: int = 0,
        physics_dt_s: float = 0.001,
        initial_depth_m: float = 0.0,
    ) -> None:
        if not (math.isfinite(physics_dt_s) and 0.0 < physics_dt_s <= 0.1):
            raise ValueError(f"physics_dt_s must be in (0, 0.1] s, got {physics_dt_s!r}")
        self.dt_s = float(physics_dt_s)
        self.scenario = scenario if scenario is not None else Scenario()
        self._base = true_params
        self._n = true_params.n_thrusters
        self._alloc = np.array(true_params.allocation)
        self._hull_m = self.scenario.hull_height_m
        self._schedule = self._boundaries()
        self.reset(seed=seed, depth_m=initial_depth_m)

    # ------------------------------------------------------------------ state
    def reset(self, seed: int | None = None, depth_m: float = 0.0,
              eta: Sequence[float] | None = None, nu: Sequence[float] | None = None) -> None:
        """Back to t = 0 at rest (or the given eta / nu), thrusters idle, disturbances re-armed."""
        if seed is not None:
            self._seed = int(seed)
        self._rng = np.random.default_rng(self._seed)
        x = [0.0] * 12
        x[2] = float(depth_m)
        if eta is not None:
            x[:6] = _vec(eta, 6, "eta")
        if nu is not None:
            x[6:] = _vec(nu, 6, "nu")
        self._x = x
        self.step_index = 0
        self._commands = [0.0] * self._n
        self._target_n = [0.0] * self._n
        self._thrust_n = [0.0] * self._n
        self._tau = [0.0] * 6
        self._gm = {i: np.zeros(3) for i, d in enumerate(self.scenario.disturbances) if d.kind == "current"}
        self._next_boundary = -1.0
        self._refresh_disturbances(0.0)

    @property
    def time_s(self) -> float:
        """Simulated time, s (step_index * dt, so it never drifts)."""
        return self.step_index * self.dt_s

    @property
    def eta(self) -> FloatArray:
        """Pose [x, y, z, roll, pitch, yaw] (m, rad), a copy."""
        return np.array(self._x[:6])

    @property
    def nu(self) -> FloatArray:
        """Body velocity [u, v, w, p, q, r] (m/s, rad/s), a copy."""
        return np.array(self._x[6:])

    def state_lists(self) -> tuple[list[float], list[float]]:
        """(eta, nu) as fresh Python lists (cheaper than the array properties)."""
        return self._x[:6], self._x[6:]

    @property
    def params(self) -> VehicleParams:
        """The true parameters in force now (after timed buoyancy / damping changes)."""
        return self._params

    @property
    def n_thrusters(self) -> int:
        """Number of thrusters."""
        return self._n

    @property
    def commands(self) -> tuple[float, ...]:
        """Normalised commands currently applied."""
        return tuple(self._commands)

    @property
    def thrust_n(self) -> tuple[float, ...]:
        """Thrust each thruster produces now (after the lag), N."""
        return tuple(self._thrust_n)

    @property
    def tau_body(self) -> FloatArray:
        """Thruster body wrench B @ thrust, N / N m, a copy."""
        return np.array(self._tau)

    def heave_force_n(self) -> float:
        """Earth-frame vertical force the thrusters deliver now, N (positive down)."""
        row = frames.rotation_matrix(self._x[3], self._x[4], self._x[5])[2]
        return float(row @ np.array(self._tau[:3]))

    def current_m_s(self) -> FloatArray:
        """Earth-frame water velocity now (mean plus Gauss-Markov), m/s."""
        return np.array(self._current)

    # ------------------------------------------------------------------ inputs
    def set_commands(self, commands: Sequence[float]) -> None:
        """Apply normalised thruster commands (clamped to [-1, 1]); thrust follows through the lag.

        Raises:
            ValueError: on a wrong count or a non-finite value.
        """
        if len(commands) != self._n:
            raise ValueError(f"{len(commands)} commands for {self._n} thrusters")
        values = [float(c) for c in commands]
        if not all(math.isfinite(c) for c in values):
            raise ValueError(f"thruster commands must be finite, got {values!r}")
        tp = self._params.thruster
        self._commands = [min(1.0, max(-1.0, c)) for c in values]
        self._target_n = [thrust_from_command(tp, c) for c in self._commands]

    # ------------------------------------------------------------------ time
    def advance(self, duration_s: float) -> int:
        """Integrate ``round(duration_s / dt)`` physics steps; returns the count."""
        steps = int(round(duration_s / self.dt_s))
        for _ in range(steps):
            self.step()
        return steps

    def step(self) -> None:
        """One physics step: disturbances, thruster lag (held over the step), then RK4."""
        t = self.time_s
        if t >= self._next_boundary:
            self._refresh_disturbances(t)
        if self._gm_active:
            self._step_currents()
        self._step_thrusters()
        self._x = self._rk4(t, self._x, self.dt_s)
        self.step_index += 1

    def _step_thrusters(self) -> None:
        thrust, target = self._thrust_n, self._target_n
        if thrust == target:
            return
        tp, dt = self._params.thruster, self.dt_s
        for i in range(self._n):
            new = thrust_lag_step(tp, thrust[i], target[i], dt)
            thrust[i] = target[i] if abs(new - target[i]) < _LAG_SNAP_N else new
        self._tau = (self._alloc @ np.array(thrust)).tolist()

    def _rk4(self, t: float, x: list[float], h: float) -> list[float]:
        hh = 0.5 * h
        k1 = self.derivative(t, x)
        k2 = self.derivative(t + hh, [a + hh * b for a, b in zip(x, k1)])
        k3 = self.derivative(t + hh, [a + hh * b for a, b in zip(x, k2)])
        k4 = self.derivative(t + h, [a + h * b for a, b in zip(x, k3)])
        h6 = h / 6.0
        return [a + h6 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]

    def derivative(self, t: float, x: list[float]) -> list[float]:
        """d/dt [eta, nu] at time ``t`` for the current inputs (the RK4 right-hand side).

        Args:
            t: simulated time, s (for time-varying forces).
            x: the 12-state [eta, nu].
        """
        eta, nu = x[:6], x[6:]
        eta_dot, rot = kinematics(eta, nu)
        ext = self._external(t, eta, rot)
        if not self._has_current:
            return eta_dot + model.body_acceleration(self._params, eta, nu, self._tau, ext).tolist()
        cx, cy, cz = self._current
        v_c = [rot[0][i] * cx + rot[1][i] * cy + rot[2][i] * cz for i in range(3)]
        nu_r = [nu[0] - v_c[0], nu[1] - v_c[1], nu[2] - v_c[2], nu[3], nu[4], nu[5]]
        nu_dot = model.body_acceleration(self._params, eta, nu_r, self._tau, ext).tolist()
        p, q, r = nu[3], nu[4], nu[5]
        # d/dt (R^T V_c) = -omega x v_c
        nu_dot[0] -= q * v_c[2] - r * v_c[1]
        nu_dot[1] -= r * v_c[0] - p * v_c[2]
        nu_dot[2] -= p * v_c[1] - q * v_c[0]
        return eta_dot + nu_dot

    # ------------------------------------------------------------------ disturbances
    def _external(self, t: float, eta: list[float], rot: Rows) -> list[float] | None:
        """External body wrench: force events plus the buoyancy lost above the surface."""
        if not self._forces and eta[2] >= 0.0:
            return None
        earth, body = self._force_at(t)
        z = eta[2]
        if z < 0.0:
            lost_n = self._params.buoyancy_n * min(1.0, -z / self._hull_m)
            # lost buoyancy acts down at the centre of buoyancy: moment (R r_b) x [0, 0, lost]
            xb, yb, _ = (sum(rot[i][j] * self._cob[j] for j in range(3)) for i in range(3))
            earth[2] += lost_n
            earth[3] += yb * lost_n
            earth[4] -= xb * lost_n
        return [
            sum(rot[j][i] * earth[j] for j in range(3)) + body[i] for i in range(3)
        ] + [sum(rot[j][i] * earth[3 + j] for j in range(3)) + body[3 + i] for i in range(3)]

    def _force_at(self, t: float) -> tuple[list[float], list[float]]:
        earth, body = [0.0] * 6, [0.0] * 6
        for d in self._forces:
            if d.kind == "force_step":
                w = d.wrench
            else:
                gain = math.sin(2.0 * math.pi * d.frequency_hz * (t - d.start_s) + d.phase_rad)
                w = tuple(a * gain for a in d.amplitude)
            acc = body if d.frame == "body" else earth
            for i in range(6):
                acc[i] += w[i]
        return earth, body

    def _boundaries(self) -> list[float]:
        times = {0.0}
        for d in self.scenario.disturbances:
            times.add(d.start_s)
            if math.isfinite(d.end_s):
                times.add(d.end_s)
        return sorted(times)

    def _refresh_disturbances(self, t: float) -> None:
        """Recompute the active set at a schedule boundary (buoyancy, damping, currents, forces)."""
        active = [d for d in self.scenario.disturbances if d.active(t)]
        self._params = _disturbed_params(self._base, active)
        self._target_n = [thrust_from_command(self._params.thruster, c) for c in self._commands]
        self._forces = [d for d in active if d.kind in ("force_step", "force_sine")]
        self._currents = [(i, d) for i, d in enumerate(self.scenario.disturbances)
                          if d.kind == "current" and d.active(t)]
        self._gm_active = any(any(s > 0.0 for s in d.gm_sigma_m_s) for _, d in self._currents)
        self._has_current = bool(self._currents)
        self._current = self._current_now()
        self._cob = self._params.cob_m.tolist()
        later = [b for b in self._schedule if b > t + 0.5 * self.dt_s]
        self._next_boundary = later[0] if later else math.inf

    def _step_currents(self) -> None:
        for i, d in self._currents:
            sigma = np.asarray(d.gm_sigma_m_s)
            a = math.exp(-self.dt_s / d.gm_tau_s)
            self._gm[i] = a * self._gm[i] + math.sqrt(1.0 - a * a) * sigma * self._rng.standard_normal(3)
        self._current = self._current_now()

    def _current_now(self) -> list[float]:
        total = np.zeros(3)
        for i, d in self._currents:
            total += np.asarray(d.velocity_m_s) + self._gm[i]
        return total.tolist()


def _disturbed_params(base: VehicleParams, active: list[Disturbance]) -> VehicleParams:
    """``base`` with the active buoyancy and damping disturbances applied."""
    delta_n = 0.0
    scale = np.ones(6)
    for d in active:
        if d.kind == "buoyancy":
            delta_n += d.net_buoyancy_gain * base.net_buoyancy_n + d.delta_n
        elif d.kind == "damping":
            scale = scale * np.asarray(d.scale)
    if delta_n == 0.0 and np.all(scale == 1.0):
        return base
    return with_disturbance(base, buoyancy_delta_n=delta_n, damping_scale=scale)


def _vec(values: Sequence[float], n: int, name: str) -> list[float]:
    out = [float(v) for v in np.asarray(values, dtype=np.float64).reshape(-1)]
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise ValueError(f"{name} must be {n} finite numbers, got {values!r}")
    return out


def kinematics(eta: Sequence[float], nu: Sequence[float]) -> tuple[list[float], Rows]:
    """eta_dot = J(eta) nu (paper eq. 1) on floats, and the rotation R(Theta) as rows.

    The same formulas as ``frames.jacobian`` (Fossen's Rzyx and Tzyx), unrolled
    for the RK4 hot path; ``tests/unit/test_plant.py`` checks them against it.

    Raises:
        SingularAttitudeError: within 1e-6 of |pitch| = pi/2 (Assumption 1).
    """
    phi, theta, psi = eta[3], eta[4], eta[5]
    if not abs(theta) < frames.PITCH_LIMIT_RAD:
        frames.attitude_transform(phi, theta)  # raises the standard error
    cphi, sphi = math.cos(phi), math.sin(phi)
    cth, sth = math.cos(theta), math.sin(theta)
    cpsi, spsi = math.cos(psi), math.sin(psi)
    rot = (
        (cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth),
        (spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi),
        (-sth, cth * sphi, cth * cphi),
    )
    u, v, w, p, q, r = nu
    tth = sth / cth
    return [
        rot[0][0] * u + rot[0][1] * v + rot[0][2] * w,
        rot[1][0] * u + rot[1][1] * v + rot[1][2] * w,
        rot[2][0] * u + rot[2][1] * v + rot[2][2] * w,
        p + (sphi * q + cphi * r) * tth,
        cphi * q - sphi * r,
        (sphi * q + cphi * r) / cth,
    ], rot
