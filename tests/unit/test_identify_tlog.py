"""``identify_tlog``: heave data rebuilt from a vehicle's MAVLink messages in a ``.tlog``.

The tlogs here are written with the project's own ``TlogWriter`` and pymavlink's encoder, the
way a link records them: a vehicle (system 1) that floats disarmed at the surface, arms, and
dives along a known profile while its servo outputs change; a ground station's messages
(system 200) are mixed in and must be ignored.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from drivers.mavlink.codec import DepthConfig, pressure_from_depth, thrust_from_pwm
from drivers.mavlink.connection import A
from drivers.mavlink.tlog import TlogWriter
from groundstation.config.load import load_vehicle
from groundstation.identify.fit import IdentifyError
from groundstation.identify.tlog_heave import earth_heave_force_n, load_tlog_heave_data, servo_thrusts_n

PARAMS = load_vehicle("leonard")
SURFACE_HPA = 1013.0


class _Clock:
    def __init__(self) -> None:
        self.t = 1.7e9

    def __call__(self) -> float:
        return self.t


def _depth(t: float) -> float:
    return 0.0 if t < 2.0 else 0.5 + 0.3 * math.sin(0.5 * (t - 2.0))


def _pwm(t: float) -> tuple[int, ...]:
    step = 1500 + (40 if int(t * 10) % 20 < 10 else -40)
    return tuple([step] * PARAMS.n_thrusters + [0] * (16 - PARAMS.n_thrusters))


def _write(
    path: Path, boots: list[tuple[float, float]], vehicle_type: int = A.MAV_TYPE_SUBMARINE, gcs_noise: bool = True
) -> None:
    """One boot per (duration s, arm time s) pair; 50 Hz pressure and attitude, 10 Hz servos, 1 Hz heartbeats."""
    clock = _Clock()
    tlog = TlogWriter(path, clock=clock)
    vehicle = A.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = A.MAVLink(None, srcSystem=200, srcComponent=190)
    cfg = DepthConfig()
    for duration, arm_at in boots:
        for k in range(int(duration * 50)):
            t = k / 50.0
            clock.t += 0.02
            ms = int(round(t * 1000))
            msgs = [
                (
                    vehicle,
                    vehicle.scaled_pressure2_encode(ms, pressure_from_depth(_depth(t), SURFACE_HPA, cfg), 0.0, 1500),
                ),
                (vehicle, vehicle.attitude_encode(ms, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0)),
            ]
            if k % 5 == 0:
                msgs.append((vehicle, vehicle.servo_output_raw_encode(ms * 1000, 0, *_pwm(t))))
            if k % 50 == 0:
                base = A.MAV_MODE_FLAG_SAFETY_ARMED if t >= arm_at else 0
                msgs.append(
                    (vehicle, vehicle.heartbeat_encode(vehicle_type, A.MAV_AUTOPILOT_ARDUPILOTMEGA, base, 19, 4))
                )
                if gcs_noise:  # the ground station's own traffic, as our tlogs hold it
                    msgs.append((gcs, gcs.heartbeat_encode(A.MAV_TYPE_GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, 4)))
                    msgs.append((gcs, gcs.scaled_pressure2_encode(ms, 2000.0, 0.0, 0)))
            for sender, m in msgs:
                m.pack(sender)
                tlog.write_message(m)
    tlog.close()


def test_depth_and_force_are_rebuilt_from_the_vehicles_messages_while_armed(tmp_path: Path) -> None:
    path = tmp_path / "run.tlog"
    _write(path, [(30.0, 3.0)])
    data = load_tlog_heave_data(path, PARAMS)
    assert data.dt_s == pytest.approx(0.02, rel=1e-6)
    assert data.t_s[0] == 0.0 and 25.0 < data.t_s[-1] < 27.5  # armed from ~3 s (heartbeat) to the end
    t_vehicle = data.t_s + 3.0
    assert np.max(np.abs(data.position - np.array([_depth(t) for t in t_vehicle]))) < 2e-3
    want = [
        sum(
            float(PARAMS.allocation[2, i]) * thrust_from_pwm(PARAMS.thruster, p)
            for i, p in enumerate(_pwm(math.floor(t * 10 + 1e-6) / 10)[: PARAMS.n_thrusters])
        )
        for t in t_vehicle
    ]
    assert np.allclose(data.effort, want, atol=1e-9)
    assert data.thrust_time_constant_s == PARAMS.thruster.time_constant_s


def test_the_longest_boot_is_kept_after_a_reboot(tmp_path: Path) -> None:
    path = tmp_path / "reboot.tlog"
    _write(path, [(12.0, 3.0), (30.0, 3.0)])
    assert load_tlog_heave_data(path, PARAMS).t_s[-1] > 25.0


def test_a_tlog_never_armed_or_not_of_a_submarine_gets_a_clear_error(tmp_path: Path) -> None:
    never = tmp_path / "never.tlog"
    _write(never, [(10.0, 99.0)])
    with pytest.raises(IdentifyError, match="never armed"):
        load_tlog_heave_data(never, PARAMS)
    rover = tmp_path / "rover.tlog"
    _write(rover, [(10.0, 3.0)], vehicle_type=A.MAV_TYPE_GROUND_ROVER, gcs_noise=False)
    with pytest.raises(IdentifyError, match="not a .tlog of an ArduSub vehicle"):
        load_tlog_heave_data(rover, PARAMS)
    garbage = tmp_path / "garbage.tlog"
    garbage.write_bytes(bytes(range(256)) * 40)
    with pytest.raises(IdentifyError, match="not a .tlog of an ArduSub vehicle"):
        load_tlog_heave_data(garbage, PARAMS)


def test_servo_thrust_has_no_thrust_in_the_esc_zone_and_the_heave_force_turns_with_the_vehicle() -> None:
    n = PARAMS.n_thrusters
    assert servo_thrusts_n(PARAMS, [1510] * n, zone_us=25) == [0.0] * n
    assert servo_thrusts_n(PARAMS, [1510] * n) == [thrust_from_pwm(PARAMS.thruster, 1510)] * n
    assert servo_thrusts_n(PARAMS, [0] * n) == [0.0] * n  # an unused output
    thrusts = servo_thrusts_n(PARAMS, [1600] * n)
    body = PARAMS.allocation[:3] @ np.asarray(thrusts)
    assert earth_heave_force_n(PARAMS, thrusts, 0.0, 0.0) == pytest.approx(body[2])
    roll = math.radians(30.0)  # R's third row at roll phi: (0, sin phi, cos phi)
    assert earth_heave_force_n(PARAMS, thrusts, roll, 0.0) == pytest.approx(
        math.sin(roll) * body[1] + math.cos(roll) * body[2]
    )
