"""The per-thruster path (``--thrust-path pwm``) on the real ArduSub 4.7 firmware (SITL).

The firmware is started with ``SERVOn_FUNCTION = 50 + n`` (servo n outputs RC input n, "RCINn"),
as docs/ardusub/thrust-paths.md tells an owner to set; the link sends one PWM per thruster in
RC_CHANNELS_OVERRIDE. Checked: every servo output is the loop's command (1500 + 400 u), and RPD
holds the depth through it with the preset's gains.
"""

from __future__ import annotations

import numpy as np
import pytest

from drivers.mavlink.codec import pwm_from_command
from groundstation.core.types import ThrusterCommand
from groundstation.firmware.rig import COLUMNS, Sampler, SitlRig
from tests.firmware.conftest import PARAMS, make_loop, require_sitl
from tests.helpers import wait_for

pytestmark = [require_sitl, pytest.mark.slow]

PASS_THROUGH = {f"SERVO{n}_FUNCTION": 50.0 + n for n in range(1, PARAMS.n_thrusters + 1)}


@pytest.fixture(scope="module")
def rig(make_rig) -> SitlRig:  # type: ignore[no-untyped-def]
    return make_rig(sitl_params=PASS_THROUGH, link_options={"thrust_path": "pwm"})


def test_each_thruster_gets_its_own_pwm(rig: SitlRig) -> None:
    link = rig.link
    assert link is not None
    wait_for(lambda: link.request_arm(True, 3.0)[0], 30.0, what="armed with pass-through outputs")
    commands = (0.3, -0.2, 0.1, -0.4, 0.25, -0.15)

    def outputs_follow() -> bool:
        link.send(ThrusterCommand(1, commands, -1, True))
        pwm = link.servo_pwm()
        return len(pwm) >= 6 and all(abs(p - pwm_from_command(c)) <= 2 for p, c in zip(pwm, commands))

    wait_for(outputs_follow, 10.0, what="servo n = 1500 + 400 u_n for every thruster")
    print("servo outputs", link.servo_pwm()[:6], "for", [pwm_from_command(c) for c in commands])
    link.send(ThrusterCommand(2, (0.0,) * 6, -1, False))
    wait_for(
        lambda: link.send(ThrusterCommand(3, (0.0,) * 6, -1, False)) or link.servo_pwm()[:6] == (1500,) * 6,
        10.0,
        what="neutral when the loop is not armed",
    )
    assert link.request_arm(False, 5.0)[0]


def test_rpd_holds_the_depth_on_the_pwm_path(rig: SitlRig) -> None:
    loop = make_loop(rig, "rpd", depth_m=1.0)
    sampler = Sampler(rig)
    try:
        ok, reason = loop.arm_when_ready(15.0)
        assert ok, reason
        sampler.label, sampler.loop = "rpd", loop
        loop.run(loop.t_s + 15.0)
    finally:
        sampler.stop()
    assert loop.safety.state.value == "ARMED", loop.safety.reason  # no pilot-input or GCS failsafe meanwhile
    col = {c: i for i, c in enumerate(COLUMNS)}
    rows = np.array(
        [
            [r[col["t_s"]], r[col["depth_meas_m"]], r[col["truth_depth_m"]], r[col["force_servo_n"]]]
            for r in sampler.rows
            if r[col["label"]] == "rpd"
        ],
        dtype=float,
    )
    last = rows[rows[:, 0] > rows[-1, 0] - 6.0]
    mean_err, sd, force_sd = np.mean(last[:, 1]) - 1.0, np.std(last[:, 2]), np.nanstd(last[:, 3])
    print(f"pwm path: mean err {1e3 * mean_err:.1f} mm, true-depth sd {1e3 * sd:.1f} mm, force sd {force_sd:.2f} N")
    assert abs(mean_err) < 0.06 and sd < 0.03 and force_sd < 6.0
