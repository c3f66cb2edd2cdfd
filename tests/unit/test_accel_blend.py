"""The accelerometer-aided disturbance estimate (docs/design.md §15): the complementary pair, and the law's option."""

from __future__ import annotations

import math

import pytest

from groundstation.config.load import load_vehicle
from groundstation.control import registry
from groundstation.control.estimation.accel_blend import blend_alpha, blend_step, lag_mean
from groundstation.control.interface import PoseMeasurement
from groundstation.core.types import PoseReference

PARAMS = load_vehicle("leonard")
DT = 0.01


def run_blend(xi: list[float], y: list[float], wc: float = 1.0, wq: float = 8.0) -> list[float]:
    e = y_f = count = 0.0
    out = []
    for a, b in zip(xi, y):
        e, y_f, count, blended = blend_step(blend_alpha(wc, DT), blend_alpha(wq, DT), 0.0, e, y_f, count, a, b)
        out.append(blended)
    return out


def test_a_constant_accelerometer_bias_is_rejected_at_dc() -> None:
    n = 3000  # 30 s
    out = run_blend([0.2] * n, [0.2 + 0.05] * n)
    assert out[0] == 0.2  # it starts at the observer's estimate
    assert out[-1] == pytest.approx(0.2, abs=1e-9)


def test_during_the_warm_up_the_estimate_is_the_observers_and_its_transient_is_not_learnt_as_bias() -> None:
    alpha_c, alpha_q, warmup = blend_alpha(1.0, DT), blend_alpha(8.0, DT), 200.0
    e = y_f = count = 0.0
    outs = []
    for k in range(3000):
        xi = 0.2 + (0.5 * math.exp(-k * DT / 0.3) if k < 200 else 0.0)  # the observer converging from +0.5
        e, y_f, count, out = blend_step(alpha_c, alpha_q, warmup, e, y_f, count, xi, 0.25)
        outs.append(out)
    assert outs[150] == pytest.approx(0.2 + 0.5 * math.exp(-1.5 / 0.3), abs=1e-12)  # the observer's own
    assert outs[400] == pytest.approx(0.2, abs=1e-6)  # right away after it: no transient averaged in
    assert outs[-1] == pytest.approx(0.2, abs=1e-9)


def test_a_disturbance_step_is_the_accelerometers_long_before_the_observers() -> None:
    n, k = 3000, 1000
    truth = [0.0] * k + [0.5] * (n - k)
    slow = [0.0] * k + [0.5 * (1.0 - math.exp(-0.5 * (i - k) * DT)) for i in range(k, n)]  # a 2 s observer
    out = run_blend(slow, [t + 0.05 for t in truth])
    after = k + 30  # 0.3 s after the step
    assert abs(out[after] - 0.5) < 0.4 * abs(slow[after] - 0.5)
    assert out[-1] == pytest.approx(0.5, abs=2e-3)


def test_the_lag_mean_is_the_mean_of_a_first_order_lag_over_the_interval() -> None:
    mean, end = lag_mean(0.0, 1.0, 0.07, 0.02)
    assert end == pytest.approx(1.0 - math.exp(-0.02 / 0.07))
    fine = [1.0 - math.exp(-(i + 0.5) * 1e-5 / 0.07) for i in range(2000)]
    assert mean == pytest.approx(sum(fine) / len(fine), rel=1e-6)
    assert lag_mean(0.3, 1.0, 0.0, 0.02) == (1.0, 1.0)


@pytest.mark.parametrize(("plain", "aided"), [("rpd", "rpd_accel"), ("adrc", "adrc_accel")])
def test_without_an_accelerometer_the_aided_option_is_the_observer_alone(plain: str, aided: str) -> None:
    a = registry.make_controller(plain, PARAMS)
    b = registry.make_controller(aided, PARAMS)
    assert b.gains()["accel_blend_rad_s"] > 0.0 and a.gains()["accel_blend_rad_s"] == 0.0
    ref = PoseReference.hold((0.0, 0.0, 1.0, 0.0, 0.0, 0.0))
    for k in range(300):
        meas = PoseMeasurement.heave(1.0 + 0.01 * math.sin(0.05 * k), 0.005 * math.cos(0.05 * k))
        ua, ub = a.step(meas, ref, DT), b.step(meas, ref, DT)
        assert ua.wrench_body == ub.wrench_body
        a.notify_applied(ua.wrench_body, False)
        b.notify_applied(ub.wrench_body, False)


@pytest.mark.parametrize("aided", ["rpd_accel", "adrc_accel"])
def test_a_measured_disturbance_moves_the_aided_law_within_a_fraction_of_a_second(aided: str) -> None:
    """Depth held still; from 3 s on (after the blend's 2 s warm-up), the accelerometer says the vehicle
    accelerates down by 0.3 m/s^2 more than the model explains for the force applied: 0.2 s later the
    aided law pushes up by more than 40 % of m_z x 0.3 N more than before, while the same law without
    the accelerometer has not moved."""
    from groundstation.core.model import heave_params

    hp = heave_params(PARAMS)
    plain = registry.make_controller(aided.removesuffix("_accel"), PARAMS)
    aided_law = registry.make_controller(aided, PARAMS)
    ref = PoseReference.hold((0.0, 0.0, 1.0, 0.0, 0.0, 0.0))
    meas = PoseMeasurement.heave(1.0, 0.0)
    forces: dict[str, list[float]] = {"plain": [], "aided": []}
    last = 0.0
    for k in range(321):
        push = 0.3 if k > 300 else 0.0
        predicted = (last - hp.restoring_n) / hp.mass_kg  # the model's acceleration for the force applied
        accel = (math.nan, math.nan, predicted + push, math.nan, math.nan, math.nan)
        for name, law, m in (("plain", plain, meas), ("aided", aided_law, meas._replace(accel=accel))):
            out = law.step(m, ref, DT)
            law.notify_applied(out.wrench_body, False)
            forces[name].append(out.wrench_body[2])
        last = forces["aided"][-1]
    assert forces["aided"][320] < forces["aided"][300] - 0.4 * 0.3 * hp.mass_kg
    assert forces["plain"][320] == pytest.approx(forces["plain"][300], abs=0.05 * 0.3 * hp.mass_kg)
