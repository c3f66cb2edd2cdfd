"""The real ArduSub firmware as SITL (its ``run-sitl`` script): process and admin port.

``SitlProcess`` starts ``run-sitl PORT INSTANCE [EXTRA.parm]`` (the firmware
sends MAVLink 2 to udp 127.0.0.1:PORT; the ground station listens there), with
the parameters given written to an EXTRA.parm file of its own (e.g.
``{"MAV_GCS_SYSID": 200}``); its output goes to a log file, never to a pipe
that could fill. ``stop`` is SIGTERM then SIGKILL; ``restart`` keeps port,
instance and parameters (the firmware wipes its stored parameters at every start).

``SitlAdmin`` is a second MAVLink connection, on SITL's TCP port
``5762 + 10 * INSTANCE``, with a system id the firmware does not obey as a
pilot (``ADMIN_SYSID``): it sets and reads parameters (``SIM_BUOYANCY`` steps
while the ground station flies), switches modes, and streams SITL's
``SIM_STATE`` (the simulator's true position) for scoring: its altitude
comes in whole centimetres, so the true depth is its vertical speed (exact)
integrated and pulled to that altitude over ``TRUTH_BLEND_S``. It never sends
heartbeats, so it cannot keep the GCS failsafe quiet.

``find_run_sitl`` finds the script from ``RPD_ARDUSUB_RUN_SITL`` (the test suite sets it where the
firmware is installed beside the checkout).

Frames: ``run-sitl`` flies SIM_Submarine's ``vectored`` model (the BlueROV2,
six thrusters). ``SitlProcess(model="vectored_6dof")`` (the BlueROV2 Heavy,
eight thrusters; ``FRAME_CONFIG 2`` and ``SERVO1..8_FUNCTION`` Motor1..8 are
added to its parameters: the stock files put the camera mount on SERVO8) starts the
``ardusub`` binary beside the script the same way ``run-sitl`` does, with
that ``--model``: a fresh working folder, the stock parameter files, then
ours. ``MODELS`` maps each model to its ArduSub frame and thruster count.
"""

from __future__ import annotations

import math
import os
import random
import signal
import socket
import subprocess
import tempfile
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TextIO

from drivers.mavlink.connection import A, MavConnection
from drivers.mavlink.receive_loop import ReceiveLoop

ADMIN_SYSID = 250
"""The admin connection's system id: not MAV_GCS_SYSID, so the firmware takes no pilot input from it."""
GCS_SYSID = 200
TRUTH_BLEND_S = 3.0
"""Time constant pulling the integrated true speed to SIM_STATE's centimetre altitude, s."""
MODELS = {"vectored": ("vectored", 1, 6), "vectored_6dof": ("vectored_6dof", 2, 8)}
"""SIM_Submarine model -> (ArduSub frame name, FRAME_CONFIG, thrusters)."""
SITL_HOME = "33.810313,-118.39386,0,270"
"""run-sitl's --home (lat, lon, alt, heading)."""
STOCK_PARAMS = ("sub.parm", "sitl-bluerov2.parm")
"""The parameter files beside the firmware that run-sitl loads before the caller's."""


def find_run_sitl() -> Path | None:
    """``run-sitl`` from ``RPD_ARDUSUB_RUN_SITL``, or None if it is not set or not an executable file."""
    env = os.environ.get("RPD_ARDUSUB_RUN_SITL")
    path = Path(env) if env else None
    return path if path is not None and path.is_file() and os.access(path, os.X_OK) else None


def admin_port(instance: int) -> int:
    """SITL's second MAVLink port (TCP) of ``instance``."""
    return 5762 + 10 * instance


def free_instance(exclude: tuple[int, ...] = ()) -> int:
    """A SITL instance whose TCP ports (5760/5762 + 10 I) are free now (tried in random order).

    Raises:
        RuntimeError: all ten are taken.
    """
    for instance in random.sample(range(10), 10):
        if instance in exclude:
            continue
        try:
            for port in (5760 + 10 * instance, admin_port(instance)):
                with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
                    sock.bind(("127.0.0.1", port))
        except OSError:
            continue
        return instance
    raise RuntimeError("no free ArduSub SITL instance: TCP ports 5760-5853 all taken")


class TrueDepth:
    """The simulator's true depth from SIM_STATE: its altitude is in whole centimetres but its vertical
    speed is exact, so the depth is the speed integrated and pulled to the altitude over ``TRUTH_BLEND_S``.
    ``update`` takes one SIM_STATE (``alt`` m up, ``vd`` m/s down) received at ``now_s`` (monotonic)."""

    def __init__(self) -> None:
        self.depth_m = math.nan
        self.coarse_m = math.nan
        self.vd_m_s = math.nan
        self.yaw_rad = math.nan
        self.rx_s = -math.inf

    def update(self, alt_m: float, vd_m_s: float, yaw_rad: float, now_s: float) -> None:
        """Fold in one SIM_STATE."""
        coarse = -float(alt_m)
        if math.isfinite(self.depth_m) and now_s - self.rx_s < 1.0:
            dt = now_s - self.rx_s
            z = self.depth_m + 0.5 * (vd_m_s + self.vd_m_s) * dt
            self.depth_m = z + (coarse - z) * min(1.0, dt / TRUTH_BLEND_S)
        else:
            self.depth_m = coarse
        self.coarse_m, self.vd_m_s, self.rx_s, self.yaw_rad = coarse, float(vd_m_s), now_s, float(yaw_rad)


