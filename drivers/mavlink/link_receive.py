"""What the MAVLink link does with the vehicle's messages, on its receive thread (``ReceiveLoop``).

``VehicleMessages`` is the receive half of ``mavlink_link.MavlinkLink`` (a
mixin: the state it reads and writes is the link's, set up in its
``_init_state`` and guarded by its ``_cond``): the dispatch on message type
(heartbeat, the depth message, ATTITUDE, the EKF's navigation messages and
status, servo outputs, parameters, ACKs, STATUSTEXT failsafes) and the
periodic work between packets (our HEARTBEAT at 1 Hz, the telemetry request
when due, non-blocking arm/disarm, the optional EKF origin).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from drivers.mavlink import codec, streams
from drivers.mavlink.commands import CommandClient
from drivers.mavlink.connection import A, MavConnection
from drivers.mavlink.output import MANUAL_MODE, ArmPolicy, ThrustEncoder
from drivers.mavlink.telemetry import TelemetryAssembler, VehicleFlags
from groundstation.core.types import Telemetry

DEPTH_MESSAGES = ("SCALED_PRESSURE", "SCALED_PRESSURE2", "SCALED_PRESSURE3")
FAILSAFE_TEXTS = {"pilot_failsafe": ("lost manual control",), "gcs_failsafe": ("gcs failsafe",)}
"""STATUSTEXT words of ArduSub's pilot-input (``failsafe_pilot_input_check``) and GCS failsafes."""


