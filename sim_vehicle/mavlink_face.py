"""An ArduSub-like MAVLink face for the simulated vehicle (``sim-vehicle --mavlink URL``).

It speaks to a ground station the way ArduSub on a BlueROV2 does, so the
MAVLink link can be tested without hardware:

- HEARTBEAT at 1 Hz as MAV_TYPE_SUBMARINE / ArduPilot, with ArduSub's mode
  numbers in ``custom_mode`` and the armed flag; SYS_STATUS at 1 Hz.
- Streams nothing else until asked: MAV_CMD_SET_MESSAGE_INTERVAL turns on
  SCALED_PRESSURE2 (the depth sensor: absolute pressure from the simulated
  depth), SCALED_PRESSURE (the enclosure barometer), ATTITUDE, SCALED_IMU2
  and SERVO_OUTPUT_RAW, sent from the simulator's new samples at the
  requested intervals of simulated time (never faster than the samples).
- PARAM_REQUEST_READ of ``BARO2_GND_PRESS`` (the depth sensor's surface
  calibration, Pa), ``BARO1_GND_PRESS`` and ``SYSID_MYGCS``.
- MAV_CMD_COMPONENT_ARM_DISARM (arms the simulator's ESCs), mode changes
  (MAV_CMD_DO_SET_MODE and SET_MODE), COMMAND_ACK addressed to the sender.
- MANUAL_CONTROL and RC_CHANNELS_OVERRIDE only from the GCS system id
  (ArduSub's SYSID_MYGCS) and addressed to this vehicle. They set RC channel
  overrides as ArduSub does; in MANUAL mode and armed, the "wrench" thrust path
  mixes RC 1-6 through the motor mixer, the "pwm" path passes RC channels
  straight to the servos (SERVOn_FUNCTION = RCINn).
- Pilot-input failsafe: no pilot input for ``pilot_timeout_s`` while armed
  sets RC 1-8 to neutral (zero thrust) and sends "Lost manual control".
- With a signing key, unsigned or badly signed packets are dropped and counted;
  malformed bytes are counted.

Only MANUAL mode is emulated: in other modes the thrusters stay neutral.
"""

from __future__ import annotations

import math
import select
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

from drivers import mavlink_codec as codec
from drivers.ardusub_mixing import Mixer, mix, mixer_from_allocation
from drivers.mavlink_conn import A, MavConnection
from groundstation.core.params import VehicleParams
from groundstation.core.types import Telemetry, ThrusterCommand

