"""An ArduSub-like MAVLink face for the simulated vehicle (``sim-vehicle --mavlink URL``).

It speaks to a ground station the way ArduSub on a BlueROV2 does, so the
MAVLink link can be tested without hardware:

- HEARTBEAT at 1 Hz as MAV_TYPE_SUBMARINE / ArduPilot, with ArduSub's mode
  numbers in ``custom_mode`` and the armed flag; SYS_STATUS at 2 Hz.
- Streams as ArduSub 4.7 does (``mavlink_face_streams``): ATTITUDE,
  SCALED_PRESSURE2 and VFR_HUD at its default rates before anyone asks;
  MAV_CMD_SET_MESSAGE_INTERVAL sets any of SCALED_PRESSURE2 (the depth
  sensor, read at 10 Hz and repeated between reads), SCALED_PRESSURE,
  ATTITUDE, SCALED_IMU2, SERVO_OUTPUT_RAW, VFR_HUD and GLOBAL_POSITION_INT
  (the EKF's vertical speed) and EKF_STATUS_REPORT (3 Hz by default, with
  the firmware's start-up flags: ``mavlink_face_streams.EkfTimeline``), sent
  from the simulator's samples at the requested intervals of simulated time
  (never faster than the samples).
- PARAM_REQUEST_READ of ``BARO2_GND_PRESS`` (the depth sensor's surface
  calibration, Pa), ``BARO1_GND_PRESS``, ``MAV_GCS_SYSID`` (ArduSub 4.7's
  name; ``SYSID_MYGCS`` before 4.7 is not answered, as 4.7 does not),
  ``JS_GAIN_DEFAULT``/``MIN``/``MAX``, ``JS_THR_GAIN``, ``FS_PILOT_TIMEOUT``,
  ``FS_GCS_TIMEOUT``.
- MAV_CMD_COMPONENT_ARM_DISARM (arms the simulator's ESCs), mode changes
  (MAV_CMD_DO_SET_MODE and SET_MODE), COMMAND_ACK addressed to the sender.
- MANUAL_CONTROL and RC_CHANNELS_OVERRIDE only from the GCS system id
  (ArduSub's MAV_GCS_SYSID) and addressed to this vehicle. They set RC channel
  overrides as ArduSub does; in MANUAL mode and armed, the "wrench" thrust path
  mixes RC 1-6 through the motor mixer, the "pwm" path passes RC channels
  straight to the servos (SERVOn_FUNCTION = RCINn).
- Pilot-input failsafe (FS_PILOT_INPUT 2, ArduSub's default): no pilot input
  for ``pilot_timeout_s`` (3 s) while armed sends "Lost manual control", sets
  RC 1-8 to neutral and disarms (``pilot_failsafe_disarms=False``: neutral only).
- GCS failsafe (FS_GCS_ENABLE 2): once the GCS system id was heard, nothing
  from it (heartbeat, pilot input) for ``gcs_timeout_s`` (5 s) while armed
  sends "GCS Failsafe" and disarms.
- With a signing key, unsigned or badly signed packets are dropped and counted;
  malformed bytes are counted.

Only MANUAL mode is emulated: in other modes the thrusters stay neutral.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

from drivers.ardusub.mixing import Mixer, mix, mixer_from_allocation
from drivers.mavlink import codec
from drivers.mavlink.connection import A, MavConnection
from drivers.mavlink.receive_loop import ReceiveLoop
from groundstation.core.params import VehicleParams
from groundstation.core.types import Telemetry, ThrusterCommand
from sim_vehicle.mavlink_face_streams import (
    DEPTH_READING_HZ,
    ENCLOSURE_HPA,
    SIM_STREAMS,
    WALL_STREAMS,
    EkfTimeline,
    FaceStreams,
    stream_message,
)

DEFAULT_GCS_SYSID = 200
REAPPLY_S = 0.1
"""Held outputs are re-applied this often (the simulator's ESC timeout is longer)."""


class MavlinkFace:
    """ArduSub-like MAVLink endpoint of a ``SimVehicle``.

    Args:
        sim: the simulated vehicle (``apply_command``, ``set_armed``, ``armed``,
            ``add_listener``, ``n_thrusters``).
        url: pymavlink device, e.g. ``udpout:127.0.0.1:14550`` (to a ground
            station listening there) or ``udpin:0.0.0.0:14550``.
        signing_key: 32-byte MAVLink 2 key: sign everything, accept only signed.
        gcs_sysid: the only system id whose MANUAL_CONTROL / RC_CHANNELS_OVERRIDE
            is obeyed (ArduSub's MAV_GCS_SYSID; ours defaults to 200).
        sysid, compid: this vehicle's ids.
        thrust_path: ``"wrench"`` (motor mixer) or ``"pwm"`` (RC pass-through).
        params: vehicle parameters for the mixer (default ``sim.preset``).
        mixer: motor mixer (default: derived from the allocation).
        pilot_gains: JS_GAIN_DEFAULT / JS_THR_GAIN for MANUAL_CONTROL.
        passthrough_channels: RC channel per servo/thruster on the pwm path (default 1..n).
        pilot_timeout_s: ArduSub FS_PILOT_TIMEOUT (3 s).
        pilot_failsafe_disarms: FS_PILOT_INPUT 2 (disarm, ArduSub's default) or 1 (neutral only).
        gcs_timeout_s: ArduSub FS_GCS_TIMEOUT (5 s); None: no GCS failsafe.
        depth_reading_hz: depth-sensor read rate (ArduSub: 10 Hz); None: every simulator sample.
        surface_pressure_hpa, depth: pressure model of the depth sensor.
        start_disarmed: disable the simulator's ESCs at start, as ArduSub boots disarmed.
        ekf: when EKF_STATUS_REPORT says the EKF started and converged (simulated time after
            the first sample; default: the firmware's, measured).
        clock: monotonic wall clock (heartbeats, failsafes).
    """

    def __init__(
        self,
        sim: Any,
        url: str,
        *,
        signing_key: bytes | None = None,
        gcs_sysid: int = DEFAULT_GCS_SYSID,
        sysid: int = 1,
        compid: int = A.MAV_COMP_ID_AUTOPILOT1,
        thrust_path: str = "wrench",
        params: VehicleParams | None = None,
        mixer: Mixer | None = None,
        pilot_gains: codec.PilotGains = codec.PilotGains(),
        passthrough_channels: Sequence[int] | None = None,
        pilot_timeout_s: float = 3.0,
        pilot_failsafe_disarms: bool = True,
        gcs_timeout_s: float | None = 5.0,
        depth_reading_hz: float | None = DEPTH_READING_HZ,
        surface_pressure_hpa: float = codec.STANDARD_ATMOSPHERE_HPA,
        depth: codec.DepthConfig = codec.DepthConfig(),
        start_disarmed: bool = True,
        ekf: EkfTimeline = EkfTimeline(),
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if thrust_path not in ("wrench", "pwm"):
            raise ValueError(f"thrust_path {thrust_path!r} not in ('wrench', 'pwm')")
        self.sim, self.thrust_path, self.gcs_sysid, self.sysid = sim, thrust_path, gcs_sysid, sysid
        self._n = int(sim.n_thrusters)
        if thrust_path == "wrench" and mixer is None:
            params = params or getattr(sim, "preset", None) or getattr(sim, "params", None)
            if params is None:
                raise ValueError("the wrench path needs params (allocation) or a mixer")
            mixer = mixer_from_allocation(params.allocation)
        if mixer is not None and mixer.n_motors != self._n:
            raise ValueError(f"mixer has {mixer.n_motors} motors, the vehicle {self._n} thrusters")
        self._mixer, self._gains = mixer, pilot_gains
        self._channels = tuple(passthrough_channels) if passthrough_channels else tuple(range(1, self._n + 1))
        self._pilot_timeout_s, self._surface_hpa, self._depth_cfg = pilot_timeout_s, surface_pressure_hpa, depth
        self._pilot_disarms, self._gcs_timeout_s = pilot_failsafe_disarms, gcs_timeout_s
        self._clock, self._ekf = clock, ekf
        self._state = threading.Lock()
        self._closed = False
        self._counts: dict[str, int] = {}
        self._rc: dict[int, int] = {}
        self._mode = codec.ARDUSUB_MODES["MANUAL"]
        self._streams = FaceStreams(depth_reading_hz)
        self._boot_s: float | None = None
        self._last_input_s = -math.inf
        self._last_gcs_s: float | None = None  # the GCS was never heard: no GCS failsafe yet
        self._failsafe = False
        self._servo = (codec.PWM_NEUTRAL_US,) * self._n
        self._cmd_seq = 0
        self._last_applied_s = -math.inf
        self._sample_sent_ns: int | None = None
        self._depth_seq = -1  # simulator seq of the newest depth message not yet answered
        self._last_sample: tuple[Telemetry, Any, int] | None = None
        self._latency_us: deque[float] = deque(maxlen=200_000)
        self._conn = MavConnection(url, sysid, compid, signing_key)  # shared by the receive and sim threads
        if start_disarmed:
            sim.set_armed(False)  # ArduSub boots disarmed
        sim.add_listener(self._on_sample)
        self._rx = ReceiveLoop(self._conn, self._dispatch, self._periodic, self._count, clock, "mavlink-face").start()

    # ---- public ---------------------------------------------------------------------------------
    @property
    def mode(self) -> int:
        """Current ArduSub custom_mode number."""
        return self._mode

    @property
    def servo_pwm(self) -> tuple[int, ...]:
        """Current servo outputs, us (one per thruster)."""
        return self._servo

    def stats(self) -> dict[str, float]:
        """Counters: malformed, bad_signature, ignored_not_gcs, pilot_inputs, pilot_failsafes, ..."""
        with self._state:
            out = {k: float(v) for k, v in self._counts.items()}
        out.update(self._conn.signing_counters())
        return out

    def latency_us(self) -> list[float]:
        """Sample-out -> next pilot-input-in times, us (one per depth sample answered)."""
        with self._state:
            return list(self._latency_us)

    def close(self) -> None:
        """Stop streaming and receiving; close the socket (idempotent)."""
        if self._closed:
            return
        self._closed = True
        remove = getattr(self.sim, "remove_listener", None)
        if remove is not None:
            try:
                remove(self._on_sample)
            except (KeyError, ValueError):
                pass
        self._rx.stop()
        self._conn.close()

    def __enter__(self) -> MavlinkFace:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- simulator thread: telemetry out ------------------------------------------------------
    def _on_sample(self, telemetry: Telemetry, truth: Any) -> None:
        if self._closed:
            return
        t_s = float(getattr(truth, "time_s", telemetry.depth_stamp_s))
        if self._boot_s is None:
            self._boot_s = t_s
        boot_ms = int(round((t_s - self._boot_s) * 1000.0))
        with self._state:
            self._last_sample = (telemetry, truth, boot_ms)
            due = self._streams.due(t_s)
            depth_m = self._streams.reading(telemetry, t_s)
            self._streams.accelerometer(truth, t_s, telemetry)
        if due:
            self._send_stream(due, telemetry, truth, boot_ms, depth_m)

    def _send_stream(self, msg_ids: Sequence[int], t: Telemetry, truth: Any, boot_ms: int, depth_m: float) -> None:
        """Send the messages of one sample in one datagram (one wake-up of the receiver).

        MAVLink over UDP allows several packets per datagram; depth goes last so
        the sample is complete when the ground station reads it.
        """
        mav = self._conn.mav
        force = self._streams.specific_force
        self._conn.send_batch(
            [
                stream_message(
                    mav,
                    SIM_STREAMS[m],
                    t,
                    truth,
                    boot_ms,
                    depth_m,
                    self._servo,
                    self._surface_hpa,
                    self._depth_cfg,
                    self._ekf,
                    force,
                )
                for m in msg_ids
            ]
        )
        if A.MAVLINK_MSG_ID_SCALED_PRESSURE2 in msg_ids:
            with self._state:
                self._sample_sent_ns = time.perf_counter_ns()
                self._depth_seq = t.seq

    # ---- receive thread (``ReceiveLoop``) --------------------------------------------------------
    def _dispatch(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self._count("bad_signature" if "signature" in str(getattr(msg, "reason", "")) else "malformed")
            return
        if kind == "HEARTBEAT" and msg.get_srcSystem() == self.gcs_sysid:
            self._gcs_heard()
        handler = self._handlers.get(kind)
        if handler is not None:
            handler(self, msg)

    def _gcs_heard(self) -> None:
        with self._state:
            self._last_gcs_s = self._clock()

    def _periodic(self, now: float) -> None:
        for msg_id in self._streams.wall_due(now):
            self._send_wall(msg_id)
        if bool(self.sim.armed) and not self._failsafe:
            if now - self._last_input_s > self._pilot_timeout_s:
                self._vehicle_failsafe("Lost manual control", "pilot_failsafes", self._pilot_disarms)
            elif (
                self._gcs_timeout_s is not None
                and self._last_gcs_s is not None
                and now - self._last_gcs_s > self._gcs_timeout_s
            ):
                self._vehicle_failsafe("GCS Failsafe", "gcs_failsafes", True)
        if now - self._last_applied_s >= REAPPLY_S and not getattr(self.sim, "lockstep", False):
            self._apply(now)  # keep the ESC timeout fed while holding (real time only)

    def _send_wall(self, msg_id: int) -> None:
        if msg_id == A.MAVLINK_MSG_ID_HEARTBEAT:
            armed = bool(self.sim.armed)
            base = A.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (A.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
            self._conn.send(
                "heartbeat",
                A.MAV_TYPE_SUBMARINE,
                A.MAV_AUTOPILOT_ARDUPILOTMEGA,
                base,
                self._mode,
                A.MAV_STATE_ACTIVE if armed else A.MAV_STATE_STANDBY,
            )
        else:
            sensors = (
                A.MAV_SYS_STATUS_SENSOR_3D_GYRO
                | A.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                | A.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            )
            errors = min(65535, self._counts.get("malformed", 0) + self._counts.get("bad_signature", 0))
            self._conn.send("sys_status", sensors, sensors, sensors, 100, 16000, -1, -1, 0, errors, 0, 0, 0, 0)

    # ---- commands ---------------------------------------------------------------------------------
    def _on_command_long(self, msg: Any) -> None:
        if msg.target_system not in (0, self.sysid):
            return
        cmd = int(msg.command)
        if cmd == A.MAV_CMD_COMPONENT_ARM_DISARM:
            result = self._arm(msg.param1 >= 0.5)
        elif cmd == A.MAV_CMD_DO_SET_MODE:
            ok = int(msg.param1) & A.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED and self._set_mode(int(msg.param2))
            result = A.MAV_RESULT_ACCEPTED if ok else A.MAV_RESULT_DENIED
        elif cmd == A.MAV_CMD_SET_MESSAGE_INTERVAL:
            with self._state:
                ok = self._streams.set_interval(int(msg.param1), float(msg.param2))
            result = A.MAV_RESULT_ACCEPTED if ok else A.MAV_RESULT_DENIED
            if ok and float(msg.param2) >= 0:
                self._send_now(int(msg.param1))
        elif cmd == A.MAV_CMD_REQUEST_MESSAGE and (int(msg.param1) in WALL_STREAMS or int(msg.param1) in SIM_STREAMS):
            self._send_now(int(msg.param1))
            result = A.MAV_RESULT_ACCEPTED
        else:
            result = A.MAV_RESULT_UNSUPPORTED
        self._count(f"command:{cmd}")
        self._conn.send("command_ack", cmd, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())

    def _send_now(self, msg_id: int) -> None:
        """Send one message at once with the newest sample (a simulator in lockstep waits for us)."""
        if msg_id in WALL_STREAMS:
            self._streams.send_wall_now(msg_id)
            return
        sample = self._last_sample
        if sample is not None and msg_id in SIM_STREAMS:
            t, truth, boot_ms = sample
            with self._state:
                depth_m = self._streams.reading(t, float(getattr(truth, "time_s", t.depth_stamp_s)))
            self._send_stream([msg_id], t, truth, boot_ms, depth_m)

    def _arm(self, armed: bool) -> int:
        self.sim.set_armed(armed)
        with self._state:
            self._last_input_s = self._clock()
            self._failsafe = False
        self._count("arm" if armed else "disarm")
        if not getattr(self.sim, "lockstep", False):  # in lockstep every command advances time
            self._apply(self._clock())
        self._streams.send_wall_now(A.MAVLINK_MSG_ID_HEARTBEAT)  # report the new state at once
        return A.MAV_RESULT_ACCEPTED

    def _set_mode(self, number: int) -> bool:
        if number not in codec.ARDUSUB_MODES.values():
            return False
        self._mode = number
        self._streams.send_wall_now(A.MAVLINK_MSG_ID_HEARTBEAT)
        if not getattr(self.sim, "lockstep", False):
            self._apply(self._clock())
        return True

    def _on_set_mode(self, msg: Any) -> None:
        if msg.target_system == self.sysid and msg.base_mode & A.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self._set_mode(int(msg.custom_mode))

    # ---- pilot input and outputs ---------------------------------------------------------------
    def _from_gcs(self, msg: Any, target: int) -> bool:
        if msg.get_srcSystem() != self.gcs_sysid:
            self._count("ignored_not_gcs")
            return False
        return target == self.sysid

    def _on_manual_control(self, msg: Any) -> None:
        if not self._from_gcs(msg, msg.target):
            return
        ext = int(getattr(msg, "enabled_extensions", 0))
        s = int(msg.s) if ext & 1 else 0
        t = int(msg.t) if ext & 2 else 0
        channels = codec.manual_control_to_rc(int(msg.x), int(msg.y), int(msg.z), int(msg.r), s, t, self._gains)
        self._pilot_input(channels)

    def _on_rc_override(self, msg: Any) -> None:
        if not self._from_gcs(msg, msg.target_system):
            return
        fields = [getattr(msg, f"chan{i}_raw", 0) for i in range(1, codec.RC_CHANNELS + 1)]
        updates = codec.rc_override_updates(fields)
        with self._state:
            for ch in [c for c, v in updates.items() if v is None]:
                self._rc.pop(ch, None)
        self._pilot_input({c: v for c, v in updates.items() if v is not None})

    def _pilot_input(self, channels: dict[int, int]) -> None:
        now_ns = self._rx.received_ns
        with self._state:
            self._rc.update(channels)
            self._last_input_s = self._last_gcs_s = self._clock()
            self._failsafe = False
            self._counts["pilot_inputs"] = self._counts.get("pilot_inputs", 0) + 1
            if self._sample_sent_ns is not None:
                self._latency_us.append((now_ns - self._sample_sent_ns) / 1e3)
                self._sample_sent_ns = None
            answered, self._depth_seq = self._depth_seq, -1
        self._apply(self._clock(), answered)

    def _vehicle_failsafe(self, text: str, counter: str, disarm: bool) -> None:
        """ArduSub's pilot-input / GCS failsafe: the text, RC 1-8 neutral, and (FS_* = 2) disarm."""
        with self._state:
            self._failsafe = True
            self._rc.update({ch: codec.PWM_NEUTRAL_US for ch in range(1, 9)})
            self._counts[counter] = self._counts.get(counter, 0) + 1
        self._conn.send("statustext", A.MAV_SEVERITY_CRITICAL, text.encode())
        if disarm:
            self.sim.set_armed(False)
            self._streams.send_wall_now(A.MAVLINK_MSG_ID_HEARTBEAT)
        if not getattr(self.sim, "lockstep", False):
            self._apply(self._clock())

    def _servo_outputs(self, armed: bool) -> tuple[int, ...]:
        with self._state:
            rc = dict(self._rc)
        if self.thrust_path == "pwm":
            return tuple(
                min(codec.PWM_MAX_US, max(codec.PWM_MIN_US, rc.get(ch, codec.PWM_NEUTRAL_US))) for ch in self._channels
            )
        if not armed or self._mode != codec.ARDUSUB_MODES["MANUAL"]:
            return (codec.PWM_NEUTRAL_US,) * self._n
        assert self._mixer is not None
        return tuple(codec.motor_pwm(o) for o in mix(self._mixer, codec.rc_to_axes(rc)))

    def _apply(self, now: float, telemetry_seq: int = -1) -> None:
        """Send the current servo outputs to the simulator.

        ``telemetry_seq`` is the sample a pilot input answers (so the simulator's
        latency statistics match it), -1 for re-applied or state-change outputs.
        """
        armed = bool(self.sim.armed)
        servo = self._servo_outputs(armed)
        self._servo = servo
        self._last_applied_s = now
        self._cmd_seq += 1
        commands = tuple(codec.command_from_pwm(p) for p in servo)
        self.sim.apply_command(ThrusterCommand(self._cmd_seq, commands, telemetry_seq, armed), "mavlink")

    def _count(self, key: str) -> None:
        with self._state:
            self._counts[key] = self._counts.get(key, 0) + 1

    def _params(self) -> dict[str, float]:
        """The parameters the face answers, as ArduSub 4.7 names them."""
        return {
            "BARO1_GND_PRESS": ENCLOSURE_HPA * 100.0,
            "BARO2_GND_PRESS": self._surface_hpa * 100.0,
            "MAV_GCS_SYSID": float(self.gcs_sysid),
            "JS_GAIN_DEFAULT": self._gains.gain,
            "JS_GAIN_MIN": min(0.25, self._gains.gain),
            "JS_GAIN_MAX": 1.0,
            "JS_THR_GAIN": self._gains.throttle_gain,
            "FS_PILOT_TIMEOUT": self._pilot_timeout_s,
            "FS_GCS_TIMEOUT": self._gcs_timeout_s if self._gcs_timeout_s is not None else 0.0,
            **self._frame_params(),
        }

    def _frame_params(self) -> dict[str, float]:
        """FRAME_CONFIG (1 for six thrusters, 2 for eight: ArduSub's BlueROV2 frames), SERVOn_FUNCTION
        Motor1..n and MOT_n_DIRECTION 1, as a stock vehicle with the preset's thruster count answers."""
        frame = {6: 1.0, 8: 2.0}.get(self._n)
        if frame is None:
            return {}
        servos = {f"SERVO{i}_FUNCTION": float(32 + i) for i in range(1, self._n + 1)}
        return {"FRAME_CONFIG": frame, **servos, **{f"MOT_{i}_DIRECTION": 1.0 for i in range(1, self._n + 1)}}

    def _on_param_request_read(self, msg: Any) -> None:
        if msg.target_system != self.sysid:
            return
        name = msg.param_id.decode() if isinstance(msg.param_id, bytes) else str(msg.param_id)
        name = name.rstrip("\x00")
        params = self._params()
        if name not in params:
            return  # ArduPilot stays silent about unknown parameters
        index = list(params).index(name)
        self._conn.send("param_value", name.encode(), params[name], A.MAV_PARAM_TYPE_REAL32, len(params), index)

    _handlers: dict[str, Callable[[MavlinkFace, Any], None]] = {
        "COMMAND_LONG": _on_command_long,
        "SET_MODE": _on_set_mode,
        "PARAM_REQUEST_READ": _on_param_request_read,
        "MANUAL_CONTROL": _on_manual_control,
        "RC_CHANNELS_OVERRIDE": _on_rc_override,
    }


def add_cli_arguments(ap: Any) -> None:
    """The ``--mavlink-*`` options of ``sim-vehicle`` (used with ``--mavlink URL``)."""
    ap.add_argument(
        "--mavlink-thrust-path",
        choices=("wrench", "pwm"),
        default="wrench",
        help="how pilot input drives the thrusters: ArduSub mixing of RC 1-6 (wrench, default) "
        "or RC pass-through per thruster (pwm)",
    )
    ap.add_argument(
        "--mavlink-gcs-sysid",
        type=int,
        default=DEFAULT_GCS_SYSID,
        help=f"only this system id may send pilot input, like ArduSub's MAV_GCS_SYSID (default {DEFAULT_GCS_SYSID})",
    )
    ap.add_argument(
        "--mavlink-signing-key",
        metavar="FILE",
        default=None,
        help="MAVLink 2 signing key file (or env RPD_MAVLINK_KEY): sign, accept only signed",
    )
    ap.add_argument(
        "--mavlink-pilot-gain",
        type=float,
        default=0.5,
        help="JS_GAIN_DEFAULT applied to MANUAL_CONTROL (default 0.5, as ArduSub)",
    )
    ap.add_argument(
        "--mavlink-pilot-timeout",
        type=float,
        default=3.0,
        help="pilot-input failsafe timeout, s (ArduSub FS_PILOT_TIMEOUT, default 3)",
    )


def face_from_args(sim: Any, url: str, args: Any) -> MavlinkFace:
    """A face configured from ``add_cli_arguments`` options.

    Raises:
        ValueError: bad options or an unreadable key (the message names the file, never the key).
    """
    from drivers.mavlink.signing import load_signing_key

    key = load_signing_key(getattr(args, "mavlink_signing_key", None))
    return MavlinkFace(
        sim,
        url,
        signing_key=key,
        gcs_sysid=getattr(args, "mavlink_gcs_sysid", DEFAULT_GCS_SYSID),
        thrust_path=getattr(args, "mavlink_thrust_path", "wrench"),
        pilot_gains=codec.PilotGains(gain=getattr(args, "mavlink_pilot_gain", 0.5)),
        pilot_timeout_s=getattr(args, "mavlink_pilot_timeout", 3.0),
    )
