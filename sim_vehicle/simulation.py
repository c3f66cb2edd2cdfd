"""The simulated vehicle without I/O: plant, sensors, ESC timeout and arming, in simulated time.

``Simulation`` is what ``SimVehicle`` (``server.py``) drives from its clock and
what benchmarks and tests drive directly. It has no clock, lock or socket:
every method runs on the caller's thread and time moves only in ``step()`` and ``run()``.

Thrust is zero unless the vehicle is armed (``armed``, the ESCs' enable), the
newest command says ``armed`` and it is younger than ``esc_timeout_s`` of
simulated time; ``thrust_timeout`` reports the last case (also before the
first command), like an ESC whose input stopped.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from drivers.zenoh.wire import GroundTruth
from groundstation.core.params import VehicleParams
from groundstation.core.types import Telemetry
from sim_vehicle.plant import Plant
from sim_vehicle.scenario import Scenario
from sim_vehicle.sensors import Sensors


class Simulation:
    """Plant + sensors + ESC behaviour, advanced one physics step at a time.

    Args:
        preset: the vehicle preset (what the controller believes).
        scenario: mismatch, sensors, surface and timed disturbances of the true plant.
        seed: seeds sensor noise, gyro bias and currents.
        physics_dt_s: RK4 step, s.
        esc_timeout_s: commands older than this (simulated time) give zero thrust, s.
        initial_depth_m: depth at reset, m.
    """

    def __init__(
        self,
        preset: VehicleParams,
        scenario: Scenario,
        seed: int = 0,
        physics_dt_s: float = 0.001,
        esc_timeout_s: float = 0.25,
        initial_depth_m: float = 0.0,
    ) -> None:
        if not esc_timeout_s > 0.0:
            raise ValueError(f"esc_timeout_s must be > 0, got {esc_timeout_s!r}")
        self.preset = preset
        self.scenario = scenario
        self.esc_timeout_s = float(esc_timeout_s)
        self.armed = True
        self.seed = int(seed)
        self.plant = Plant(scenario.true_params(preset), scenario, seed, physics_dt_s, initial_depth_m)
        self.sensors = Sensors(
            scenario.depth, scenario.attitude, physics_dt_s, seed, scenario.position, scenario.accelerometer
        )
        preset_thrust = preset.thruster
        self._thrust_capacity_n = max(preset_thrust.max_forward_n, preset_thrust.max_reverse_n) * max(
            1, self.plant.n_thrusters
        )
        self._timeout_steps = max(1, int(round(esc_timeout_s / physics_dt_s)))
        self.reset(seed, initial_depth_m)

    @property
    def n_thrusters(self) -> int:
        """Number of thrusters of the vehicle."""
        return self.plant.n_thrusters

    @property
    def step_index(self) -> int:
        """Physics steps since reset."""
        return self.plant.step_index

    @property
    def time_s(self) -> float:
        """Simulated time since reset, s."""
        return self.plant.time_s

    @property
    def dt_s(self) -> float:
        """Physics step, s."""
        return self.plant.dt_s

    @property
    def thrust_timeout(self) -> bool:
        """True when thrust is zero because no command arrived within the ESC timeout."""
        return self._timed_out

    def reset(self, seed: int | None = None, depth_m: float = 0.0) -> None:
        """Back to t = 0 at rest at ``depth_m``; commands forgotten; sensors re-seeded and primed."""
        if seed is not None:
            self.seed = int(seed)
        self.plant.reset(seed=self.seed, depth_m=depth_m)
        eta, nu = self.plant.state_lists()
        self.sensors.reset(self.seed, 0, eta, nu)
        self._command: tuple[float, ...] = (0.0,) * self.n_thrusters
        self._command_armed = False
        self._last_command_step: int | None = None
        self._timed_out = True

    def command(self, commands: Sequence[float], armed: bool) -> None:
        """Take a new command at the current step (validated by the caller)."""
        self._command = tuple(map(float, commands))
        self._command_armed = bool(armed)
        self._last_command_step = self.step_index
        self._timed_out = False
        self._apply()

    def set_armed(self, armed: bool) -> None:
        """Enable or disable the ESCs; disabled means zero thrust at once."""
        self.armed = bool(armed)
        self._apply()

    def _apply(self) -> None:
        on = self.armed and self._command_armed and not self._timed_out
        self.plant.set_commands(self._command if on else (0.0,) * self.n_thrusters)

    def step(self) -> bool:
        """One physics step; returns True when a sensor published a new sample."""
        return self.run(1)

    def run(self, steps: int) -> bool:
        """``steps`` physics steps; True if any produced a new sample.

        The same as ``steps`` calls of ``step``: before each physics step the
        ESC timeout is checked, after it the sensors sample what is due. The
        plant runs uninterrupted between the steps where either can act
        (``Sensors.next_event_step``, the timeout step), which is what makes
        this faster than stepping one at a time.
        """
        fresh = False
        end = self.plant.step_index + steps
        while self.plant.step_index < end:
            now = self.plant.step_index
            last = self._last_command_step
            stop = min(end, self.sensors.next_event_step(now))
            if not self._timed_out and last is not None:
                if now - last >= self._timeout_steps:
                    self._timed_out = True
                    self._apply()
                else:
                    stop = min(stop, last + self._timeout_steps)
            self.plant.run(stop - now)
            eta, nu = self.plant.state_lists()
            fresh = self.sensors.update(stop, eta, nu, self._thrust_fraction()) or fresh
        return fresh

    def _thrust_fraction(self) -> float:
        """The thrusters' mean |thrust| over their capacity now (the accelerometer's vibration scale)."""
        if self.sensors.accel_cfg is None:
            return 0.0
        return sum(abs(f) for f in self.plant.thrust_n) / self._thrust_capacity_n

    def next_output_step(self) -> int:
        """The physics step at which the next sensor sample will be published."""
        return self.sensors.next_output_step(self.step_index)

    def telemetry(self, seq: int, received_s: float = math.nan) -> Telemetry:
        """The latest sensor values as a telemetry record numbered ``seq`` (position NaN without a fix).

        ``received_s``: the record's receive time, for a link that hands it over directly (``InProcessLink``).
        """
        d, a, fix = self.sensors.depth, self.sensors.attitude, self.sensors.position
        position = (
            {} if fix is None else {"north_m": fix.north_m, "east_m": fix.east_m, "position_stamp_s": fix.stamp_s}
        )
        acc, imu = self.sensors.accel, self.sensors.imu
        if acc is not None:
            vn, ve, vd = imu.velocity
            position.update(
                accel_x_m_s2=acc.x_m_s2,
                accel_y_m_s2=acc.y_m_s2,
                accel_z_m_s2=acc.z_m_s2,
                imu_velocity_north_m_s=vn,
                imu_velocity_east_m_s=ve,
                imu_velocity_down_m_s=vd,
                imu_stamp_s=imu.stamp_s,
            )
        return Telemetry(
            seq=seq,
            depth_m=d.depth_m,
            depth_stamp_s=d.stamp_s,
            roll_rad=a.roll_rad,
            pitch_rad=a.pitch_rad,
            yaw_rad=a.yaw_rad,
            roll_rate_rad_s=a.roll_rate_rad_s,
            pitch_rate_rad_s=a.pitch_rate_rad_s,
            yaw_rate_rad_s=a.yaw_rate_rad_s,
            attitude_stamp_s=a.stamp_s,
            vehicle_armed=self.armed,
            thrust_timeout=self._timed_out,
            received_s=received_s,
            **position,
        )

    def truth(self, seq: int) -> GroundTruth:
        """The true state now, numbered ``seq`` (pairs with the telemetry of the same seq)."""
        eta, nu = self.plant.state_lists()
        return GroundTruth(
            seq=seq,
            time_s=self.time_s,
            eta=tuple(eta),
            nu=tuple(nu),
            heave_force_n=self.plant.heave_force_n(),
            thrust_n=self.plant.thrust_n,
        )
