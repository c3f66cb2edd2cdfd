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
  first-order lag, held constant over one physics step (a zero-order hold, as
  an ESC updates); tau = B @ thrust (``allocation``). See ``thrust_lag``.
- surface: the hull occupies ``hull_height_m`` below the body origin; when the
  origin rises above the surface (z < 0) the displaced volume, and so the
  buoyancy at the centre of buoyancy, falls linearly, reaching zero at
  z = -hull_height_m. A positively buoyant vehicle therefore floats at rest at
  z = -hull_height_m (1 - W / B), a few millimetres above the surface.
- current: the model sees the relative velocity ``nu_r = nu - [R^T V_c, 0]``
  (Fossen's irrotational current, constant over a step) in its damping and
  Coriolis terms (``model.body_acceleration``); ``d/dt (R^T V_c) =
  -omega x (R^T V_c)`` is added back so the state stays the absolute velocity.
  Its Gauss-Markov part (``disturbances.GaussMarkov``) is stepped once per
  physics step and held over it.
- timed disturbances from the scenario (``sim_vehicle.disturbances``): buoyancy
  and damping changes swap the true parameters at their boundaries; external
  wrenches (steps, pulses, sines, Gauss-Markov) come from a ``WrenchSource``,
  held over each physics step like the thrust (sampled at mid-step, the earth
  part rotated into the body at the step's start), so a step with a wrench
  and no current still takes the fast kernel path.
- a weakened thruster: ``Scenario.thruster_gains`` scales each thruster's
  target thrust (``mismatch.thrust_scale_by_thruster``), so ``thrust_n`` is
  what it really delivers.

Pure: no clocks, no I/O; ``advance(duration_s)`` and ``run(steps)`` move simulated time.

Speed (about 7 us of the ~10 us a 1 ms step costs is the RK4 arithmetic
itself): when M is diagonal (CG at the body origin, as for every preset) and
there is no current, a step is ``_rk4_submerged``, RK4 unrolled on floats over
``model.diagonal_kernel`` (the model's own float form of eqs. 1 and 3) with the
thrust and the held external wrench as the applied acceleration; it gives the
same numbers, bit for bit, as ``_rk4`` over ``derivative``, which takes over
for a step in which any stage is above the surface. Other cases (currents, an
off-centre CG) step with ``_rk4`` over ``derivative`` (the kernel when M is
diagonal and there is no current, ``model.body_acceleration`` otherwise).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from groundstation.core import model
from groundstation.core.frames import kinematics
from groundstation.core.jit import jit
from groundstation.core.params import VehicleParams, with_disturbance
from groundstation.core.thruster import thrust_from_command
from sim_vehicle.disturbances import GaussMarkov, WrenchSource, gm_generator
from sim_vehicle.scenario import Disturbance, Scenario
from sim_vehicle.thrust_lag import SNAP_N, ThrustLag, lag_wrench

FloatArray = NDArray[np.float64]
Rows = tuple[tuple[float, float, float], ...]
_NEVER = 2**62
"""A step index never reached (no later disturbance boundary)."""


class Plant:
    """Rigid-body plant of the simulated vehicle.

    Args:
        true_params: the plant's parameters at t = 0 (usually ``scenario.true_params(preset)``).
        scenario: timed disturbances and the hull height (sensors are not used here).
        seed: seeds the Gauss-Markov currents and wrenches.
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
        self._lag = ThrustLag(true_params.allocation, self.dt_s)
        self._hull_m = self.scenario.hull_height_m
        self._schedule = self._boundaries()
        self._gains = self.scenario.thruster_gains(true_params)
        self._wrench = WrenchSource(self.scenario.disturbances, self.dt_s, seed)
        self.reset(seed=seed, depth_m=initial_depth_m)

    # ------------------------------------------------------------------ state
    def reset(self, seed: int | None = None, depth_m: float = 0.0,
              eta: Sequence[float] | None = None, nu: Sequence[float] | None = None) -> None:
        """Back to t = 0 at rest (or the given eta / nu), thrusters idle, disturbances re-armed."""
        if seed is not None:
            self._seed = int(seed)
        x = [0.0] * 12
        x[2] = float(depth_m)
        if eta is not None:
            x[:6] = _vec(eta, 6, "eta")
        if nu is not None:
            x[6:] = _vec(nu, 6, "nu")
        self._x = x
        self.step_index = 0
        self._commands = [0.0] * self._n
        self._lag.reset()
        self._gm = {i: GaussMarkov(d.gm_sigma_m_s, d.gm_tau_s, self.dt_s, gm_generator(self._seed, i))
                    for i, d in enumerate(self.scenario.disturbances) if d.kind == "current" and any(d.gm_sigma_m_s)}
        self._wrench.reset(self._seed)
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
        return self._lag.thrust_n

    @property
    def tau_body(self) -> FloatArray:
        """Thruster body wrench B @ thrust, N / N m, a copy."""
        return np.array(self._lag.tau)

    def heave_force_n(self) -> float:
        """Earth-frame vertical force the thrusters deliver now, N (positive down)."""
        roll, pitch = self._x[3], self._x[4]
        x, y, z = self._lag.tau[:3]
        # third row of R(Theta): [-sin(pitch), cos(pitch) sin(roll), cos(pitch) cos(roll)]
        return -math.sin(pitch) * x + math.cos(pitch) * (math.sin(roll) * y + math.cos(roll) * z)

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
        values = list(map(float, commands))
        if not all(map(math.isfinite, values)):
            raise ValueError(f"thruster commands must be finite, got {values!r}")
        self._commands = [1.0 if c > 1.0 else -1.0 if c < -1.0 else c for c in values]
        self._retarget()

    def _retarget(self) -> None:
        tp = self._params.thruster
        self._lag.retarget([g * thrust_from_command(tp, c) for g, c in zip(self._gains, self._commands)],
                           tp.time_constant_s)

    # ------------------------------------------------------------------ time
    def advance(self, duration_s: float) -> int:
        """Integrate ``round(duration_s / dt)`` physics steps; returns the count."""
        steps = int(round(duration_s / self.dt_s))
        self.run(steps)
        return steps

    def step(self) -> None:
        """One physics step: disturbances, thruster lag (held over the step), then RK4."""
        self.run(1)

    def run(self, steps: int) -> None:
        """``steps`` physics steps (each as ``step`` describes)."""
        while steps > 0:
            if self.step_index >= self._boundary_step:
                self._refresh_disturbances(self.time_s)
            n = min(steps, self._boundary_step - self.step_index)
            self._integrate(n)
            steps -= n

    def _integrate(self, n: int) -> None:
        """``n`` steps inside which the active disturbances stay the same."""
        kernel = None if self._has_current else self._kernel
        if kernel is None:
            for _ in range(n):
                if self._gm_active:
                    self._step_currents()
                if self._forces:
                    self._hold_wrench()
                self._lag.step()
                self._x = self._rk4(self.time_s, self._x, self.dt_s)
                self.step_index += 1
            return
        lag, h, c = self._lag, self.dt_s, kernel.constants
        if self._forces:  # the held wrench joins the thrust in the applied acceleration
            i0, i1, i2, i3, i4, i5 = kernel.inverse_mass
            x = tuple(self._x)
            for _ in range(n):
                w0, w1, w2, w3, w4, w5 = self._hold_wrench()
                lag.step()
                t0, t1, t2, t3, t4, t5 = lag.tau
                acc = ((t0 + w0) * i0, (t1 + w1) * i1, (t2 + w2) * i2, (t3 + w3) * i3, (t4 + w4) * i4,
                       (t5 + w5) * i5)
                surfaced, x = rk4_submerged(c, x, acc, h)
                if surfaced:
                    x = tuple(self._rk4(self.time_s, list(x), h))
                self._x = list(x)
                self.step_index += 1
            return
        while n > 0:  # thrust alone: the lag and RK4 together, compiled with [fast], until a stage surfaces
            k, rate, spread, active, tau, target, delta = lag.progress()
            x, done, k, active, tau, surfaced = integrate_submerged(
                c, tuple(self._x), n, h, k, rate, spread, active, tau, target, delta, SNAP_N)
            lag.advance_to(k, active, tau)
            self._x = list(x)
            self.step_index += done
            n -= done
            if surfaced:  # step ``done`` has its thrust already; it needs ``derivative`` (lost buoyancy)
                self._x = self._rk4(self.time_s, self._x, h)
                self.step_index += 1
                n -= 1

    def _rk4(self, t: float, x: list[float], h: float) -> list[float]:
        hh = 0.5 * h
        k1 = self.derivative(t, x)
        k2 = self.derivative(t + hh, [a + hh * b for a, b in zip(x, k1)])
        k3 = self.derivative(t + hh, [a + hh * b for a, b in zip(x, k2)])
        k4 = self.derivative(t + h, [a + h * b for a, b in zip(x, k3)])
        h6 = h / 6.0
        return [a + h6 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]

    def derivative(self, t: float, x: list[float]) -> list[float]:
        """d/dt [eta, nu] for the current inputs (the RK4 right-hand side).

        The thrust and the external wrench are those held over the step in
        progress (``external_wrench_body``); the lost buoyancy above the surface
        follows ``x``.

        Args:
            t: simulated time, s.
            x: the 12-state [eta, nu].
        """
        eta, nu = x[:6], x[6:]
        tau, kernel = self._lag.tau, self._kernel
        if kernel is not None and not self._has_current:
            if self._forces or eta[2] < 0.0:
                ext = self._external(t, eta, kinematics(eta, nu)[1])
                tau = [a + b for a, b in zip(tau, ext)]  # type: ignore[arg-type]
            acc = [a * m for a, m in zip(tau, kernel.inverse_mass)]
            return list(kernel.derivative(*x[3:], *acc))
        eta_dot, rot = kinematics(eta, nu)
        ext = self._external(t, eta, rot)
        wrench = tuple(tau) if ext is None else tuple([a + b for a, b in zip(tau, ext)])
        if not self._has_current:
            return eta_dot + self._acceleration(eta, tuple(nu), wrench)
        cx, cy, cz = self._current
        v_c = [rot[0][i] * cx + rot[1][i] * cy + rot[2][i] * cz for i in range(3)]
        nu_r = (nu[0] - v_c[0], nu[1] - v_c[1], nu[2] - v_c[2], nu[3], nu[4], nu[5])
        nu_dot = self._acceleration(eta, nu_r, wrench)
        p, q, r = nu[3], nu[4], nu[5]
        # d/dt (R^T V_c) = -omega x v_c
        nu_dot[0] -= q * v_c[2] - r * v_c[1]
        nu_dot[1] -= r * v_c[0] - p * v_c[2]
        nu_dot[2] -= p * v_c[1] - q * v_c[0]
        return eta_dot + nu_dot

    def _acceleration(self, eta: list[float], nu: tuple[float, ...], wrench: tuple[float, ...]) -> list[float]:
        """``model.body_acceleration`` on floats: the diagonal kernel when M is diagonal, else the general form."""
        kernel, m = self._kernel, self._model
        if kernel is not None:
            i0, i1, i2, i3, i4, i5 = kernel.inverse_mass
            w0, w1, w2, w3, w4, w5 = wrench
            return list(kernel.derivative(eta[3], eta[4], eta[5], *nu, w0 * i0, w1 * i1, w2 * i2, w3 * i3,
                                          w4 * i4, w5 * i5)[6:])
        return list(model.general_acceleration(m.mass_rows, m.mass_inv_rows, m.damping_lin, m.damping_quad,
                                               m.moments_wb, eta[3], eta[4], nu, wrench))

    # ------------------------------------------------------------------ disturbances
    @property
    def external_wrench_body(self) -> tuple[float, ...]:
        """The scenario's external wrench held over the current (or last) physics step, body axes, N / N m."""
        return tuple(self._held)

    def _hold_wrench(self) -> list[float]:
        """Sample the wrench disturbances for the next step: a zero-order hold, like the thrust.

        Gauss-Markov parts advance one step; the wrench is evaluated at mid-step
        and its earth part rotated into the body at the step's starting attitude
        (over 1 ms a 0.5 Hz sine or a turning vehicle changes by < 0.3 %).
        """
        if self._wrench_gm:
            self._wrench.step()
        x = self._x
        self._held = self._wrench.body_wrench(self.time_s + 0.5 * self.dt_s, x[3], x[4], x[5])
        return self._held

    def _external(self, t: float, eta: list[float], rot: Rows) -> list[float] | None:
        """External body wrench: the held wrench disturbances plus the buoyancy lost above the surface."""
        if not self._forces and eta[2] >= 0.0:
            return None
        ext = list(self._held) if self._forces else [0.0] * 6
        z = eta[2]
        if z < 0.0:
            lost_n = self._params.buoyancy_n * min(1.0, -z / self._hull_m)
            # lost buoyancy acts down at the centre of buoyancy: moment (R r_b) x [0, 0, lost]
            xb, yb, _ = (sum(rot[i][j] * self._cob[j] for j in range(3)) for i in range(3))
            earth = (0.0, 0.0, lost_n, yb * lost_n, -xb * lost_n, 0.0)
            for i in range(3):
                ext[i] += sum(rot[j][i] * earth[j] for j in range(3))
                ext[3 + i] += sum(rot[j][i] * earth[3 + j] for j in range(3))
        return ext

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
        self._model = model.prepare(self._params)
        self._kernel = self._model.diagonal
        self._retarget()
        self._forces = self._wrench.activate(t)
        self._wrench_gm = self._wrench.stepping
        self._held = [0.0] * 6
        self._currents = [(i, d) for i, d in enumerate(self.scenario.disturbances)
                          if d.kind == "current" and d.active(t)]
        self._gm_active = any(i in self._gm for i, _ in self._currents)
        self._has_current = bool(self._currents)
        self._current = self._current_now()
        self._cob = self._params.cob_m.tolist()
        later = [b for b in self._schedule if b > t + 0.5 * self.dt_s]
        self._boundary_step = self._first_step_at(later[0]) if later else _NEVER

    def _first_step_at(self, t_s: float) -> int:
        """The first step index k (after now) with k * dt >= t_s."""
        k = max(self.step_index + 1, int(t_s / self.dt_s) - 1)
        while k * self.dt_s < t_s:
            k += 1
        return k

    def _step_currents(self) -> None:
        for i, _ in self._currents:
            gm = self._gm.get(i)
            if gm is not None:
                gm.step()
        self._current = self._current_now()

    def _current_now(self) -> list[float]:
        total = [0.0, 0.0, 0.0]
        for i, d in self._currents:
            gm = self._gm.get(i)
            part = gm.value if gm is not None else (0.0, 0.0, 0.0)
            total = [s + v + g for s, v, g in zip(total, d.velocity_m_s, part)]
        return total


_derivative = model.diagonal_derivative  # the model's diagonal kernel, compiled with [fast]
_lag_wrench = lag_wrench


@jit
def rk4_submerged(c: tuple[float, ...], x: tuple[float, ...], acc: tuple[float, ...],
                  h: float) -> tuple[bool, tuple[float, ...]]:
    """One RK4 step of ``Plant._rk4`` on the diagonal kernel, on floats: (surfaced, new state).

    ``c`` is the vehicle's ``DiagonalKernel.constants``, ``acc`` the applied
    acceleration M^-1 (tau + external) held over the step. The same sums as
    ``_rk4`` over ``derivative`` (so, interpreted, the same result bit for bit),
    unrolled. If any stage is above the surface (z < 0), where the lost buoyancy
    needs ``derivative``, it returns (True, x) unchanged.
    """
    X, Y, Z, f0, t0, s0, u0, v0, w0, p0, q0, r0 = x
    a0, a1, a2, a3, a4, a5 = acc
    hh = 0.5 * h
    if Z < 0.0:
        return True, x
    A0, A1, A2, A3, A4, A5, A6, A7, A8, A9, A10, A11 = _derivative(
        c, f0, t0, s0, u0, v0, w0, p0, q0, r0, a0, a1, a2, a3, a4, a5)
    if Z + hh * A2 < 0.0:
        return True, x
    B0, B1, B2, B3, B4, B5, B6, B7, B8, B9, B10, B11 = _derivative(
        c, f0 + hh * A3, t0 + hh * A4, s0 + hh * A5, u0 + hh * A6, v0 + hh * A7, w0 + hh * A8,
        p0 + hh * A9, q0 + hh * A10, r0 + hh * A11, a0, a1, a2, a3, a4, a5)
    if Z + hh * B2 < 0.0:
        return True, x
    C0, C1, C2, C3, C4, C5, C6, C7, C8, C9, C10, C11 = _derivative(
        c, f0 + hh * B3, t0 + hh * B4, s0 + hh * B5, u0 + hh * B6, v0 + hh * B7, w0 + hh * B8,
        p0 + hh * B9, q0 + hh * B10, r0 + hh * B11, a0, a1, a2, a3, a4, a5)
    if Z + h * C2 < 0.0:
        return True, x
    D0, D1, D2, D3, D4, D5, D6, D7, D8, D9, D10, D11 = _derivative(
        c, f0 + h * C3, t0 + h * C4, s0 + h * C5, u0 + h * C6, v0 + h * C7, w0 + h * C8,
        p0 + h * C9, q0 + h * C10, r0 + h * C11, a0, a1, a2, a3, a4, a5)
    h6 = h / 6.0
    return False, (X + h6 * (A0 + 2.0 * (B0 + C0) + D0), Y + h6 * (A1 + 2.0 * (B1 + C1) + D1),
                   Z + h6 * (A2 + 2.0 * (B2 + C2) + D2), f0 + h6 * (A3 + 2.0 * (B3 + C3) + D3),
                   t0 + h6 * (A4 + 2.0 * (B4 + C4) + D4), s0 + h6 * (A5 + 2.0 * (B5 + C5) + D5),
                   u0 + h6 * (A6 + 2.0 * (B6 + C6) + D6), v0 + h6 * (A7 + 2.0 * (B7 + C7) + D7),
                   w0 + h6 * (A8 + 2.0 * (B8 + C8) + D8), p0 + h6 * (A9 + 2.0 * (B9 + C9) + D9),
                   q0 + h6 * (A10 + 2.0 * (B10 + C10) + D10), r0 + h6 * (A11 + 2.0 * (B11 + C11) + D11))


_rk4_step = rk4_submerged


@jit
def integrate_submerged(c: tuple[float, ...], x: tuple[float, ...], n: int, h: float, k: int, rate: float,
                        spread_n: float, active: bool, tau: tuple[float, ...], tau_target: tuple[float, ...],
                        tau_delta: tuple[float, ...], snap_n: float
                        ) -> tuple[tuple[float, ...], int, int, bool, tuple[float, ...], bool]:
    """Up to ``n`` steps of ``Plant.run`` with thrust alone: the lag (``lag_wrench``), then ``rk4_submerged``.

    Args:
        c: ``DiagonalKernel.constants``; its first six are 1 / M_ii.
        x: the 12-state; h: the step, s.
        k .. tau_delta: the lag's state (``ThrustLag.progress``); snap_n: ``thrust_lag.SNAP_N``.

    Returns:
        (x, steps done, k, active, tau, surfaced): when ``surfaced``, step ``steps done`` has
        had its lag step (``tau``) but not its RK4 step, which the caller makes with
        ``derivative`` (the lost buoyancy above the surface).
    """
    i0, i1, i2, i3, i4, i5 = c[0], c[1], c[2], c[3], c[4], c[5]
    for i in range(n):
        if active:
            k += 1
            active, tau = _lag_wrench(k, rate, spread_n, tau_target, tau_delta, snap_n)
        t0, t1, t2, t3, t4, t5 = tau
        surfaced, new = _rk4_step(c, x, (t0 * i0, t1 * i1, t2 * i2, t3 * i3, t4 * i4, t5 * i5), h)
        if surfaced:
            return x, i, k, active, tau, True
        x = new
    return x, n, k, active, tau, False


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