class SitlProcess:
    """One ArduSub SITL firmware process.

    Args:
        port: UDP port on 127.0.0.1 the firmware sends to (the ground station's ``udpin``).
        instance: SITL instance 0..9 (moves its TCP ports; one per concurrent SITL).
        params: parameters written to an EXTRA.parm loaded after the stock files.
        log_path: the firmware's console output (default: a temporary file).
        run_sitl: the script (default ``find_run_sitl()``).
        model: SIM_Submarine's model, a key of ``MODELS`` (default ``vectored``, what run-sitl flies).

    Raises:
        FileNotFoundError: no ``run-sitl``.
        ValueError: an unknown model or instance.
    """

    def __init__(
        self,
        port: int,
        instance: int = 0,
        params: Mapping[str, float] | None = None,
        log_path: Path | None = None,
        run_sitl: Path | None = None,
        model: str = "vectored",
    ) -> None:
        script = run_sitl or find_run_sitl()
        if script is None:
            raise FileNotFoundError("ArduSub SITL not found: set RPD_ARDUSUB_RUN_SITL to its run-sitl wrapper")
        if not 0 <= instance <= 9:
            raise ValueError(f"SITL instance must be 0..9, got {instance}")
        if model not in MODELS:
            raise ValueError(f"SITL model {model!r}: choose from {', '.join(MODELS)}")
        self.script, self.port, self.instance, self.model = script, int(port), int(instance), model
        self._dir = tempfile.TemporaryDirectory(prefix="rpd-sitl-")
        self.parm_path = Path(self._dir.name) / "extra.parm"
        params = dict(params or {})
        if model != "vectored":
            params.setdefault("FRAME_CONFIG", float(MODELS[model][1]))
            # every motor on its servo, as on the vehicle (the stock SITL files put the camera mount on SERVO8)
            for n in range(1, MODELS[model][2] + 1):
                params.setdefault(f"SERVO{n}_FUNCTION", float(32 + n))
        self.parm_path.write_text("".join(f"{k} {float(v):g}\n" for k, v in params.items()))
        self.log_path = log_path or Path(self._dir.name) / "sitl.log"
        self._proc: subprocess.Popen[bytes] | None = None
        self._log: TextIO | None = None
        self.starts = 0

    @property
    def admin_port(self) -> int:
        """TCP port of the admin connection."""
        return admin_port(self.instance)

    def start(self) -> SitlProcess:
        """Start the firmware (it boots in about a second)."""
        if self.running:
            return self
        self._log = open(self.log_path, "a")  # noqa: SIM115 - closed in stop()
        cwd = None
        if self.model == "vectored":
            argv = [str(self.script), str(self.port), str(self.instance), str(self.parm_path)]
        else:  # run-sitl's own command with another --model, in a fresh folder of ours
            here = self.script.parent
            cwd = Path(tempfile.mkdtemp(prefix="run-", dir=self._dir.name))
            defaults = ",".join([*(str(here / f) for f in STOCK_PARAMS), str(self.parm_path)])
            argv = [
                str(here / "ardusub"),
                "-w",
                "--model",
                self.model,
                "--speedup",
                "1",
                f"-I{self.instance}",
                "--home",
                SITL_HOME,
                "--defaults",
                defaults,
                "--serial0",
                f"udpclient:127.0.0.1:{self.port}",
                "--serial2",
                "none:2",
            ]
        self._proc = subprocess.Popen(
            argv, stdout=self._log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, cwd=cwd
        )
        self.starts += 1
        return self

    @property
    def running(self) -> bool:
        """The process is alive."""
        return self._proc is not None and self._proc.poll() is None

    def stop(self, grace_s: float = 5.0) -> int | None:
        """SIGTERM, then SIGKILL after ``grace_s``; returns the exit code (None if never started)."""
        proc, self._proc = self._proc, None
        code = None
        if proc is not None:
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(grace_s)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait(5.0)
            code = proc.returncode
        if self._log is not None:
            self._log.close()
            self._log = None
        return code

    def restart(self) -> SitlProcess:
        """Stop and start again with the same port, instance and parameters."""
        self.stop()
        return self.start()

    def close(self) -> None:
        """Stop and remove the temporary folder."""
        self.stop()
        self._dir.cleanup()

    def __enter__(self) -> SitlProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()