DEFAULT_GCS_SYSID = 200
STREAMED = {
    A.MAVLINK_MSG_ID_SCALED_PRESSURE2: "depth", A.MAVLINK_MSG_ID_SCALED_PRESSURE: "baro",
    A.MAVLINK_MSG_ID_ATTITUDE: "attitude", A.MAVLINK_MSG_ID_SCALED_IMU2: "imu",
    A.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: "servo",
}
WALL_STREAMED = {A.MAVLINK_MSG_ID_HEARTBEAT: 1.0, A.MAVLINK_MSG_ID_SYS_STATUS: 1.0}
ENCLOSURE_HPA = 1000.0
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
            is obeyed (ArduSub's SYSID_MYGCS; ours defaults to 200).
        sysid, compid: this vehicle's ids.
        thrust_path: ``"wrench"`` (motor mixer) or ``"pwm"`` (RC pass-through).
        params: vehicle parameters for the mixer (default ``sim.preset``).
        mixer: motor mixer (default: derived from the allocation).
        pilot_gains: JS_GAIN_DEFAULT / JS_THR_GAIN for MANUAL_CONTROL.
        passthrough_channels: RC channel per servo/thruster on the pwm path (default 1..n).
        pilot_timeout_s: ArduSub FS_PILOT_TIMEOUT.
        surface_pressure_hpa, depth: pressure model of the depth sensor.
        start_disarmed: disable the simulator's ESCs at start, as ArduSub boots disarmed.
        clock: monotonic wall clock (heartbeats, failsafe).
    """

    def __init__(self, sim: Any, url: str, *, signing_key: bytes | None = None,
                 gcs_sysid: int = DEFAULT_GCS_SYSID, sysid: int = 1, compid: int = A.MAV_COMP_ID_AUTOPILOT1,
                 thrust_path: str = "wrench", params: VehicleParams | None = None, mixer: Mixer | None = None,
                 pilot_gains: codec.PilotGains = codec.PilotGains(),
                 passthrough_channels: Sequence[int] | None = None, pilot_timeout_s: float = 3.0,
                 surface_pressure_hpa: float = codec.STANDARD_ATMOSPHERE_HPA,
                 depth: codec.DepthConfig = codec.DepthConfig(), start_disarmed: bool = True,
                 clock: Callable[[], float] = time.monotonic) -> None:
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
        self._clock = clock
        self._state = threading.Lock()
        self._closed = False
        self._counts: dict[str, int] = {}
        self._rc: dict[int, int] = {}
        self._mode = codec.ARDUSUB_MODES["MANUAL"]
        self._intervals: dict[int, float] = {}  # streamed on simulator samples, s of sim time
        self._intervals_wall: dict[int, float] = {}  # HEARTBEAT, SYS_STATUS: s of wall time
        self._next_due: dict[int, float] = {}
        self._next_wall: dict[int, float] = {}
        self._boot_s: float | None = None
        self._last_input_s = -math.inf
        self._failsafe = False
        self._servo = (codec.PWM_NEUTRAL_US,) * self._n
        self._cmd_seq = 0
        self._last_applied_s = -math.inf
        self._sample_sent_ns: int | None = None
        self._depth_seq = -1  # simulator seq of the newest depth message not yet answered
        self._rx_ns = 0
        self._last_sample: tuple[Telemetry, int] | None = None
        self._latency_us: deque[float] = deque(maxlen=200_000)
        self._conn = MavConnection(url, sysid, compid, signing_key)  # shared by the receive and sim threads
        if start_disarmed:
            sim.set_armed(False)  # ArduSub boots disarmed
        sim.add_listener(self._on_sample)
        self._thread = threading.Thread(target=self._run, name="mavlink-face", daemon=True)
        self._thread.start()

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
        self._thread.join(timeout=2.0)
        self._conn.close()

    def __enter__(self) -> "MavlinkFace":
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
        self._last_sample = (telemetry, boot_ms)
        with self._state:
            due = [(m, iv) for m, iv in self._intervals.items()
                   if t_s + min(1e-3, iv / 4.0) >= self._next_due.get(m, -math.inf)]  # tolerate float drift
            for msg_id, iv in due:
                nxt = self._next_due.get(msg_id, t_s) + iv
                self._next_due[msg_id] = nxt if nxt > t_s else t_s + iv
        if not due:
            return
        due.sort(key=lambda item: item[0] == A.MAVLINK_MSG_ID_SCALED_PRESSURE2)  # depth last: it completes a sample
        self._send_stream([msg_id for msg_id, _ in due], telemetry, boot_ms)

    def _stream_message(self, msg_id: int, t: Telemetry, boot_ms: int) -> Any:
        """The pymavlink message of one streamed id for sample ``t``."""
        mav = self._conn.mav
        kind = STREAMED[msg_id]
        if kind == "depth":
            press = codec.pressure_from_depth(t.depth_m, self._surface_hpa, self._depth_cfg)
            return mav.scaled_pressure2_encode(boot_ms, press, press - self._surface_hpa, 1500)
        if kind == "baro":
            return mav.scaled_pressure_encode(boot_ms, ENCLOSURE_HPA, 0.0, 2500)
        if kind == "attitude":
            return mav.attitude_encode(boot_ms, t.roll_rad, t.pitch_rad, t.yaw_rad,
                                       t.roll_rate_rad_s, t.pitch_rate_rad_s, t.yaw_rate_rad_s)
        if kind == "imu":
            return mav.scaled_imu2_encode(boot_ms, *codec.imu_fields(t.roll_rad, t.pitch_rad, (
                t.roll_rate_rad_s, t.pitch_rate_rad_s, t.yaw_rate_rad_s)))
        servo = list(self._servo[:16]) + [0] * (16 - min(16, self._n))
        return mav.servo_output_raw_encode(boot_ms * 1000 % 2**32, 0, *servo)

    def _send_stream(self, msg_ids: Sequence[int], t: Telemetry, boot_ms: int) -> None:
        """Send the messages of one sample in one datagram (one wake-up of the receiver).

        MAVLink over UDP allows several packets per datagram; depth goes last so
        the sample is complete when the ground station reads it.
        """
        self._conn.send_batch([self._stream_message(msg_id, t, boot_ms) for msg_id in msg_ids])
        if A.MAVLINK_MSG_ID_SCALED_PRESSURE2 in msg_ids:
            with self._state:
                self._sample_sent_ns = time.perf_counter_ns()
                self._depth_seq = t.seq

    # ---- receive thread ------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._closed:
            try:
                readable, _, _ = select.select([self._conn.fd], [], [], 0.05)
            except (OSError, ValueError):
                time.sleep(0.05)
                continue
            if readable:
                self._drain()
            self._periodic(self._clock())

    def _drain(self) -> None:
        for _ in range(256):
            try:
                msg = self._conn.recv()
            except (OSError, ValueError) as err:
                self._count(f"recv_error:{type(err).__name__}")
                return
            if msg is None:
                return
            self._rx_ns = time.perf_counter_ns()
            self._dispatch(msg)

    def _dispatch(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self._count("bad_signature" if "signature" in str(getattr(msg, "reason", "")) else "malformed")
            return
        handler = self._handlers.get(kind)
        if handler is not None:
            handler(self, msg)

    def _periodic(self, now: float) -> None:
        for msg_id, default_s in WALL_STREAMED.items():
            if now >= self._next_wall.get(msg_id, -math.inf):
                self._next_wall[msg_id] = now + self._intervals_wall.get(msg_id, default_s)
                self._send_wall(msg_id)
        armed = bool(self.sim.armed)
        if armed and not self._failsafe and now - self._last_input_s > self._pilot_timeout_s:
            self._pilot_failsafe()
        if now - self._last_applied_s >= REAPPLY_S and not getattr(self.sim, "lockstep", False):
            self._apply(now)  # keep the ESC timeout fed while holding (real time only)

    def _send_wall(self, msg_id: int) -> None:
        if msg_id == A.MAVLINK_MSG_ID_HEARTBEAT:
            armed = bool(self.sim.armed)
            base = A.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (A.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
            self._conn.send("heartbeat", A.MAV_TYPE_SUBMARINE, A.MAV_AUTOPILOT_ARDUPILOTMEGA, base, self._mode,
                            A.MAV_STATE_ACTIVE if armed else A.MAV_STATE_STANDBY)
        else:
            sensors = A.MAV_SYS_STATUS_SENSOR_3D_GYRO | A.MAV_SYS_STATUS_SENSOR_3D_ACCEL | \
                A.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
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
            result = self._set_interval(int(msg.param1), float(msg.param2))
            if result == A.MAV_RESULT_ACCEPTED and float(msg.param2) >= 0:
                self._send_now(int(msg.param1))
        elif cmd == A.MAV_CMD_REQUEST_MESSAGE and (int(msg.param1) in WALL_STREAMED or int(msg.param1) in STREAMED):
            self._send_now(int(msg.param1))
            result = A.MAV_RESULT_ACCEPTED
        else:
            result = A.MAV_RESULT_UNSUPPORTED
        self._count(f"command:{cmd}")
        self._conn.send("command_ack", cmd, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent())

    def _send_now(self, msg_id: int) -> None:
        """Send one message at once with the newest sample (a simulator in lockstep waits for us)."""
        if msg_id in WALL_STREAMED:
            self._next_wall[msg_id] = -math.inf
            return
        sample = self._last_sample
        if sample is not None and msg_id in STREAMED:
            self._send_stream([msg_id], sample[0], sample[1])

    def _arm(self, armed: bool) -> int:
        self.sim.set_armed(armed)
        with self._state:
            self._last_input_s = self._clock()
            self._failsafe = False
        self._count("arm" if armed else "disarm")
        if not getattr(self.sim, "lockstep", False):  # in lockstep every command advances time
            self._apply(self._clock())
        self._next_wall[A.MAVLINK_MSG_ID_HEARTBEAT] = -math.inf  # report the new state at once
        return A.MAV_RESULT_ACCEPTED

    def _set_mode(self, number: int) -> bool:
        if number not in codec.ARDUSUB_MODES.values():
            return False
        self._mode = number
        self._next_wall[A.MAVLINK_MSG_ID_HEARTBEAT] = -math.inf
        if not getattr(self.sim, "lockstep", False):
            self._apply(self._clock())
        return True

    def _on_set_mode(self, msg: Any) -> None:
        if msg.target_system == self.sysid and msg.base_mode & A.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self._set_mode(int(msg.custom_mode))

    def _set_interval(self, msg_id: int, interval_us: float) -> int:
        if msg_id in WALL_STREAMED:
            self._intervals_wall[msg_id] = WALL_STREAMED[msg_id] if interval_us <= 0 else interval_us / 1e6
            return A.MAV_RESULT_ACCEPTED
        if msg_id not in STREAMED:
            return A.MAV_RESULT_DENIED
        with self._state:
            if interval_us < 0:
                self._intervals.pop(msg_id, None)
            else:
                self._intervals[msg_id] = 0.1 if interval_us == 0 else interval_us / 1e6
            self._next_due.pop(msg_id, None)
        return A.MAV_RESULT_ACCEPTED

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
        now_ns = self._rx_ns
        with self._state:
            self._rc.update(channels)
            self._last_input_s = self._clock()
            self._failsafe = False
            self._counts["pilot_inputs"] = self._counts.get("pilot_inputs", 0) + 1
            if self._sample_sent_ns is not None:
                self._latency_us.append((now_ns - self._sample_sent_ns) / 1e3)
                self._sample_sent_ns = None
            answered, self._depth_seq = self._depth_seq, -1
        self._apply(self._clock(), answered)

    def _pilot_failsafe(self) -> None:
        with self._state:
            self._failsafe = True
            self._rc.update({ch: codec.PWM_NEUTRAL_US for ch in range(1, 9)})
            self._counts["pilot_failsafes"] = self._counts.get("pilot_failsafes", 0) + 1
        self._conn.send("statustext", A.MAV_SEVERITY_CRITICAL, b"Lost manual control")
        if not getattr(self.sim, "lockstep", False):
            self._apply(self._clock())

    def _servo_outputs(self, armed: bool) -> tuple[int, ...]:
        with self._state:
            rc = dict(self._rc)
        if self.thrust_path == "pwm":
            return tuple(min(codec.PWM_MAX_US, max(codec.PWM_MIN_US, rc.get(ch, codec.PWM_NEUTRAL_US)))
                         for ch in self._channels)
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

    def _on_param_request_read(self, msg: Any) -> None:
        if msg.target_system != self.sysid:
            return
        name = msg.param_id.decode() if isinstance(msg.param_id, bytes) else str(msg.param_id)
        name = name.rstrip("\x00")
        params = {"BARO1_GND_PRESS": ENCLOSURE_HPA * 100.0, "BARO2_GND_PRESS": self._surface_hpa * 100.0,
                  "SYSID_MYGCS": float(self.gcs_sysid)}
        if name not in params:
            return  # ArduPilot stays silent about unknown parameters
        index = list(params).index(name)
        self._conn.send("param_value", name.encode(), params[name], A.MAV_PARAM_TYPE_REAL32, len(params), index)

    _handlers: dict[str, Callable[["MavlinkFace", Any], None]] = {
        "COMMAND_LONG": _on_command_long, "SET_MODE": _on_set_mode,
        "PARAM_REQUEST_READ": _on_param_request_read,
        "MANUAL_CONTROL": _on_manual_control, "RC_CHANNELS_OVERRIDE": _on_rc_override,
    }


def add_cli_arguments(ap: Any) -> None:
    """The ``--mavlink-*`` options of ``sim-vehicle`` (used with ``--mavlink URL``)."""
    ap.add_argument("--mavlink-thrust-path", choices=("wrench", "pwm"), default="wrench",
                    help="how pilot input drives the thrusters: ArduSub mixing of RC 1-6 (wrench, default) "
                         "or RC pass-through per thruster (pwm)")
    ap.add_argument("--mavlink-gcs-sysid", type=int, default=DEFAULT_GCS_SYSID,
                    help=f"only this system id may send pilot input, like ArduSub's SYSID_MYGCS "
                         f"(default {DEFAULT_GCS_SYSID})")
    ap.add_argument("--mavlink-signing-key", metavar="FILE", default=None,
                    help="MAVLink 2 signing key file (or env RPD_MAVLINK_KEY): sign, accept only signed")
    ap.add_argument("--mavlink-pilot-gain", type=float, default=0.5,
                    help="JS_GAIN_DEFAULT applied to MANUAL_CONTROL (default 0.5, as ArduSub)")
    ap.add_argument("--mavlink-pilot-timeout", type=float, default=3.0,
                    help="pilot-input failsafe timeout, s (ArduSub FS_PILOT_TIMEOUT, default 3)")


def face_from_args(sim: Any, url: str, args: Any) -> MavlinkFace:
    """A face configured from ``add_cli_arguments`` options.

    Raises:
        ValueError: bad options or an unreadable key (the message names the file, never the key).
    """
    from drivers.mavlink_signing import load_signing_key

    key = load_signing_key(getattr(args, "mavlink_signing_key", None))
    return MavlinkFace(sim, url, signing_key=key, gcs_sysid=getattr(args, "mavlink_gcs_sysid", DEFAULT_GCS_SYSID),
                       thrust_path=getattr(args, "mavlink_thrust_path", "wrench"),
                       pilot_gains=codec.PilotGains(gain=getattr(args, "mavlink_pilot_gain", 0.5)),
                       pilot_timeout_s=getattr(args, "mavlink_pilot_timeout", 3.0))
