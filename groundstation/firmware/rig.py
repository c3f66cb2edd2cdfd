"""The real ArduSub firmware (SITL) rigged for experiments: firmware, admin port, link, recorder.

``SitlRig`` starts ``run-sitl`` on a free UDP port (``SitlProcess``), opens
the admin connection on its TCP port (``SitlAdmin``: parameters such as
``SIM_BUOYANCY``, modes, the simulator's true depth from ``SIM_STATE``) and
the ground station's ``MavlinkLink`` (as system 200; the EKF's vertical
speed comes in GLOBAL_POSITION_INT). ``Sampler`` records, at 50 Hz wall
time, what every experiment and calibration scores: true, measured and
estimated depth, the vehicle's vertical speed, the heave force commanded by
our loop and the heave force the firmware actually applies, computed from
its SERVO_OUTPUT_RAW through the preset's thrusters (``servo_heave_force_n``,
with SIM_Submarine's 1475-1525 us zero zone) -- the same measure for our
controllers and for ArduSub's own ALT_HOLD.
"""

from __future__ import annotations

import csv
import math
import socket
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from drivers.ardusub.sitl import GCS_SYSID, SitlAdmin, SitlProcess, free_instance
from drivers.host.ports import free_port
from drivers.mavlink.codec import PWM_NEUTRAL_US, thrust_from_pwm
from drivers.mavlink.link import MavlinkLink
from groundstation.core.params import VehicleParams

SIM_ESC_ZONE_US = 25
"""SIM_Submarine gives no thrust for 1475 <= pwm <= 1525 (``calculate_forces``)."""
SAMPLE_PERIOD_S = 0.02
TRUTH_RATE_HZ = 50.0
"""SIM_STATE rate the admin connection asks for (SitlAdmin's default)."""
SITL_HOME = (33.810313, -118.39386, 0.0)
"""run-sitl's --home. Not given to the EKF as its origin by default: with an origin the SITL's
EKF starts using its simulated GPS and both our hold and ALT_HOLD got worse (measured)."""
COLUMNS = (
    "t_s",
    "label",
    "phase",
    "mode",
    "ref_depth_m",
    "truth_depth_m",
    "depth_meas_m",
    "est_depth_m",
    "est_rate_m_s",
    "vehicle_rate_m_s",
    "force_cmd_n",
    "force_servo_n",
    "buoyancy_param_n",
    "vehicle_rate_stamp_s",
    "truth_coarse_m",
)


def servo_heave_force_n(
    params: VehicleParams,
    pwms: Sequence[int],
    zone_us: int = SIM_ESC_ZONE_US,
    directions: Sequence[float] | None = None,
) -> float:
    """Body heave force Z (N, + down) the thrusters make at these servo PWMs (preset curve, zero zone;
    ``directions``: -1 where the preset counts a motor the other way round)."""
    if len(pwms) < params.n_thrusters:
        return math.nan
    total = 0.0
    for i in range(params.n_thrusters):
        pwm = int(pwms[i])
        if abs(pwm - PWM_NEUTRAL_US) <= zone_us or not 1000 < pwm < 2000:
            continue
        d = float(directions[i]) if directions is not None else 1.0
        total += float(params.allocation[2, i]) * thrust_from_pwm(params.thruster, pwm, d)
    return total


