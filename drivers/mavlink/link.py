"""The MAVLink vehicle link (ArduSub / BlueROV2) behind ``VehicleLink`` (docs/design.md §8).

MAVLink 2, ardupilotmega dialect, through pymavlink. One receive thread owns
the socket: it waits on it with ``select``, parses every message and
dispatches on its type (never ``recv_match``, which throws other types away),
and between packets does the periodic work: the ground station's HEARTBEAT at
1 Hz, the telemetry request (MAV_CMD_SET_MESSAGE_INTERVAL for the depth
message, ATTITUDE, SCALED_IMU2, SERVO_OUTPUT_RAW, SYS_STATUS), re-sent when
the vehicle reappears after a heartbeat gap, when its boot time jumps back
(a reboot) or when the depth stream stops while heartbeats continue; and
non-blocking arm/disarm for the loop's ``armed`` flag.

Telemetry: one sample per depth message (depth from pressure, see
``mavlink_codec``), carrying the newest ATTITUDE. Vehicle stamps are made
monotonic across reboots. ``send`` turns the loop's normalised per-thruster
commands into one pilot-input message (``mavlink_output.ThrustEncoder``): on
the "wrench" path, the MANUAL_CONTROL (or RC_CHANNELS_OVERRIDE) axes whose
ArduSub MANUAL-mode mix reproduces the commands; on the "pwm" path, one servo
PWM per thruster on RC pass-through channels. Only messages from the
vehicle's system id are used; COMMAND_ACKs are matched by command and by our
system id (``mavlink_commands``).

The traffic of both directions goes to a ``.tlog`` if asked (8-byte
big-endian microsecond UNIX time, then the raw packet), readable by
``mavutil.mavlink_connection(path)`` and ``mavlogdump.py``.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from drivers.ardusub.mixing import AxisForceMap, Mixer
from drivers.link import LinkError, arrival_rate_hz, wait_for_other_sample
from drivers.mavlink import codec, streams
from drivers.mavlink.commands import CommandClient
from drivers.mavlink.connection import A, MavConnection
from drivers.mavlink.link_receive import DEPTH_MESSAGES, VehicleMessages
from drivers.mavlink.output import MANUAL_MODE, ArmPolicy, ManualControl, PilotMessage, ThrustEncoder
from drivers.mavlink.receive_loop import ReceiveLoop
from drivers.mavlink.signing import SigningKeyError, load_signing_key
from drivers.mavlink.telemetry import TelemetryAssembler
from groundstation.core.imu import DOWN_CORRECTION_S
from groundstation.core.params import VehicleParams
from groundstation.core.types import LinkStats, Telemetry, ThrusterCommand

GCS_SYSTEM_ID = 200
"""Our default system id: not 255, which MAVProxy and QGroundControl use (set MAV_GCS_SYSID to it)."""
GCS_COMPONENT_ID = A.MAV_COMP_ID_MISSIONPLANNER


class MavlinkLink(VehicleMessages):
    """Ground-station side of a MAVLink link to an ArduSub vehicle (implements ``VehicleLink``).

    Args:
        url: ``udpin:HOST:PORT`` (listen; replies to the last sender),
            ``udpout:HOST:PORT``, ``tcp:HOST:PORT`` or ``serial:DEV[:BAUD]``.
        params: vehicle parameters (allocation and thruster curve; required by
            the wrench path, gives ``n_thrusters``).
        n_thrusters: thruster count when ``params`` is None (pwm path only).
        thrust_path, wrench_message, mixer, axis_maps, wrench_mapping,
            pwm_channels, thruster_directions: how commands become pilot input (``ThrustEncoder``).
        pilot_gains: the vehicle's joystick gain; None (default) reads it from the
            vehicle (JS_GAIN_DEFAULT/MIN/MAX, JS_THR_GAIN) and assumes ArduSub's
            default 0.5 until it answers.
        ekf_origin: (lat deg, lon deg, alt m): if the vehicle sends no LOCAL_POSITION_NED
            (its EKF has no origin, as on a BlueROV2 without GPS), send it as
            SET_GPS_GLOBAL_ORIGIN (every 5 s until LOCAL_POSITION_NED comes; ArduPilot
            ignores 0, 0). None (default): never; GLOBAL_POSITION_INT's vz (cm/s) is used.
        source_system, source_component: our MAVLink ids.
        target_system: accept only this vehicle system id (default: the first submarine heard).
        signing_key: 32-byte MAVLink 2 signing key, or None for no signing.
        allow_unsigned_ids: message ids accepted unsigned when signing (never with a bad signature).
        tlog_path: write all traffic to this .tlog.
        depth_message: SCALED_PRESSURE2 (ArduSub's Bar30) or SCALED_PRESSURE/3.
        depth, surface_pressure_hpa, surface_samples: depth from pressure
            (``TelemetryAssembler``). ``depth`` None (default): the limits of
            ``DepthConfig()`` and the vehicle's own water (its BARO_SPEC_GRAV, read at
            connection; fresh water until it answers), so that our depth is the
            vehicle's. ``surface_pressure_hpa`` None asks the vehicle for its own surface
            calibration (``BARO2_GND_PRESS`` for SCALED_PRESSURE2) and, if it does
            not answer within 1 s, averages the first readings (the vehicle must
            then be at the surface).
        rate_hz: telemetry rate to request (the control rate).
        heartbeat_timeout_s: no vehicle heartbeat for this long = disconnected.
        auto_arm, auto_disarm_after_s: follow the commands' ``armed`` flag (``ArmPolicy``).
        down_correction_s: how slowly the vehicle's ATTITUDE is pulled towards the accelerometer's
            down for the vertical acceleration, s (``TelemetryAssembler``; 0: ATTITUDE alone).
        clock: monotonic time source.
    """

    def __init__(
        self,
        url: str,
        *,
        params: VehicleParams | None = None,
        n_thrusters: int | None = None,
        thrust_path: str = "wrench",
        wrench_message: str = "manual_control",
        mixer: Mixer | None = None,
        axis_maps: Sequence[AxisForceMap] | None = None,
        wrench_mapping: str = "mixer",
        pilot_gains: codec.PilotGains | None = None,
        pwm_channels: Sequence[int] | None = None,
        thruster_directions: Sequence[float] | None = None,
        source_system: int = GCS_SYSTEM_ID,
        source_component: int = GCS_COMPONENT_ID,
        target_system: int | None = None,
        signing_key: bytes | None = None,
        allow_unsigned_ids: Sequence[int] = (),
        tlog_path: str | Path | None = None,
        depth_message: str = "SCALED_PRESSURE2",
        depth: codec.DepthConfig | None = None,
        surface_pressure_hpa: float | None = None,
        surface_samples: int = 10,
        rate_hz: float = 50.0,
        heartbeat_timeout_s: float = 3.0,
        auto_arm: bool = True,
        auto_disarm_after_s: float | None = 1.0,
        ekf_origin: tuple[float, float, float] | None = None,
        down_correction_s: float = DOWN_CORRECTION_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if depth_message not in DEPTH_MESSAGES:
            raise ValueError(f"depth_message {depth_message!r} not in {DEPTH_MESSAGES}")
        if not 0.1 <= rate_hz <= 1000.0:
            raise ValueError(f"rate_hz {rate_hz} outside [0.1, 1000]")
        n = params.n_thrusters if params is not None else n_thrusters
        if n is None or not 1 <= n <= 16:
            raise ValueError(f"n_thrusters must be 1..16 (or give params), got {n!r}")
        self._n, self._clock = int(n), clock
        self.encoder = ThrustEncoder(
            self._n,
            thrust_path,
            params,
            wrench_message=wrench_message,
            mixer=mixer,
            axis_maps=axis_maps,
            wrench_mapping=wrench_mapping,
            pilot_gains=pilot_gains or codec.PilotGains(),
            pwm_channels=pwm_channels,
            directions=thruster_directions,
        )
        self._policy = ArmPolicy(auto_arm, auto_disarm_after_s)
        self._depth_msg = depth_message
        self._period_us = int(round(1e6 / rate_hz))
        self._gains_from_vehicle = pilot_gains is None
        self._water_from_vehicle = depth is None
        self._origin = ekf_origin
        self._requests = streams.stream_requests(depth_message, rate_hz)
        self._hb_timeout_s = heartbeat_timeout_s
        self._target_wanted = target_system
        self._assembler = TelemetryAssembler(
            depth or codec.DepthConfig(),
            surface_pressure_hpa,
            surface_samples,
            await_surface_s=1.0,
            down_correction_s=down_correction_s,
        )
        self._surface_param = f"BARO{DEPTH_MESSAGES.index(depth_message) + 1}_GND_PRESS"
        self._param_names = streams.params_to_read(self._surface_param)
        self._init_state()
        self._conn = MavConnection(url, source_system, source_component, signing_key, allow_unsigned_ids, tlog_path)
        self._commands = CommandClient(self._conn, source_system, clock)
        self._rx = ReceiveLoop(self._conn, self._dispatch, self._periodic, self._count, clock, "mavlink-rx").start()

    def _init_state(self) -> None:
        self._cond = threading.Condition()  # guards everything below; notified on new samples and heartbeats
        self._closed = False
        self._latest: Telemetry | None = None
        self._arrivals: deque[float] = deque(maxlen=64)
        self._counts: dict[str, int] = {}
        self._target: tuple[int, int] | None = None
        self._last_hb_s = -math.inf
        self._armed, self._mode = False, -1
        self._seqs: dict[tuple[int, int], codec.SeqTracker] = {}
        self._last_depth_rx_s = -math.inf
        self._request_due, self._last_request_s = True, -math.inf
        self._next_hb_s = -math.inf
        self._vehicle_failsafe: str | None = None  # latched: the vehicle stopped obeying us on its own
        self._flag = False  # the armed flag of the loop's last command
        self._disarm_asked = False
        self._servo_pwm: tuple[int, ...] = ()
        self._rates = streams.RateMeter(r.name for r in self._requests)
        self.vehicle_params: dict[str, float] = {}
        self._watched_params: set[str] = set()
        self._listeners: dict[str, list[Callable[[Any], None]]] = {}
        self._extra_requests: dict[str, streams.StreamRequest] = {}
        self._streams_restored = False
        self._origin_sent_s = -math.inf
        self._received = self._rejected = self._sent = 0

    # ---- VehicleLink -----------------------------------------------------------------------------
    @property
    def n_thrusters(self) -> int | None:
        """Thruster count of the configured vehicle (MAVLink does not report it)."""
        return self._n

    @property
    def connected(self) -> bool:
        """A vehicle heartbeat arrived within ``heartbeat_timeout_s``."""
        return self._target is not None and self._clock() - self._last_hb_s < self._hb_timeout_s

    def latest(self) -> Telemetry | None:
        """Newest accepted sample, or None before the first one. Never blocks."""
        return self._latest

    @property
    def vehicle_not_ready(self) -> str | None:
        """What the vehicle itself is not ready with for a dive (one line), or None (cheap: an arm
        request waiting for readiness asks every tick): its EKF's vertical velocity while the
        vehicle's EKF_STATUS_REPORT says it is not valid (the speeds are withheld meanwhile), and
        that speed in the telemetry once it says it is."""
        ekf = self._assembler.ekf_vz_valid
        if ekf is False:
            return "the vehicle's EKF (its vertical velocity is not valid yet)"
        latest = self._latest
        if ekf and latest is not None and not math.isfinite(latest.vehicle_depth_rate_m_s):
            return "the vehicle's vertical speed (its EKF says valid; none received yet)"
        return None

    def wait_newer(self, seq: int, timeout_s: float) -> Telemetry | None:
        """Block until a sample with a seq other than ``seq`` arrives, or ``timeout_s`` passes."""
        return wait_for_other_sample(self._cond, self.latest, seq, timeout_s, self._clock, lambda: self._closed)

    def set_sample_hook(self, hook: Any) -> None:
        """Call ``hook(sample)`` on the receiving thread after each accepted sample (None: stop); as
        ``ZenohLink.set_sample_hook``: a lockstep loop ticks on the sample (``runtime.running.OnSample``)."""
        with self._cond:
            self._sample_hook = hook

    @property
    def tlog(self) -> Any:
        """The ``.tlog`` writer of this link (``mavlink_tlog.TlogWriter``), or None."""
        return self._conn.tlog

    def send(self, command: ThrusterCommand) -> None:
        """Send the thruster commands on the configured thrust path (a UDP write; never waits).

        Raises:
            ValueError: if the command count differs from ``n_thrusters`` or is non-finite.
        """
        msg = self.encoder.encode(command.commands, command.armed)
        with self._cond:
            if command.armed and not self._flag:  # a new engagement: forget the last vehicle failsafe
                self._vehicle_failsafe, self._disarm_asked = None, False
            self._flag = command.armed
            self._policy.on_command(command.armed, self._clock())
        self._send_pilot(msg)

    def send_sticks(self, x: int = 0, y: int = 0, z: int = 500, r: int = 0) -> None:
        """One MANUAL_CONTROL as a pilot's joystick gives it (x, y, r in -1000..1000, z 0..1000 with 500
        neutral), for ArduSub's own modes (ALT_HOLD); the loop's arming policy is not involved."""

        def clip(v: float, lo: int, hi: int) -> int:
            return int(min(hi, max(lo, round(v))))

        self._send_pilot(
            ManualControl(clip(x, -1000, 1000), clip(y, -1000, 1000), clip(z, 0, 1000), clip(r, -1000, 1000), 0, 0)
        )

    def _send_pilot(self, msg: PilotMessage) -> None:
        target = self._target or (1, 1)
        if isinstance(msg, ManualControl):
            self._conn.send("manual_control", target[0], msg.x, msg.y, msg.z, msg.r, 0, 0, 0b11, msg.s, msg.t)
        else:
            self._conn.send("rc_channels_override", target[0], target[1], *msg.fields())
        with self._cond:
            self._sent += 1

    def request_arm(self, armed: bool, timeout_s: float = 2.0, keep_mode: bool = False) -> tuple[bool, str]:
        """Arm (after switching to MANUAL, unless ``keep_mode``: e.g. armed in ALT_HOLD as a pilot does)
        or disarm, waiting for the COMMAND_ACK."""
        if not self.connected:
            return False, "no vehicle heartbeat"
        deadline = self._clock() + timeout_s
        if armed and self._mode != MANUAL_MODE and not keep_mode:
            ok, reason = self.request_mode("MANUAL", timeout_s / 2.0)
            if not ok:
                return False, f"cannot enter MANUAL: {reason}"
        with self._cond:
            self._disarm_asked = not armed
        ok, reason = self._commands.call(
            A.MAV_CMD_COMPONENT_ARM_DISARM, (1.0 if armed else 0.0,), max(0.05, deadline - self._clock())
        )
        if ok:
            with self._cond:
                self._armed = armed
        return ok, reason

    def request_mode(self, mode: str | int, timeout_s: float = 2.0) -> tuple[bool, str]:
        """Switch the ArduSub flight mode (name or custom_mode number), waiting for the ACK."""
        number = codec.ARDUSUB_MODES.get(str(mode).upper(), mode)
        if not isinstance(number, int) or number not in codec.ARDUSUB_MODES.values():
            return False, f"unknown ArduSub mode {mode!r}"
        ok, reason = self._commands.call(
            A.MAV_CMD_DO_SET_MODE, (float(A.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(number)), timeout_s
        )
        if ok:
            with self._cond:
                self._mode = number
        return ok, reason

    # ---- the vehicle's parameters and streams (commissioning, checks) ------------------------------
    def read_param(self, name: str, timeout_s: float = 3.0) -> float | None:
        """A vehicle parameter's value (PARAM_REQUEST_READ, asked again every 0.5 s), None if unanswered."""
        with self._cond:
            self._watched_params.add(name)
            self.vehicle_params.pop(name, None)
        deadline = self._clock() + timeout_s
        while True:
            target = self._target or (1, 1)
            self._conn.send("param_request_read", target[0], target[1], name.encode(), -1)
            with self._cond:
                self._cond.wait_for(
                    lambda: name in self.vehicle_params or self._closed,
                    max(0.0, min(0.5, deadline - self._clock())),
                )
                if name in self.vehicle_params:
                    return self.vehicle_params[name]
            if self._clock() >= deadline or self._closed:
                return None

    def read_params(self, names: Sequence[str], timeout_s: float = 3.0) -> dict[str, float]:
        """Several parameters at once (all asked together, the missing ones again every 0.5 s); the ones the
        vehicle answered within ``timeout_s`` (ArduPilot stays silent about a parameter it does not have)."""
        with self._cond:
            self._watched_params.update(names)
            for name in names:
                self.vehicle_params.pop(name, None)
        deadline = self._clock() + timeout_s
        while True:
            with self._cond:
                missing = [n for n in names if n not in self.vehicle_params]
            if not missing or self._clock() >= deadline or self._closed:
                break
            target = self._target or (1, 1)
            for name in missing:
                self._conn.send("param_request_read", target[0], target[1], name.encode(), -1)
            with self._cond:
                self._cond.wait_for(
                    lambda: all(n in self.vehicle_params for n in names) or self._closed,
                    max(0.0, min(0.5, deadline - self._clock())),
                )
        with self._cond:
            return {n: self.vehicle_params[n] for n in names if n in self.vehicle_params}

    def set_param(self, name: str, value: float, timeout_s: float = 3.0) -> bool:
        """PARAM_SET until the vehicle reports ``value`` back (every 0.5 s); True once it does."""
        with self._cond:
            self._watched_params.add(name)
        deadline = self._clock() + timeout_s
        while True:
            with self._cond:
                self.vehicle_params.pop(name, None)
            target = self._target or (1, 1)
            self._conn.send("param_set", target[0], target[1], name.encode(), float(value), A.MAV_PARAM_TYPE_REAL32)
            with self._cond:
                self._cond.wait_for(
                    lambda: name in self.vehicle_params or self._closed,
                    max(0.0, min(0.5, deadline - self._clock())),
                )
                got = self.vehicle_params.get(name)
            if got is not None and math.isclose(got, value, rel_tol=1e-6, abs_tol=1e-6):
                return True
            if self._clock() >= deadline or self._closed:
                return False

    def add_listener(self, message: str, callback: Callable[[Any], None]) -> None:
        """Call ``callback(msg)`` on the receive thread for every ``message`` from the vehicle (keep it short)."""
        with self._cond:
            self._listeners.setdefault(message, []).append(callback)

    def request_stream(self, message: str, rate_hz: float) -> None:
        """Ask the vehicle for one more message at ``rate_hz`` (again with the link's own requests)."""
        request = streams.StreamRequest(message, int(round(1e6 / rate_hz)))
        with self._cond:
            self._extra_requests[message] = request
            self._rates.add(message)
        msg_id = getattr(A, f"MAVLINK_MSG_ID_{message}")
        self._commands.send(A.MAV_CMD_SET_MESSAGE_INTERVAL, (float(msg_id), float(request.interval_us)))

    def requested_streams(self) -> tuple[str, ...]:
        """Every message whose interval this link set on the vehicle."""
        with self._cond:
            return tuple(r.name for r in self._requests) + tuple(self._extra_requests)

    def restore_streams(self) -> None:
        """Give the vehicle back its own stream rates (MAV_CMD_SET_MESSAGE_INTERVAL 0: its default) and stop
        asking; the link then sees only what the vehicle streams by default."""
        with self._cond:
            self._streams_restored = True
        for name in self.requested_streams():
            msg_id = getattr(A, f"MAVLINK_MSG_ID_{name}")
            self._commands.send(A.MAV_CMD_SET_MESSAGE_INTERVAL, (float(msg_id), 0.0))

    def setup_vehicle_signing(self, key: bytes) -> None:
        """Store a MAVLink 2 signing key on the vehicle (SETUP_SIGNING; an all-zero key removes it).

        Send it over a trusted link only: the key travels in clear; the vehicle must be
        disarmed. ArduPilot saves it and signs from then on; it refuses unsigned packets on every port except its
        first (SERIAL0, "assumed to be USB": ``accept_unsigned_callback``).
        """
        if len(key) != 32 or self._target is None:
            raise LinkError("setup_vehicle_signing: need a 32-byte key and a vehicle heartbeat first")
        if self._armed:
            raise LinkError("setup_vehicle_signing: disarm first (ArduPilot ignores SETUP_SIGNING while armed)")
        stamp = int((time.time() - 1420070400) * 1e5)  # 10 us units since 2015-01-01, as MAVLink signs
        self._conn.send("setup_signing", self._target[0], self._target[1], list(key), stamp)
        self._count("setup_signing_sent")

    def stats(self) -> LinkStats:
        """Heartbeat liveness, sample rate and age, counters and per-reason detail."""
        now = self._clock()
        with self._cond:
            latest = self._latest
            rate = arrival_rate_hz(self._arrivals, now)
            dropped = sum(t.lost for t in self._seqs.values())
            detail = {k: float(v) for k, v in self._counts.items()}
            detail.update(axis_clamped=float(self.encoder.clamped), auto_arm_failed=float(self._policy.failed_arms))
            surface = self._assembler.surface_hpa
            detail.update(
                vehicle_armed=float(self._armed),
                mode=float(self._mode),
                surface_pressure_hpa=surface if surface is not None else math.nan,
                surface_pressure_assumed=float(self._assembler.surface_assumed),
                water_density_kg_m3=self._assembler.cfg.water_density_kg_m3,
            )
            detail["surface_source:" + (self._assembler.surface_source or "pending")] = 1.0
            detail.update({f"rate_hz:{k}": v for k, v in self._rates.rates_hz(now).items()})
            detail.update(
                {f"requested_hz:{r.name}": r.rate_hz for r in (*self._requests, *self._extra_requests.values())}
            )
            detail.update({f"param:{k}": v for k, v in self.vehicle_params.items()})
            detail.update(
                depth_readings=float(self._assembler.depth_readings),
                pilot_gain=self.encoder.gains.gain,
                pilot_throttle_gain=self.encoder.gains.throttle_gain,
            )
            ekf = self._assembler.ekf_vz_valid
            detail["ekf_vz_valid"] = math.nan if ekf is None else float(ekf)
            if self._assembler.nav_source:
                detail["nav_source:" + self._assembler.nav_source] = 1.0
            connected = self.connected
            stats = LinkStats(
                connected=connected,
                rate_hz=rate,
                sample_age_s=now - latest.received_s if latest is not None else math.inf,
                received=self._received,
                rejected=self._rejected,
                dropped=dropped,
                sent=self._sent,
                detail=detail,
            )
        stats.detail.update(self._conn.signing_counters())
        return stats

    def wait_connected(self, timeout_s: float) -> bool:
        """Wait for the vehicle's heartbeat; True if it came within ``timeout_s``."""
        deadline = self._clock() + timeout_s
        with self._cond:
            while not self.connected:
                remaining = deadline - self._clock()
                if remaining <= 0 or self._closed:
                    return False
                self._cond.wait(min(remaining, 0.1))
            return True

    def servo_pwm(self) -> tuple[int, ...]:
        """The vehicle's newest SERVO_OUTPUT_RAW (servo 1..16 PWM, us), empty before one arrives."""
        return self._servo_pwm

    def close(self) -> None:
        """Neutral command, disarm request (best effort), stop the thread, close socket and tlog."""
        if self._closed:
            return
        try:
            if self._target is not None:
                self._send_pilot(self.encoder.neutral())
                if self._armed:
                    self._commands.send(A.MAV_CMD_COMPONENT_ARM_DISARM, (0.0,))
        except (OSError, ValueError):
            pass
        with self._cond:
            self._closed = True
            self._cond.notify_all()
        self._commands.close()
        self._rx.stop()
        self._conn.close()

    def __enter__(self) -> MavlinkLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_mavlink_link(
    url: str,
    *,
    params: VehicleParams,
    thrust_path: str = "wrench",
    signing_key_file: str | Path | None = None,
    tlog_path: str | Path | None = None,
    rate_hz: float = 50.0,
    **options: Any,
) -> MavlinkLink:
    """Build the link from CLI-style options; the key comes from the file or ``RPD_MAVLINK_KEY``.

    Raises:
        LinkError: bad URL, unreadable key, unusable options.
    """
    try:
        key = load_signing_key(signing_key_file)
        return MavlinkLink(
            url,
            params=params,
            thrust_path=thrust_path,
            signing_key=key,
            tlog_path=tlog_path,
            rate_hz=rate_hz,
            **options,
        )
    except (SigningKeyError, ValueError) as err:
        raise LinkError(f"mavlink link: {err}") from None