class VehicleMessages:
    """The receive thread's handlers and periodic work of ``MavlinkLink`` (see the module docstring)."""

    _cond: threading.Condition
    _conn: MavConnection
    _commands: CommandClient
    _assembler: TelemetryAssembler
    _policy: ArmPolicy
    encoder: ThrustEncoder
    _clock: Callable[[], float]
    _target: tuple[int, int] | None
    _target_wanted: int | None
    _latest: Telemetry | None
    vehicle_params: dict[str, float]
    _watched_params: set[str]
    _listeners: dict[str, list[Callable[[Any], None]]]
    _extra_requests: dict[str, streams.StreamRequest]
    _streams_restored: bool

    # ---- receive thread (``ReceiveLoop``) -------------------------------------------------------
    def _dispatch(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            reason = str(getattr(msg, "reason", ""))
            self._reject("bad_signature" if "signature" in reason else "malformed")
            return
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if kind == "HEARTBEAT":
            self._on_heartbeat(msg, src)
            return
        if self._target is None or src[0] != self._target[0]:
            self._count("foreign")
            return
        self._track_seq(src, msg.get_seq())
        self._rates.note(kind, self._clock())
        if kind == self._depth_msg:
            self._on_pressure(msg)
            return
        handler = self._handlers.get(kind)
        if handler is not None:
            handler(self, msg)
        for listener in self._listeners.get(kind, ()):
            listener(msg)

    def _track_seq(self, src: tuple[int, int], seq: int) -> None:
        with self._cond:
            tracker = self._seqs.get(src, codec.SeqTracker())
            if tracker.restarted_by(seq):  # a sender starts at 0: probably rebooted, ask again
                self._counts["seq_resets"] = self._counts.get("seq_resets", 0) + 1
                self._request_due = True
                self._assembler.expect_new_boot()
                tracker = codec.SeqTracker(None, tracker.received, tracker.lost)
            self._seqs[src] = tracker.update(seq)

    def _on_heartbeat(self, msg: Any, src: tuple[int, int]) -> None:
        if msg.type != A.MAV_TYPE_SUBMARINE or msg.autopilot == A.MAV_AUTOPILOT_INVALID:
            self._count("heartbeat_not_submarine")
            return
        if self._target_wanted is not None and src[0] != self._target_wanted:
            self._count("foreign")
            return
        now = self._clock()
        with self._cond:
            if self._target is None:
                self._target = self._commands.target = src
            elif src[0] != self._target[0]:
                self._counts["foreign"] = self._counts.get("foreign", 0) + 1
                return
            if now - self._last_hb_s >= self._hb_timeout_s:
                self._request_due = True  # first contact or back after a gap (maybe rebooted)
                self._counts["contacts"] = self._counts.get("contacts", 0) + 1
                self._assembler.expect_new_boot()
            self._last_hb_s = now
            armed = bool(msg.base_mode & A.MAV_MODE_FLAG_SAFETY_ARMED)
            if self._armed and not armed and self._flag and not self._disarm_asked:
                self._latch_failsafe("the vehicle disarmed itself")
            self._armed = armed
            self._mode = int(msg.custom_mode)
            self._cond.notify_all()
        self._track_seq(src, msg.get_seq())

    def _on_pressure(self, msg: Any) -> None:
        now = self._clock()
        reboots = self._assembler.reboots
        with self._cond:
            flags = VehicleFlags(self._armed, self._vehicle_failsafe is not None)
        out = self._assembler.on_depth(int(msg.time_boot_ms), float(msg.press_abs), now, flags)
        self._after_boot_check(reboots)
        if isinstance(out, str):
            if out == "calibrating":
                self._count(out)
            else:
                self._reject(out)
            return
        with self._cond:
            self._latest = out
            self._received += 1
            self._arrivals.append(now)
            self._last_depth_rx_s = now
            self._cond.notify_all()
            hook = getattr(self, "_sample_hook", None)
        if hook is not None:  # a lockstep loop ticks on the sample, on this thread (``set_sample_hook``)
            hook(out)

    def _on_attitude(self, msg: Any) -> None:
        reboots = self._assembler.reboots
        values = (msg.roll, msg.pitch, msg.yaw, msg.rollspeed, msg.pitchspeed, msg.yawspeed)
        problem = self._assembler.on_attitude(int(msg.time_boot_ms), values, self._clock())
        self._after_boot_check(reboots)
        if problem is not None:
            self._reject(problem)

    def _on_local_position(self, msg: Any) -> None:
        reboots = self._assembler.reboots
        problem = self._assembler.on_local_position(int(msg.time_boot_ms), msg.x, msg.y, msg.z, msg.vz, self._clock())
        self._after_boot_check(reboots)
        if problem is not None:
            self._reject(problem)

    def _on_global_position(self, msg: Any) -> None:
        reboots = self._assembler.reboots
        problem = self._assembler.on_global_position(int(msg.time_boot_ms), int(msg.vz), self._clock())
        self._after_boot_check(reboots)
        if problem is not None:
            self._reject(problem)

    def _on_imu(self, msg: Any) -> None:
        reboots = self._assembler.reboots
        problem = self._assembler.on_imu(int(msg.time_usec), (msg.xacc, msg.yacc, msg.zacc), self._clock())
        self._after_boot_check(reboots)
        if problem is not None:
            self._reject(problem)

    def _on_vfr_hud(self, msg: Any) -> None:
        problem = self._assembler.on_vfr_hud(float(msg.climb), self._clock())
        if problem is not None:
            self._reject(problem)

    def _after_boot_check(self, reboots_before: int) -> None:
        if self._assembler.reboots != reboots_before:
            with self._cond:  # the vehicle's clock went back: it rebooted and forgot our requests
                self._counts["reboots"] = self._counts.get("reboots", 0) + 1
                self._request_due = True

    def _on_ack(self, msg: Any) -> None:
        if not self._commands.on_ack(msg):
            self._count("ack_for_others")  # e.g. MAVProxy's own commands, forwarded

    def _on_servo(self, msg: Any) -> None:
        self._servo_pwm = tuple(int(getattr(msg, f"servo{i}_raw", 0)) for i in range(1, 17))

    def _on_param(self, msg: Any) -> None:
        name = (msg.param_id.decode() if isinstance(msg.param_id, bytes) else str(msg.param_id)).rstrip("\x00")
        if name not in self._param_names and name not in self._watched_params:
            return
        value = float(msg.param_value)
        with self._cond:
            self.vehicle_params[name] = value
            params = dict(self.vehicle_params)
            self._cond.notify_all()
        if name == self._surface_param:
            ok = self._assembler.set_surface(value / 100.0, f"vehicle {self._surface_param}")
            self._count("surface_from_vehicle" if ok else "surface_param_ignored")
        elif name == streams.SPECIFIC_GRAVITY_PARAM and self._water_from_vehicle:
            ok = self._assembler.set_specific_gravity(value)
            self._count("water_from_vehicle" if ok else "water_param_ignored")
        elif name in streams.PILOT_GAIN_PARAMS and self._gains_from_vehicle:
            gains = streams.pilot_gains_from_params(params)
            if gains is not None and gains != self.encoder.gains:
                self.encoder.set_pilot_gains(gains)
                self._count("pilot_gains_from_vehicle")

    def _on_statustext(self, msg: Any) -> None:
        text = str(msg.text).lower()
        kind = next((k for k, words in FAILSAFE_TEXTS.items() if any(w in text for w in words)), None)
        if kind is not None:
            with self._cond:
                self._counts[kind] = self._counts.get(kind, 0) + 1
                if self._flag:
                    self._latch_failsafe(kind.replace("_", " "))

    def _latch_failsafe(self, reason: str) -> None:
        """Hold ``thrust_timeout`` in telemetry until the loop arms again (caller holds ``_cond``)."""
        if self._vehicle_failsafe is None:
            self._vehicle_failsafe = reason
            self._counts["vehicle_failsafes"] = self._counts.get("vehicle_failsafes", 0) + 1
            self._counts[f"vehicle_failsafe:{reason}"] = 1

    def _on_ekf_status(self, msg: Any) -> None:
        self._assembler.on_ekf_status(int(msg.flags))

    _handlers: dict[str, Callable[[VehicleMessages, Any], None]] = {
        "ATTITUDE": _on_attitude,
        "COMMAND_ACK": _on_ack,
        "SERVO_OUTPUT_RAW": _on_servo,
        "STATUSTEXT": _on_statustext,
        "PARAM_VALUE": _on_param,
        "LOCAL_POSITION_NED": _on_local_position,
        "GLOBAL_POSITION_INT": _on_global_position,
        "VFR_HUD": _on_vfr_hud,
        "EKF_STATUS_REPORT": _on_ekf_status,
        "HIGHRES_IMU": _on_imu,
    }

    # ---- periodic work (receive thread) ---------------------------------------------------------
    def _periodic(self, now: float) -> None:
        if now >= self._next_hb_s:
            self._next_hb_s = now + 1.0
            self._conn.send("heartbeat", A.MAV_TYPE_GCS, A.MAV_AUTOPILOT_INVALID, 0, 0, A.MAV_STATE_ACTIVE)
            self._conn.flush_tlog()
        if self._target is None:
            return
        connected = now - self._last_hb_s < self._hb_timeout_s
        if self._streams_restored:
            return  # the vehicle's own stream rates are back: ask nothing more (``restore_streams``)
        stalled = connected and now - max(self._last_depth_rx_s, self._last_request_s) > max(
            1.0, 20e-6 * self._period_us
        )
        if connected and (self._request_due or stalled) and now - self._last_request_s >= 0.5:
            if stalled and not self._request_due:
                self._count("stall_requests")  # depth stopped coming while heartbeats did (e.g. a quick reboot)
            self._request_telemetry(now)
        if connected:
            self._arm_step(now)
            self._origin_step(now)

    def _origin_step(self, now: float) -> None:
        """Give the EKF an origin once if asked and LOCAL_POSITION_NED has not come 2 s after a request."""
        if (
            self._origin is None
            or now - self._origin_sent_s < 5.0
            or now - self._last_request_s < 2.0
            or self._assembler.nav_source == "LOCAL_POSITION_NED"
        ):
            return
        assert self._target is not None
        lat, lon, alt = self._origin
        self._conn.send(
            "set_gps_global_origin",
            self._target[0],
            int(round(lat * 1e7)),
            int(round(lon * 1e7)),
            int(round(alt * 1e3)),
            int(time.time() * 1e6),
        )
        self._origin_sent_s = now
        self._count("ekf_origin_sent")

    def _request_telemetry(self, now: float) -> None:
        self._request_due, self._last_request_s = False, now
        self._count("telemetry_requests")
        assert self._target is not None
        for name in self._param_names:
            if name != self._surface_param or self._assembler.surface_hpa is None:
                self._conn.send("param_request_read", self._target[0], self._target[1], name.encode(), -1)
        for req in (*self._requests, *self._extra_requests.values()):
            msg_id = getattr(A, f"MAVLINK_MSG_ID_{req.name}")
            self._commands.send(A.MAV_CMD_SET_MESSAGE_INTERVAL, (float(msg_id), float(req.interval_us)))

    def _arm_step(self, now: float) -> None:
        """Non-blocking arm/disarm following the loop's armed flag (``ArmPolicy``)."""
        with self._cond:
            action = self._policy.action(self._armed, self._mode, now)
        if action == "mode":
            self._commands.send(A.MAV_CMD_DO_SET_MODE, (float(A.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(MANUAL_MODE)))
        elif action in ("arm", "disarm"):
            self._commands.send(A.MAV_CMD_COMPONENT_ARM_DISARM, (1.0 if action == "arm" else 0.0,))
        if action is not None:
            self._count(f"auto_{action}_requests")

    # ---- helpers -------------------------------------------------------------------------------
    def _count(self, key: str) -> None:
        with self._cond:
            self._counts[key] = self._counts.get(key, 0) + 1

    def _reject(self, reason: str) -> None:
        with self._cond:
            self._rejected += 1
            self._counts[f"reject:{reason}"] = self._counts.get(f"reject:{reason}", 0) + 1
