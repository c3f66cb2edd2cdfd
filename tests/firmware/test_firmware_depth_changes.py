"""Depth changes on the real ArduSub firmware (SITL): the first dive after the firmware boots, then a
0.5 m change, with each preset's own defaults; scored on the simulator's true depth (SIM_STATE).

The arm is asked for a few seconds after boot. It waits (deferred, one line saying for what) until
the vehicle has armed and spooled up, its EKF reports a valid vertical velocity, that speed agrees
with the depth sensor and the fused depth estimate agrees with the readings; then every depth change
is a shaped reference within the preset's limits. What is asserted is the trajectory, in loop time
(the firmware runs in real time; its pauses under CPU load stretch the run, not the scores):
no thruster saturated; the 0.5 m change at most 2 cm past the depth asked and within 1 cm of it
(staying there 3 s) 8 s after it was asked; the first dive at most 2.5 cm past and so within 1 cm
12 s after the arming (right after boot the EKF's speed is still settling after a motion).

True depth is depth below the SITL's water surface. The firmware zeroes its depth sensor at boot
(BARO2_GND_PRESS), when the simulated vehicle has just been dropped at the waterline and is
sinking, and the SITL simulates sea water (1024 kg/m^3: ArduPilot's SimpleUnderWaterAtmosphere
for ArduSub, surface at the standard 1013.25 hPa). So the depth asked is compared with the true
depth at which the vehicle's own depth reads it (``truth_of``), the water set as an owner in the
sea sets it (BARO_SPEC_GRAV 1.024, which the link reads).
"""

from __future__ import annotations

import math
import time
from collections import deque
from pathlib import Path

import numpy as np
import pytest

from drivers.ardusub.sitl import free_instance
from groundstation.config.gains import controller_factory
from groundstation.config.load import load_vehicle
from groundstation.config.reference import reference_limits
from groundstation.firmware.rig import SitlRig
from groundstation.logs.tick_record import TickRecord
from groundstation.runtime.ardusub_setup import mavlink_link_options
from groundstation.runtime.loop import ControlLoop, LoopConfig
from groundstation.runtime.safety import SafetyConfig
from tests.firmware.conftest import require_sitl, wait_until

pytestmark = [require_sitl, pytest.mark.slow]

SEA_WATER = 1.024
"""The SITL's water, as ArduSub's BARO_SPEC_GRAV names it."""
SITL_SURFACE_HPA = 1013.25
SITL_RHO_G = 1024.0 * 9.80665
"""Pressure per metre of the SITL's water, Pa/m (ArduPilot AP_Baro::SimpleUnderWaterAtmosphere)."""
DIVE_M, CHANGE_M = 1.0, 0.5
HOLD_S = 20.0
STAY_S = 3.0
"""A depth counts as reached once the true depth stays within 1 cm of it this long, s."""
STALL_S = 0.15
"""A sample this old at a tick, or a tick this late, is a pause of the firmware or of the loop
(CPU load): the next ``AFTER_STALL_S`` are a disturbance of their own, not the change's."""
AFTER_STALL_S = 3.0


def truth_of(depth_m: float, surface_hpa: float) -> float:
    """The true depth (below the SITL's surface) at which the vehicle's depth reads ``depth_m``: ArduSub's
    conversion (9800 Pa/m x BARO_SPEC_GRAV) from its zero ``surface_hpa``, inverted through the SITL's water."""
    return (depth_m * 9800.0 * SEA_WATER + (surface_hpa - SITL_SURFACE_HPA) * 100.0) / SITL_RHO_G


class Ticks:
    """The loop's tick records (``TickSink``): (loop time, true depth, reference depth, saturated,
    reason, stalled). Stalled: the newest sample older than ``STALL_S``, the tick that late, or the
    firmware's clock (its ATTITUDE stamps) fallen that much further behind ours within half a second
    (the simulation paused, starved of CPU)."""

    def __init__(self) -> None:
        self.rows: list[tuple[float, float, float, bool, str, bool]] = []
        self._lags: deque[tuple[float, float]] = deque()

    def write_tick(self, r: TickRecord) -> None:
        saturated = bool(r.allocation.saturated) if r.allocation is not None else False
        stalled = not r.telemetry_age_s <= STALL_S or r.late_us > STALL_S * 1e6
        tel = r.telemetry
        if tel is not None and math.isfinite(tel.attitude_stamp_s):
            lag = tel.received_s - tel.attitude_stamp_s
            while self._lags and self._lags[0][0] < tel.received_s - 0.5:
                self._lags.popleft()
            stalled = stalled or any(lag - earlier > STALL_S for _, earlier in self._lags)
            self._lags.append((tel.received_s, lag))
        self.rows.append((r.t_s, r.truth_depth_m, r.reference.pose[2], saturated, r.reason, stalled))