class SitlRig:
    """Firmware + admin + link, started together and closed together.

    Args:
        params: the vehicle preset the link and the loop use.
        instance: SITL instance (0..9; its TCP ports move with it; None: a free one). If its
            ports turn out taken at start, the rig moves to another free instance.
        sitl_params: extra firmware parameters (MAV_GCS_SYSID 200 is always set).
        rate_hz: the control rate the link asks telemetry for.
        link_options: more ``MavlinkLink`` options.
        log_dir: where the firmware's console log and the .tlog go (None: temporary).
        sitl_port: the UDP port the firmware sends to (default: the link's own; a test
            puts a relay there).
        port: the link's UDP port (default: a free one).
        model: SIM_Submarine's model (``drivers.ardusub.sitl.MODELS``: vectored, vectored_6dof).
    """

    def __init__(
        self,
        params: VehicleParams,
        instance: int | None = None,
        sitl_params: Mapping[str, float] | None = None,
        rate_hz: float = 50.0,
        link_options: Mapping[str, Any] | None = None,
        log_dir: Path | None = None,
        sitl_port: int | None = None,
        port: int | None = None,
        model: str = "vectored",
    ) -> None:
        self.params = params
        self.port = port or free_port(socket.SOCK_DGRAM)
        firmware_params = {"MAV_GCS_SYSID": float(GCS_SYSID), **(sitl_params or {})}
        log = log_dir / "sitl.log" if log_dir is not None else None
        self.sitl = SitlProcess(
            sitl_port or self.port,
            free_instance() if instance is None else instance,
            firmware_params,
            log_path=log,
            model=model,
        )
        options: dict[str, Any] = {"auto_disarm_after_s": None, **(link_options or {})}
        if log_dir is not None:
            options.setdefault("tlog_path", log_dir / "session.tlog")
        self.link: MavlinkLink | None = None
        self.admin: SitlAdmin | None = None
        try:
            self.link = MavlinkLink(f"udpin:127.0.0.1:{self.port}", params=params, rate_hz=rate_hz, **options)
            self._start_firmware()
            self.admin = SitlAdmin(self.sitl.instance)
        except Exception:
            self.close()
            raise

    def _start_firmware(self, attempts: int = 4, timeout_s: float = 30.0) -> None:
        """Start the firmware and wait until it holds its instance's TCP port (its log says so).

        Another run may take the instance between ``free_instance`` and the firmware's bind
        (the admin connection would then reach that other SITL): then retry on another free one.
        """
        for _ in range(attempts):
            offset = self.sitl.log_path.stat().st_size if self.sitl.log_path.exists() else 0
            self.sitl.start()
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline:
                text = self.sitl.log_path.read_text(errors="replace")[offset:] if self.sitl.log_path.exists() else ""
                if "bind failed" in text:
                    break
                if f"SERIAL1 on TCP port {self.sitl.admin_port}" in text:
                    return
                if not self.sitl.running:
                    raise RuntimeError(f"ArduSub SITL exited at start (log {self.sitl.log_path})")
                time.sleep(0.05)
            else:
                raise TimeoutError(
                    f"ArduSub SITL did not open its TCP port within {timeout_s:.0f} s (log {self.sitl.log_path})"
                )
            self.sitl.stop()
            self.sitl.instance = free_instance(exclude=(self.sitl.instance,))
        raise RuntimeError(f"ArduSub SITL: no free instance after {attempts} attempts (log {self.sitl.log_path})")

    def wait_ready(self, timeout_s: float = 60.0) -> None:
        """Wait for the heartbeat, telemetry with the EKF's vertical speed, and the truth stream.

        Raises:
            TimeoutError: naming what did not come.
        """
        assert self.link is not None and self.admin is not None
        deadline = time.monotonic() + timeout_s
        checks: list[tuple[str, Callable[[], bool]]] = [
            ("vehicle heartbeat", lambda: self.link is not None and self.link.connected),
            ("telemetry", lambda: self.link is not None and self.link.latest() is not None),
            ("the EKF's vertical speed", lambda: self._has_vehicle_rate()),
            ("the EKF's vertical velocity valid (EKF_STATUS_REPORT)", lambda: self._ekf_ready()),
            ("SIM_STATE truth", lambda: self.admin is not None and math.isfinite(self.admin.truth()[0])),
        ]
        asked = time.monotonic()
        for what, check in checks:
            while not check():
                if time.monotonic() > deadline:
                    raise TimeoutError(f"ArduSub SITL: no {what} within {timeout_s:.0f} s (log {self.sitl.log_path})")
                if what == "SIM_STATE truth" and time.monotonic() - asked > 2.0:
                    self.admin.request_interval("SIM_STATE", TRUTH_RATE_HZ)  # asked while it was booting: again
                    asked = time.monotonic()
                time.sleep(0.05)

    def _has_vehicle_rate(self) -> bool:
        t = self.link.latest() if self.link is not None else None
        return t is not None and math.isfinite(t.vehicle_depth_rate_m_s)

    def _ekf_ready(self) -> bool:
        # ~9 s after boot on the SITL: until then its vertical speed is the DCM's, then 0.1-0.4 m/s off
        return self.link is not None and self.link.stats().detail.get("ekf_vz_valid") == 1.0

    def truth_depth(self, seq: int = -1) -> float:
        """The simulator's newest true depth, m (the loop's ``truth_depth`` callback)."""
        return self.admin.truth()[0] if self.admin is not None else math.nan

    def close(self) -> None:
        """Close the link (neutral, disarm), the admin connection and the firmware."""
        if self.link is not None:
            self.link.close()
        if self.admin is not None:
            self.admin.close()
        self.sitl.close()

    def __enter__(self) -> SitlRig:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Sampler:
    """Records the rig's state every 20 ms (wall time) in a thread; ``rows`` is the record.

    ``label``, ``phase``, ``ref_depth_m``, ``loop`` and ``buoyancy_n`` are set by the
    experiment as it goes; ``loop`` (a ``ControlLoop`` or None) gives the estimate and
    the commanded force.
    """

    def __init__(self, rig: SitlRig) -> None:
        self.rig = rig
        self.rows: list[tuple[Any, ...]] = []
        self.label, self.phase = "", ""
        self.ref_depth_m = math.nan
        self.buoyancy_n = math.nan
        self.loop: Any = None
        self._t0 = time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sitl-sampler", daemon=True)
        self._thread.start()

    def now_s(self) -> float:
        """Seconds since the sampler started (the ``t_s`` column)."""
        return time.monotonic() - self._t0

    def _run(self) -> None:
        link, nan = self.rig.link, math.nan
        assert link is not None
        next_t = time.monotonic()
        while not self._stop.is_set():
            t = link.latest()
            loop = self.loop
            est = (
                (loop.estimator.depth.depth_m, loop.estimator.depth.depth_rate_m_s, loop.last_force_n)
                if loop
                else (nan,) * 3
            )
            mode = link.stats().detail.get("mode", nan)
            self.rows.append(
                (
                    round(self.now_s(), 4),
                    self.label,
                    self.phase,
                    mode,
                    self.ref_depth_m,
                    self.rig.truth_depth(),
                    t.depth_m if t else nan,
                    est[0],
                    est[1],
                    t.vehicle_depth_rate_m_s if t else nan,
                    est[2],
                    servo_heave_force_n(self.rig.params, link.servo_pwm()),
                    self.buoyancy_n,
                    t.vehicle_depth_rate_stamp_s if t else nan,
                    self.rig.admin.truth_coarse_m if self.rig.admin is not None else nan,
                )
            )
            next_t += SAMPLE_PERIOD_S
            self._stop.wait(max(0.0, next_t - time.monotonic()))

    def stop(self) -> None:
        """End the recording thread."""
        self._stop.set()
        self._thread.join(timeout=2.0)

    def write_csv(self, path: Path) -> None:
        """All rows as CSV with a header."""
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(COLUMNS)
            w.writerows(self.rows)
