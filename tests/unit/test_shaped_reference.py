"""The loop's reference stage with depth-change limits: holds, nudges, a trajectory's start and its steps,
the pilot's stick and a stop are shaped; a trajectory within the limits is played as it is."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from groundstation.control.reference.player import ReferencePlayer
from groundstation.control.reference.pose_profiles import parse_pose_trajectory
from groundstation.control.reference.shaper import ShaperLimits

LIMITS = ShaperLimits(speed_down_m_s=0.4, speed_up_m_s=0.3, accel_m_s2=0.5, jerk_m_s3=2.0)
DT = 0.01
HERE = (0.0, 0.0, 0.15, 0.0, 0.0, 0.3)


def player(spec: str = "hold", limits: ShaperLimits | None = LIMITS) -> ReferencePlayer:
    p = ReferencePlayer(spec, parse_pose_trajectory(spec), limits)
    p.engage_at(HERE)
    return p


def run(p: ReferencePlayer, seconds: float) -> np.ndarray:
    """(z, z_dot, z_dd) of each tick's depth reference."""
    out = []
    for _ in range(round(seconds / DT)):
        r = p.sample(DT)
        out.append((r.pose[2], r.rate[2], r.accel[2]))
    return np.array(out)


def assert_smooth(track: np.ndarray, lim: ShaperLimits = LIMITS) -> None:
    z, v, a = track.T
    assert v.max() <= lim.speed_down_m_s + 1e-9 and v.min() >= -lim.speed_up_m_s - 1e-9
    assert np.abs(a).max() <= lim.accel_m_s2 + 1e-9
    assert np.abs(np.diff(a)).max() <= lim.jerk_m_s3 * DT * (1 + 1e-9)
    assert np.abs(np.diff(v)).max() <= lim.accel_m_s2 * DT * (1 + 1e-9)
    assert np.abs(np.diff(z)).max() <= max(lim.speed_down_m_s, lim.speed_up_m_s) * DT * (1 + 1e-9)


def test_a_hold_at_another_depth_is_reached_shaped_then_held_exactly() -> None:
    p = player()
    before = run(p, 0.5)
    p.hold(0.65)
    assert p.set_point_m == 0.65  # the set-point is where the change ends
    track = np.vstack([before, run(p, 6.0)])
    assert_smooth(track)
    assert tuple(track[-1]) == (0.65, 0.0, 0.0) and p.following
    assert p.sample(DT) == p.hold_ref and p.hold_ref.pose == (0.0, 0.0, 0.65, 0.0, 0.0, 0.3)


def test_without_limits_a_hold_is_a_step_as_before() -> None:
    p = player(limits=None)
    p.hold(0.65)
    assert p.sample(DT).pose[2] == 0.65


def test_two_nudges_add_up_and_a_nudge_mid_move_continues_from_the_reference() -> None:
    p = player()
    assert p.nudge(2, 0.1) == pytest.approx(0.25)
    first = run(p, 0.4)
    assert 0.15 < first[-1, 0] < 0.25 and first[-1, 1] > 0.0
    assert p.nudge(2, 0.1) == pytest.approx(0.35)  # from where the change was going, not from where it is
    track = np.vstack([first, run(p, 5.0)])
    assert_smooth(track)
    assert track[-1, 0] == pytest.approx(0.35, abs=1e-12) and track[-1, 1] == 0.0


def test_a_hold_trajectory_started_away_from_its_depth_leads_in_shaped_and_its_clock_waits() -> None:
    p = player("hold:1.0:60")
    p.start(HERE)
    assert p.leading_in and p.set_point_m == 1.0
    track = run(p, 4.0)
    assert_smooth(track)
    assert track[0, 0] == 0.15 and tuple(track[-1]) == (1.0, 0.0, 0.0)  # from the depth found, not a step
    arrived = int(np.argmax(track[:, 0] == 1.0))
    assert not p.leading_in and p.following
    assert p.time_s == pytest.approx((len(track) - arrived) * DT)  # the trajectory's time ran from the arrival


def test_the_paper_profile_started_at_the_surface_is_played_as_it_is() -> None:
    shaped, plain = (
        ReferencePlayer("paper", parse_pose_trajectory("paper"), LIMITS),
        ReferencePlayer("paper", parse_pose_trajectory("paper")),
    )
    for p in (shaped, plain):
        p.engage_at((0.0, 0.0, -0.0005, 0.0, 0.0, 0.0))  # a sensor's noise away from its first depth
        p.start((0.0, 0.0, -0.0005, 0.0, 0.0, 0.0))
    for _ in range(7000):
        assert shaped.sample(DT) == plain.sample(DT)  # the same floats: Table I does not move


def test_a_step_in_a_trajectory_file_is_shaped_and_the_rest_of_the_file_is_followed(tmp_path: Path) -> None:
    f = tmp_path / "step.csv"
    f.write_text("t_s,z_m\n0,0.15\n2,0.15\n2.05,0.55\n10,0.55\n20,0.35\n")  # a 0.4 m step over 50 ms
    p = player(str(f))
    p.start(HERE)
    track = run(p, 20.0)
    assert_smooth(track)
    assert track[:, 0].max() <= 0.55 + 1e-12  # no overshoot of the step
    z = track[:, 0]
    assert z[int(9.9 / DT)] == pytest.approx(0.55)  # shaped, it arrived well before the next move
    plain = player(str(f), None)
    plain.start(HERE)
    reference = run(plain, 20.0)
    assert np.array_equal(track[int(10.5 / DT) :], reference[int(10.5 / DT) :])  # the next move as the file says


def test_the_pilots_heave_stick_moves_the_depth_shaped_and_release_holds_where_it_stops() -> None:
    p = player()
    parts = []
    for _ in range(150):
        p.drift((0.0, 0.0, 0.2, 0.0, 0.0, 0.0), DT)
        parts.append(run(p, DT))
    for _ in range(200):
        p.drift((0.0,) * 6, DT)
        parts.append(run(p, DT))
    track = np.vstack(parts)
    assert_smooth(track)
    assert track[140, 1] == pytest.approx(0.2)  # the stick's rate, reached shaped
    assert track[-1, 1] == 0.0 and p.following and p.hold_ref.pose[2] == track[-1, 0]
    assert p.spec == f"hold:{track[-1, 0]:.3f}"


def test_stopping_a_running_trajectory_brakes_instead_of_stepping_the_rate() -> None:
    p = player("hold:2.0:60")
    p.start(HERE)
    moving = run(p, 2.0)
    assert moving[-1, 1] > 0.3
    held = p.stop()
    assert held > moving[-1, 0] and p.set_point_m == held
    track = np.vstack([moving, run(p, 4.0)])
    assert_smooth(track)
    assert tuple(track[-1]) == (held, 0.0, 0.0)


def test_engaging_resets_the_shaped_reference_to_the_pose_found() -> None:
    p = player()
    p.hold(2.0)
    run(p, 1.0)
    p.engage_at((0.0, 0.0, 0.7, 0.0, 0.0, 0.0))
    r = p.sample(DT)
    assert r.pose[2] == 0.7 and r.rate[2] == 0.0 and p.following