def score(
    rows: list[tuple[float, float, float, bool, str, bool]], t0: float, t1: float, target: float
) -> dict[str, float]:
    """Over ``t0 <= t < t1`` (loop time), leaving out the ``AFTER_STALL_S`` after each pause (``Ticks``):
    when the true depth came within 1 cm of ``target`` to stay there for ``STAY_S`` (s after ``t0``),
    its overshoot past ``target`` until then plus ``STAY_S`` (m), the ticks with a saturated
    thruster, the mean error over the last 5 s (m), and the share of the span left out."""
    part = [r for r in rows if t0 <= r[0] < t1 and math.isfinite(r[1])]
    stalls = [r[0] for r in part if r[5]]
    kept = [r for r in part if not any(0.0 <= r[0] - s <= AFTER_STALL_S for s in stalls)]
    t = np.array([r[0] for r in kept]) - t0
    z = np.array([r[1] for r in kept])
    near = np.abs(z - target) <= 0.01
    settled = math.inf
    for i in np.nonzero(near)[0]:
        if near[(t >= t[i]) & (t <= t[i] + STAY_S)].all():
            settled = float(t[i])
            break
    response = t <= settled + STAY_S
    return {
        "overshoot_m": float(np.max(z[response] - target)),
        "within_1cm_after_s": settled,
        "saturated_ticks": float(sum(r[3] for r in kept)),
        "final_error_m": float(np.mean(z[t > t[-1] - 5.0]) - target),
        "left_out": 1.0 - len(kept) / max(1, len(part)),
        "pauses": float(len(stalls)),
    }


@pytest.mark.parametrize("vehicle", ["ardusub_sitl", "bluerov2"])
def test_the_first_dive_after_boot_and_a_half_metre_change_are_shaped_and_settle(vehicle: str, tmp_path: Path) -> None:
    params = load_vehicle(vehicle)
    make, names = controller_factory(params, vehicle, None)
    with SitlRig(
        params,
        free_instance(),
        {"BARO_SPEC_GRAV": SEA_WATER},
        100.0,
        link_options=mavlink_link_options(vehicle, params),
        log_dir=tmp_path,
    ) as rig:
        link, admin = rig.link, rig.admin
        assert link is not None and admin is not None
        asked = time.monotonic()
        while not math.isfinite(rig.truth_depth()):  # the truth stream, asked while the firmware booted
            if time.monotonic() - asked > 60.0:
                pytest.fail("no SIM_STATE truth from the firmware within 60 s")
            admin.request_interval("SIM_STATE", 50.0)
            time.sleep(0.3)
        wait_until(lambda: link.latest() is not None, 60.0, "telemetry")
        cfg = LoopConfig(
            rate_hz=100.0,
            controller="rpd",
            controllers=names,
            trajectory=f"hold:{DIVE_M}:3600",
            vehicle_id="fw",
            vehicle_name=params.name,
            reference_limits=reference_limits(vehicle, params),
            safety=SafetyConfig(stale_after_s=2.0),  # generous: the SITL pauses under load
        )
        ticks = Ticks()
        loop = ControlLoop(link, params, make, cfg, recorder=ticks, truth_depth=rig.truth_depth)
        loop.run(loop.t_s + 2.0)  # a few seconds after boot
        t_request = loop.t_s
        ok, reason = loop.handle("arm", {}, loop.clock())
        assert ok and reason.startswith("arming: waiting for"), reason  # the EKF is not ready this early
        while loop.safety.arming:
            loop.run(loop.t_s + 0.2)
        assert loop.safety.state.value == "ARMED", loop.safety.reason
        waited = [r[4] for r in ticks.rows if r[4].startswith("arming: waiting for")]
        assert any("vertical speed" in w for w in waited), sorted(set(waited))
        t_arm = loop.t_s
        loop.run(t_arm + HOLD_S)
        ok, reason = loop.handle("hold", {"depth_m": DIVE_M + CHANGE_M}, loop.clock())
        assert ok, reason
        t_change = loop.t_s
        loop.run(t_change + HOLD_S)
        assert loop.safety.state.value == "ARMED" and loop.failsafe_count == 0, loop.safety.reason
        surface_hpa = link.stats().detail["surface_pressure_hpa"]
        assert link.stats().detail["water_density_kg_m3"] == pytest.approx(9800.0 * SEA_WATER / 9.80665)
    dive = score(ticks.rows, t_arm, t_change, truth_of(DIVE_M, surface_hpa))
    change = score(ticks.rows, t_change, math.inf, truth_of(DIVE_M + CHANGE_M, surface_hpa))
    np.save(tmp_path / "ticks.npy", np.array([(*r[:4], r[5]) for r in ticks.rows], dtype=float))
    print(vehicle, {"arm_wait_s": t_arm - t_request, "dive": dive, "change": change})
    if max(dive["left_out"], change["left_out"]) > 0.3:
        pytest.skip(f"the firmware or the loop paused too often under CPU load to score the changes ({dive}, {change})")
    for moved in (dive, change):
        assert moved["saturated_ticks"] == 0  # the shaped reference stays within the thrust margin
        assert abs(moved["final_error_m"]) <= 0.005
    assert change["overshoot_m"] <= 0.02 and change["within_1cm_after_s"] <= 8.0
    # The first dive after boot: the EKF's vertical speed is still off by a few mm/s after this first
    # motion and the estimate carries it for seconds (1.1-2.1 cm over, 7-10 s to within 1 cm, measured)
    assert dive["overshoot_m"] <= 0.025 and dive["within_1cm_after_s"] <= 12.0
