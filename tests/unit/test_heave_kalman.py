"""The model-based depth filter (control.estimation.heave_kalman) on a heave plant driven by the same model.

The plant is the heave equation of ``core.model`` (the one the simulator and the
controllers use) with an unknown constant force; it is fed a force that varies as
a controller's would, and measured as ArduSub does: 10 Hz depth with uniform
+-2 cm noise, and a vertical speed whose error is correlated (a first-order
Gauss-Markov error, ~3 mm/s, ~0.4 s, as measured on the firmware's EKF).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from groundstation.config.load import load_vehicle
from groundstation.control.estimation.depth_fusion import (
    DepthFusion,
    FusionParams,
    fusion_from_items,
    fusion_params,
)
from groundstation.control.estimation.heave_kalman import (
    HeaveKalman,
    HeaveKalmanParams,
    initial_state,
    predict,
    update_depth,
)
from groundstation.core.model import heave_acceleration, heave_params
from groundstation.core.types import Telemetry

HEAVE = heave_params(load_vehicle("ardusub_sitl"))
UNKNOWN_N = 6.0
"""A payload change the filter is not told about, N (+ down)."""


def _fly(
    fusion: DepthFusion, with_rate: bool = True, seconds: float = 40.0, seed: int = 2, step_at_s: float | None = None
) -> dict[str, np.ndarray]:
    """100 Hz: the plant (RK2 in 1 ms steps), the force of the previous tick fed to the filter."""
    rng = np.random.default_rng(seed)
    z, w, t = 1.0, 0.0, 0.0
    bias, depth, depth_stamp = 0.0, z, 0.0
    out: dict[str, list[float]] = {"depth_err": [], "rate_err": [], "t": []}
    force_prev = 0.0
    for k in range(int(seconds * 100)):
        unknown = UNKNOWN_N if step_at_s is None or t >= step_at_s else 0.0
        # a controller-like force: holds against the restoring and unknown forces, plus excitation
        force = (
            HEAVE.restoring_n
            - unknown
            + 3.0 * math.sin(0.7 * t)
            + 2.0 * math.sin(2.3 * t)
            - 40.0 * (z - 1.0)
            - 20.0 * w
        )
        if k % 10 == 0:
            depth, depth_stamp = z + rng.uniform(-0.02, 0.02), t
        bias = bias * math.exp(-0.01 / 0.4) + rng.normal(0.0, 0.003 * math.sqrt(1 - math.exp(-0.02 / 0.4)))
        rate = w + bias if with_rate else math.nan
        fusion.observe(
            Telemetry(
                seq=k,
                depth_m=depth,
                depth_stamp_s=depth_stamp,
                vehicle_depth_rate_m_s=rate,
                vehicle_depth_rate_stamp_s=t if with_rate else math.nan,
            ),
            force_prev,
        )
        if t > 5.0:
            out["depth_err"].append(fusion.depth_m - z)
            out["rate_err"].append(fusion.depth_rate_m_s - w)
            out["t"].append(t)
        for _ in range(10):  # the plant over one tick, with this tick's force
            a1 = heave_acceleration(HEAVE, w, force, unknown)
            a2 = heave_acceleration(HEAVE, w + 0.0005 * a1, force, unknown)
            z, w = z + 0.001 * (w + 0.0005 * a1), w + 0.001 * a2
        force_prev, t = force, t + 0.01
    return {k: np.array(v) for k, v in out.items()}


def test_it_estimates_the_unknown_force_and_beats_the_complementary_filter() -> None:
    model = DepthFusion(fusion=FusionParams(mode="model"), heave=HEAVE)
    kf = _fly(model)
    comp = _fly(DepthFusion())
    assert model.kalman is not None and model.kalman.state is not None
    # d is the unknown force: the applied force already holds g_z, so d -> the payload change
    assert model.kalman.state.force_n == pytest.approx(UNKNOWN_N, abs=1.0)
    assert np.std(kf["depth_err"]) < np.std(comp["depth_err"])
    assert np.std(kf["depth_err"]) < 0.004 and np.std(kf["rate_err"]) < 0.005


def test_without_the_vehicle_rate_the_model_carries_the_rate() -> None:
    """Depth readings and the applied force only (the zenoh simulator's case): a usable rate, unlike
    differentiating 10 Hz noisy depth."""
    kf = _fly(DepthFusion(fusion=FusionParams(mode="model"), heave=HEAVE), with_rate=False)
    plain = _fly(DepthFusion(), with_rate=False)
    assert np.std(kf["rate_err"]) < 0.5 * np.std(plain["rate_err"])
    assert np.std(kf["depth_err"]) < np.std(plain["depth_err"])


def test_a_force_step_it_is_not_told_about_is_absorbed() -> None:
    r = _fly(DepthFusion(fusion=FusionParams(mode="model"), heave=HEAVE), step_at_s=20.0)
    after = r["t"] > 25.0
    assert np.max(np.abs(r["depth_err"][after])) < 0.01  # settled 5 s after the step
    assert np.max(np.abs(r["depth_err"])) < 0.03


def test_covariance_stays_symmetric_and_positive() -> None:
    p = HeaveKalmanParams()
    s = initial_state(p, 1.0, 0.0, 0.0, HEAVE.restoring_n)
    for k in range(1, 500):
        s = predict(p, HEAVE, s, 2.0, 0.013 * k)
        if k % 8 == 0:
            s = update_depth(p, s, 1.0, 0.013 * k - 0.005)
    assert np.allclose(s.cov, s.cov.T) and np.all(np.linalg.eigvalsh(s.cov) > 0.0)
    same = predict(p, HEAVE, s, 5.0, s.t_s)  # no time: no change
    assert same is s


def test_readings_are_used_once_and_a_restarted_clock_restarts_it() -> None:
    fusion = DepthFusion(fusion=FusionParams(mode="model"), heave=HEAVE)
    fusion.observe(
        Telemetry(seq=1, depth_m=1.0, depth_stamp_s=10.0, vehicle_depth_rate_m_s=0.0, vehicle_depth_rate_stamp_s=10.0)
    )
    assert fusion.kalman is not None and fusion.kalman.state is not None
    first = fusion.kalman.state
    fusion.observe(
        Telemetry(seq=2, depth_m=1.0, depth_stamp_s=10.0, vehicle_depth_rate_m_s=0.0, vehicle_depth_rate_stamp_s=10.0)
    )
    assert fusion.kalman.state is first  # nothing new
    fusion.observe(Telemetry(seq=3, depth_m=0.5, depth_stamp_s=1.0))  # the vehicle rebooted
    assert fusion.depth_m == 0.5 and fusion.kalman.state.t_s == 1.0


def test_bad_settings_are_refused_with_the_key() -> None:
    with pytest.raises(ValueError, match="force_psd"):
        HeaveKalmanParams(force_psd=0.0)
    with pytest.raises(ValueError, match="nope"):
        fusion_params({"nope": 1.0})
    with pytest.raises(ValueError, match="mode"):
        fusion_from_items(["mode=fancy"])
    with pytest.raises(ValueError, match="KEY=VALUE"):
        fusion_from_items(["model"])
    with pytest.raises(ValueError, match="heave model"):
        DepthFusion(fusion=FusionParams(mode="model"))
    p = fusion_from_items(["mode=model", "force_psd=0.5"])
    assert p.mode == "model" and p.kalman.force_psd == 0.5
    assert isinstance(HeaveKalman(p.kalman, HEAVE), HeaveKalman)


def test_the_command_line_refuses_a_bad_fusion_setting_with_its_key(capsys: pytest.CaptureFixture[str]) -> None:
    """`--fusion` on run and sitl-experiment: one line naming the option and the key, exit 2, before
    anything starts; sitl-experiment without --instance passes its checks (a free instance)."""
    from groundstation.cli import main
    from groundstation.cli.parser import parse

    for argv, key in (
        (["run", "--fusion", "mode=bad", "--no-log"], "mode"),
        (["sitl-experiment", "--fusion", "nope=1"], "nope"),
        (["sitl-experiment", "--fusion", "force_psd=x"], "force_psd"),
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert "argument --fusion" in err and key in err, err
    args, command = parse(["sitl-experiment", "--fusion", "mode=model"])  # checked, the firmware not started
    assert command is not None and command.name == "sitl-experiment"
    assert args.instance is None and args.fusion == ["mode=model"]
