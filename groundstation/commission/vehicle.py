"""The vehicle while ``commission`` flies it: link, e-stop, recording, changed parameters, and a safe end.

``VehicleSession`` owns, for the command's duration:

- the ``MavlinkLink`` (its ``.tlog`` in ``DIR/session.tlog``) and a recorder of
  every telemetry sample (``Row``: the link's sample hook, on its receive
  thread), with the current ``phase`` label, the open-loop command in force,
  the vehicle's EKF depth (GLOBAL_POSITION_INT) and, where the vehicle is a
  simulator (SITL: it has ``SIM_*`` parameters), its true depth (SIM_STATE);
- an operator port on zenoh (``--id``, ``--listen``): ``groundstation tui``
  attaches to it; its e-stop (``x``) stops the command at any time, in a
  closed-loop flight (the loop obeys it) and in an open-loop step
  (``poll_operator``);
- ``ParamGuard``: every parameter the command changes (MAV_GCS_SYSID,
  SIM_BUOYANCY) with its value before, written to ``DIR/restore.json`` at
  once (a run killed by SIGKILL is put right by the next one);
- the safe end (``close``): neutral, disarm, the vehicle's own stream rates
  back (MAV_CMD_SET_MESSAGE_INTERVAL 0), the changed parameters back, the
  flight mode back, whatever ended the command (an abort, Ctrl-C, SIGTERM).

``CommissionAbort`` is how any stage stops the command: it names why.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from drivers.ardusub.sitl import TrueDepth
from drivers.mavlink.link import MavlinkLink
from drivers.mavlink.signing import load_signing_key
from drivers.mavlink.streams import GCS_SYSID_PARAMS
from groundstation.core.params import VehicleParams
from groundstation.core.types import Telemetry, ThrusterCommand
from groundstation.runtime.loop import ControlLoop, LoopConfig

TRUTH_RATE_HZ = 50.0
"""SIM_STATE rate asked of a simulated vehicle (the truth scoring uses)."""


class CommissionAbort(RuntimeError):
    """The command stopped for a safety reason (the message says which)."""


@dataclass(frozen=True, slots=True)
class Row:
    """One telemetry sample as recorded (host time, the phase, what was commanded open-loop).

    Attributes:
        t_s: host monotonic time the sample arrived, s.
        phase: the stage's label at that moment.
        level: the open-loop throttle axis in force (NaN: the loop or neutral).
        ekf_depth_m: the vehicle's EKF depth (GLOBAL_POSITION_INT relative_alt), m.
        truth_m: the simulator's true depth (NaN on a vehicle), m.
        servo: the newest SERVO_OUTPUT_RAW, us (the thrust the ESCs were given).
    """

    t_s: float
    phase: str
    level: float
    telemetry: Telemetry
    ekf_depth_m: float
    truth_m: float
    servo: tuple[int, ...] = ()


class ParamGuard:
    """Parameters changed on the vehicle, with their values before (persisted in ``path``)."""

    def __init__(self, link: MavlinkLink, path: Path) -> None:
        self.link, self.path = link, path
        self.original: dict[str, float] = {}
        if path.is_file():  # a run that did not end cleanly: its values come first
            self.original = {str(k): float(v) for k, v in json.loads(path.read_text()).items()}

    def change(self, name: str, value: float) -> None:
        """Set ``name`` to ``value``, keeping the value before.

        Raises:
            CommissionAbort: the vehicle does not answer or does not take it.
        """
        if name not in self.original:
            before = self.link.read_param(name)
            if before is None:
                raise CommissionAbort(f"the vehicle does not answer for its parameter {name}")
            self.original[name] = before
            self._save()
        if not self.link.set_param(name, value):
            raise CommissionAbort(f"the vehicle did not take {name} = {value:g}")

    def restore(self) -> list[str]:
        """Put every changed parameter back (the GCS id last: after it the vehicle no longer obeys us).
        Returns what could not be restored (empty when all were)."""
        failed = []
        for name in sorted(self.original, key=lambda n: n in GCS_SYSID_PARAMS):
            if not self.link.set_param(name, self.original[name], timeout_s=3.0):
                failed.append(f"{name} = {self.original[name]:g}")
        if not failed:
            self.path.unlink(missing_ok=True)
        return failed

    def _save(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.path.write_text(json.dumps(self.original, indent=1))


class VehicleSession:
    """The vehicle for the command (see the module docstring).

    Args:
        url: pymavlink device (``udpin:0.0.0.0:14550``).
        params: the base preset's parameters (the link's thruster count, mixer, curve).
        out_dir: where ``session.tlog`` and ``restore.json`` go.
        rate_hz: control and telemetry rate.
        link_options: more ``MavlinkLink`` options (mixer, wrench mapping).
        signing_key_file: MAVLink signing key (or env ``RPD_MAVLINK_KEY``).
        operator: an ``OperatorPort`` (zenoh) for the TUI, or None.
        tlog_path: the commissioning flight's ``.tlog`` (default ``DIR/session.tlog``).
    """

    def __init__(
        self,
        url: str,
        params: VehicleParams,
        out_dir: Path,
        *,
        rate_hz: float = 100.0,
        link_options: Mapping[str, Any] | None = None,
        signing_key_file: str | None = None,
        operator: Any = None,
        tlog_path: Path | None = None,
    ) -> None:
        self.params, self.out_dir, self.rate_hz, self.link_url = params, out_dir, rate_hz, url
        self.signing_key = load_signing_key(signing_key_file)
        out_dir.mkdir(parents=True, exist_ok=True)
        self.link = MavlinkLink(
            url,
            params=params,
            rate_hz=rate_hz,
            signing_key=self.signing_key,
            tlog_path=tlog_path or out_dir / "session.tlog",
            auto_disarm_after_s=None,
            **dict(link_options or {}),
        )
        self.operator = operator
        self.guard = ParamGuard(self.link, out_dir / "restore.json")
        self.rows: list[Row] = []
        self.phase = ""
        self.level = math.nan
        self.truth: TrueDepth | None = None
        self._ekf_depth = math.nan
        self._abort: str | None = None
        self._failsafes_before = 0.0
        self._lock = threading.Lock()
        self._mode_at_start: int | None = None
        self.loop: ControlLoop | None = None
        self.link.add_listener("GLOBAL_POSITION_INT", self._on_global_position)
        self.link.set_sample_hook(self._on_sample)

    # ---- recording (receive thread) -------------------------------------------------------------
    def _on_global_position(self, msg: Any) -> None:
        self._ekf_depth = -float(msg.relative_alt) / 1000.0

    def _on_sim_state(self, msg: Any) -> None:
        if self.truth is not None:
            self.truth.update(float(msg.alt), float(msg.vd), float(msg.yaw), time.monotonic())

    def _on_sample(self, t: Telemetry) -> None:
        truth = self.truth.depth_m if self.truth is not None else math.nan
        self.rows.append(
            Row(time.monotonic(), self.phase, self.level, t, self._ekf_depth, truth, self.link.servo_pwm())
        )

    def true_depth(self, seq: int = -1) -> float:
        """The simulator's true depth now, m (NaN on a vehicle): the loop's ``truth_depth``."""
        return self.truth.depth_m if self.truth is not None else math.nan

    def enable_truth(self) -> None:
        """Ask a simulated vehicle for SIM_STATE and keep its true depth."""
        self.truth = TrueDepth()
        self.link.add_listener("SIM_STATE", self._on_sim_state)
        self.link.request_stream("SIM_STATE", TRUTH_RATE_HZ)

    def rows_in(self, phase: str) -> list[Row]:
        """The recorded samples of one phase."""
        return [r for r in list(self.rows) if r.phase == phase]

    # ---- aborts and the e-stop ------------------------------------------------------------------
    def abort(self, reason: str) -> None:
        """Ask the command to stop (a signal handler may call it): the current flight ends at once."""
        with self._lock:
            self._abort = self._abort or reason
        if self.loop is not None:
            self.loop.stop_requested.set()

    def check(self) -> None:
        """Raise ``CommissionAbort`` if an abort was asked or the vehicle failsafed since the last ``expect_armed``."""
        if self._abort is not None:
            raise CommissionAbort(self._abort)
        detail = self.link.stats().detail
        if detail.get("vehicle_failsafes", 0.0) > self._failsafes_before:
            reasons = [k.split(":", 1)[1] for k in detail if k.startswith("vehicle_failsafe:")]
            raise CommissionAbort(f"the vehicle's own failsafe: {', '.join(reasons) or 'it disarmed itself'}")

    def expect_armed(self) -> None:
        """From now on a vehicle failsafe (it disarming itself) aborts the command."""
        self._failsafes_before = self.link.stats().detail.get("vehicle_failsafes", 0.0)

    def poll_operator(self) -> None:
        """Answer the operator's requests while no loop runs: an e-stop stops the command, others wait."""
        if self.operator is None:
            return
        for req in self.operator.poll():
            if req.cmd == "estop":
                req.respond(True, "e-stop: commissioning stopped, thrust zero, disarming")
                self.abort("e-stop from the operator")
            elif req.cmd == "status":
                req.respond(True, "commissioning")
            else:
                req.respond(False, f"commissioning is flying an open-loop step ({self.phase}); only e-stop is obeyed")

    # ---- flying ---------------------------------------------------------------------------------
    def make_loop(self, make: Callable[..., Any], cfg: LoopConfig, recorder: Any = None) -> ControlLoop:
        """A control loop on the vehicle session's link, with the operator port and the truth."""
        truth = self.true_depth if self.truth is not None else None
        self.loop = ControlLoop(
            self.link, self.params, make, cfg, recorder=recorder, operator=self.operator, truth_depth=truth
        )
        return self.loop

    def arm(self, loop: ControlLoop, phase: str) -> None:
        """Arm ``loop`` (waits for usable telemetry).

        Raises:
            CommissionAbort: the vehicle refused.
        """
        self.check()
        self.phase = phase
        self.expect_armed()
        ok, reason = loop.arm_when_ready(15.0)
        if not ok:
            raise CommissionAbort(f"{phase}: the vehicle could not be armed: {reason}")

    def fly(
        self,
        loop: ControlLoop,
        duration_s: float,
        phase: str,
        chunk_s: float = 0.25,
        each: Callable[[], None] | None = None,
    ) -> None:
        """Run ``loop`` for ``duration_s`` more of loop time, checking for aborts every ``chunk_s``.

        Raises:
            CommissionAbort: an abort, the e-stop, a FAILSAFE (the loop left ARMED).
        """
        self.phase, self.level = phase, math.nan
        end = loop.t_s + duration_s
        while loop.t_s < end - 0.5 / loop.cfg.rate_hz:
            loop.run(min(end, loop.t_s + chunk_s))
            self.check()
            if loop.safety.state.value != "ARMED":
                raise CommissionAbort(f"{phase}: the loop left ARMED: {loop.safety.reason}")
            if each is not None:
                each()

    def raw(
        self,
        commands: Sequence[float],
        duration_s: float,
        phase: str,
        level: float,
        depth_range: tuple[float, float],
    ) -> bool:
        """Send the per-thruster ``commands`` for ``duration_s`` (open loop, armed), watching the envelope.

        Returns:
            False if the depth left ``depth_range`` (the step ended early), else True.

        Raises:
            CommissionAbort: an abort, the e-stop, or the vehicle failsafed.
        """
        self.phase, self.level = phase, level
        if not self.link.stats().detail.get("vehicle_armed"):
            self.expect_armed()
        period = 1.0 / self.rate_hz
        t_end = time.monotonic() + duration_s
        seq = 0
        try:
            while time.monotonic() < t_end:
                self.poll_operator()
                self.check()
                seq += 1
                self.link.send(ThrusterCommand(seq, tuple(commands), -1, True))
                t = self.link.latest()
                if t is not None and not depth_range[0] <= t.depth_m <= depth_range[1]:
                    return False
                time.sleep(period)
            return True
        finally:
            self.level = math.nan

    def neutral(self, duration_s: float, phase: str) -> None:
        """Neutral commands for ``duration_s`` (the pilot-input failsafe stays quiet)."""
        self.raw((0.0,) * self.params.n_thrusters, duration_s, phase, math.nan, (-math.inf, math.inf))

    def switch_vehicle(self, params: VehicleParams, link_options: Mapping[str, Any] | None, tlog_name: str) -> None:
        """Reopen the link for another preset of the same vehicle (the commissioned one): its thrusters
        and mixer; the changed parameters, the recording and the truth carry on."""
        url = self.link_url
        self.link.set_sample_hook(None)
        self.link.close()
        self.params = params
        self.link = MavlinkLink(
            url,
            params=params,
            rate_hz=self.rate_hz,
            signing_key=self.signing_key,
            tlog_path=self.out_dir / tlog_name,
            auto_disarm_after_s=None,
            **dict(link_options or {}),
        )
        self.guard.link = self.link
        self.link.add_listener("GLOBAL_POSITION_INT", self._on_global_position)
        if self.truth is not None:
            self.link.add_listener("SIM_STATE", self._on_sim_state)
            self.link.request_stream("SIM_STATE", TRUTH_RATE_HZ)
        self.link.set_sample_hook(self._on_sample)
        if not self.link.wait_connected(10.0):
            raise CommissionAbort("the vehicle did not answer on the reopened link")

    # ---- the end ---------------------------------------------------------------------------------
    def remember_mode(self) -> None:
        """Note the vehicle's flight mode, to put it back at the end."""
        mode = self.link.stats().detail.get("mode", -1.0)
        self._mode_at_start = int(mode) if mode >= 0 else None

    def close(self) -> list[str]:
        """Neutral, disarm, streams and parameters back, the mode back, close. Returns what could not be restored."""
        problems: list[str] = []
        link = self.link
        try:
            link.send(ThrusterCommand(0, (0.0,) * self.params.n_thrusters, -1, False))
            for _ in range(3):
                ok, reason = link.request_arm(False, 2.0)
                if ok or not link.connected:
                    break
            else:
                problems.append(f"disarm: {reason}")
            if self._mode_at_start is not None and link.stats().detail.get("mode") != float(self._mode_at_start):
                ok, reason = link.request_mode(self._mode_at_start, 2.0)
                if not ok:
                    problems.append(f"flight mode back to {self._mode_at_start}: {reason}")
            link.restore_streams()
            problems += [f"parameter {p}" for p in self.guard.restore()]
        finally:
            link.set_sample_hook(None)
            link.close()
        return problems