class SitlAdmin:
    """Parameters, modes and the simulator's truth over SITL's TCP MAVLink port.

    Args:
        instance: SITL instance (port ``5762 + 10 * instance``).
        connect_timeout_s: how long to retry the TCP connection (the firmware is booting).
        truth_rate_hz: SIM_STATE stream rate to request (0: none).
    """

    def __init__(self, instance: int, connect_timeout_s: float = 20.0, truth_rate_hz: float = 50.0) -> None:
        deadline = time.monotonic() + connect_timeout_s
        while True:
            try:
                self._conn = MavConnection(
                    f"tcp:127.0.0.1:{admin_port(instance)}", ADMIN_SYSID, A.MAV_COMP_ID_MISSIONPLANNER
                )
                break
            except Exception:  # noqa: BLE001 - pymavlink raises several types while the port is not up
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        self._cond = threading.Condition()
        self._truth = TrueDepth()
        self._params: dict[str, float] = {}
        self._acks: dict[int, int] = {}
        self.truth_down_m = math.nan
        self.truth_coarse_m = math.nan
        self.truth_vd_m_s = math.nan
        self.truth_yaw_rad = math.nan
        self.truth_rx_s = -math.inf
        self.mode = -1
        self._truth_rate_hz = truth_rate_hz
        self._rx = ReceiveLoop(
            self._conn, self._dispatch, lambda now: None, lambda err: None, name="sitl-admin"
        ).start()
        if truth_rate_hz > 0:
            self.request_interval("SIM_STATE", truth_rate_hz)

    def _dispatch(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "SIM_STATE":
            with self._cond:
                t = self._truth
                t.update(float(msg.alt), float(msg.vd), float(msg.yaw), time.monotonic())
                self.truth_down_m, self.truth_coarse_m, self.truth_vd_m_s = t.depth_m, t.coarse_m, t.vd_m_s
                self.truth_rx_s, self.truth_yaw_rad = t.rx_s, t.yaw_rad
        elif kind == "PARAM_VALUE":
            name = (msg.param_id.decode() if isinstance(msg.param_id, bytes) else str(msg.param_id)).rstrip("\x00")
            with self._cond:
                self._params[name] = float(msg.param_value)
                self._cond.notify_all()
        elif kind == "COMMAND_ACK" and getattr(msg, "target_system", 0) in (0, ADMIN_SYSID):
            with self._cond:
                self._acks[int(msg.command)] = int(msg.result)
                self._cond.notify_all()
        elif kind == "HEARTBEAT" and msg.get_srcSystem() == 1 and msg.type == A.MAV_TYPE_SUBMARINE:
            self.mode = int(msg.custom_mode)

    def request_interval(self, message: str, rate_hz: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL for ``message`` on this connection."""
        msg_id = getattr(A, f"MAVLINK_MSG_ID_{message}")
        self._conn.send(
            "command_long", 1, 1, A.MAV_CMD_SET_MESSAGE_INTERVAL, 0, float(msg_id), 1e6 / rate_hz, 0, 0, 0, 0, 0
        )

    def get_param(self, name: str, timeout_s: float = 5.0) -> float:
        """A parameter's value (PARAM_REQUEST_READ, retried); raises TimeoutError if unanswered."""
        with self._cond:
            self._params.pop(name, None)
        deadline = time.monotonic() + timeout_s
        while True:
            self._conn.send("param_request_read", 1, 1, name.encode(), -1)
            with self._cond:
                self._cond.wait_for(lambda: name in self._params, min(1.0, max(0.0, deadline - time.monotonic())))
                if name in self._params:
                    return self._params[name]
            if time.monotonic() > deadline:
                raise TimeoutError(f"SITL parameter {name}: no PARAM_VALUE within {timeout_s} s")

    def set_param(self, name: str, value: float, timeout_s: float = 5.0) -> float:
        """PARAM_SET until the firmware reports ``value`` back; returns it."""
        deadline = time.monotonic() + timeout_s
        while True:
            with self._cond:
                self._params.pop(name, None)
            self._conn.send("param_set", 1, 1, name.encode(), float(value), A.MAV_PARAM_TYPE_REAL32)
            with self._cond:
                self._cond.wait_for(lambda: name in self._params, min(1.0, max(0.0, deadline - time.monotonic())))
                got = self._params.get(name)
            if got is not None and math.isclose(got, value, rel_tol=1e-6, abs_tol=1e-6):
                return got
            if time.monotonic() > deadline:
                raise TimeoutError(f"SITL parameter {name}: not set to {value} within {timeout_s} s (got {got})")

    def command(self, command: int, params: tuple[float, ...], timeout_s: float = 3.0) -> int | None:
        """COMMAND_LONG, waiting for its ACK; returns the MAV_RESULT or None."""
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        with self._cond:
            self._acks.pop(command, None)
        self._conn.send("command_long", 1, 1, command, 0, *p)
        with self._cond:
            self._cond.wait_for(lambda: command in self._acks, timeout_s)
            return self._acks.get(command)

    def send(self, name: str, *fields: Any, source_system: int = ADMIN_SYSID) -> None:
        """Send one message, as the admin system id or another (tests of the GCS id check)."""
        self._conn.send_as(source_system, name, *fields)

    def truth(self) -> tuple[float, float, float]:
        """(true depth m, true depth rate m/s, local receive time s) of the newest SIM_STATE."""
        with self._cond:
            return self.truth_down_m, self.truth_vd_m_s, self.truth_rx_s

    def close(self) -> None:
        """Stop the receive thread and close the connection."""
        self._rx.stop()
        self._conn.close()

    def __enter__(self) -> SitlAdmin:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
