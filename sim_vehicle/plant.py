"""The simulated vehicle's physics: RK4 on the shared 6-DOF model, thrusters, surface, disturbances.

State (docs/design.md §1): pose ``eta = [x, y, z, roll, pitch, yaw]`` (NED, z =
depth of the body origin, positive down) and body velocity ``nu = [u, v, w, p,
q, r]``. Each physics step integrates

    eta_dot = J(eta) nu                                   (paper eq. 1)
    nu_dot  = body acceleration (eq. 3; true params, nu_r, tau + external) + current term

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
  Coriolis terms (``stepping.state_derivative``); ``d/dt (R^T V_c) =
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

Speed: a run of steps between disturbance boundaries and sensor samples is one
call of ``stepping.integrate`` (the lag, the held wrench and RK4 over the
model's float forms: ``model.diagonal_derivative`` when M is diagonal, as for
every preset, ``model.general_acceleration`` otherwise), compiled with the
``[fast]`` extra (``groundstation.core.jit``; about 0.3 us a 1 ms step against
~10 us interpreted); only the wrench's and the current's time-varying parts
are computed here in Python, a row per step.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from groundstation.core.frames import check_pitch, kinematics  # noqa: F401 (kinematics: re-exported, as before)
from groundstation.core.params import VehicleParams, with_disturbance
from groundstation.core.thruster import thrust_from_command
from sim_vehicle import stepping
from sim_vehicle.disturbances import GaussMarkov, WrenchSource, gm_generator
from sim_vehicle.scenario import Disturbance, Scenario
from sim_vehicle.thrust_lag import SNAP_N, ThrustLag

FloatArray = NDArray[np.float64]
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
        self._no_wrench, self._no_current = stepping.empty_table(12), stepping.empty_table(3)
        self.reset(seed=seed, depth_m=initial_depth_m)
        self._integrate(0)  # loads (or, the first time, compiles) the stepping kernel now, not in the first step

    # ------------------------------------------------------------------ state
    def reset(
        self,
        seed: int | None = None,
        depth_m: float = 0.0,
        eta: Sequence[float] | None = None,
        nu: Sequence[float] | None = None,
    ) -> None:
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
        self._gm = {
            i: GaussMarkov(d.gm_sigma_m_s, d.gm_tau_s, self.dt_s, gm_generator(self._seed, i))
            for i, d in enumerate(self.scenario.disturbances)
            if d.kind == "current" and any(d.gm_sigma_m_s)
        }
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
        self._lag.retarget(
            [g * thrust_from_command(tp, c) for g, c in zip(self._gains, self._commands)], tp.time_constant_s
        )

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
        """``n`` steps inside which the active disturbances stay the same (``stepping.integrate``).

        The wrench's and the current's time-varying parts (sines, Gauss-Markov) are
        computed here, a row per step; the rest is one call into the stepping kernel.
        """
        h, first = self.dt_s, self.step_index
        wrenches = currents = None
        if self._forces:
            source, rows = self._wrench, []
            for i in range(n):
                if self._wrench_gm:
                    source.step()
                earth, body = source.parts((first + i) * h + 0.5 * h)  # at mid-step, as time_s + dt / 2
                rows.append((*earth, *body))
            wrenches = stepping.table(rows, 12)
        if self._has_current:
            rows = []
            for _ in range(n):
                if self._gm_active:
                    self._step_currents()
                rows.append(tuple(self._current))
            currents = stepping.table(rows, 3)
        k, rate, spread, active, tau, target, delta = self._lag.progress()
        x, done, k, active, tau, held = _integrate_kernel()(
            self._constants,
            tuple(self._x),
            n,
            h,
            k,
            rate,
            spread,
            active,
            tau,
            target,
            delta,
            SNAP_N,
            self._no_wrench if wrenches is None else wrenches,
            self._wrench.earth_frame,
            self._no_current if currents is None else currents,
            self._has_current,
            tuple(self._held),
        )
        self._lag.advance_to(k, active, tau)
        self._x = list(x)
        self._held = list(held)
        self.step_index += done
        if done < n:
            check_pitch(x[4])  # raises SingularAttitudeError (Assumption 1)

    def derivative(self, t: float, x: Sequence[float]) -> list[float]:
        """d/dt [eta, nu] for the inputs held over the step in progress (``stepping.state_derivative``).

        The thrust and the external wrench are those held over the step in
        progress (``external_wrench_body``); the lost buoyancy above the surface
        follows ``x``.

        Args:
            t: simulated time, s (the held inputs do not depend on it).
            x: the 12-state [eta, nu].
        """
        current = tuple(self._current) if self._has_current else None
        return stepping.derivative(self._constants, [float(v) for v in x], self._lag.tau, self._held, current)

    # ------------------------------------------------------------------ disturbances
    @property
    def external_wrench_body(self) -> tuple[float, ...]:
        """The scenario's external wrench held over the current (or last) physics step, body axes, N / N m."""
        return tuple(self._held)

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
        self._constants = stepping.plant_constants(self._params, self._hull_m)
        self._retarget()
        self._forces = self._wrench.activate(t)
        self._wrench_gm = self._wrench.stepping
        self._held = [0.0] * 6
        self._currents = [
            (i, d) for i, d in enumerate(self.scenario.disturbances) if d.kind == "current" and d.active(t)
        ]
        self._gm_active = any(i in self._gm for i, _ in self._currents)
        self._has_current = bool(self._currents)
        self._current = self._current_now()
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


def _integrate_kernel() -> Callable[..., Any]:
    """``stepping.integrate``, as its numba dispatcher once compiled (one Python call less per run of steps)."""
    global _KERNEL
    if _KERNEL is None:
        kernel = stepping.integrate
        _KERNEL = kernel.dispatcher() if hasattr(kernel, "dispatcher") else kernel
    return _KERNEL


_KERNEL: Callable[..., Any] | None = None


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
