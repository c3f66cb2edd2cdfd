"""Waypoint files as arrays (``control.reference.waypoint_table``): the same trajectory as the moves
``depth_profiles.waypoints`` builds, and numpy's reader giving the row-by-row reading's values."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from groundstation.control.reference.depth_profiles import TrajectoryError, waypoints
from groundstation.control.reference.pose_profiles import load_pose_csv
from groundstation.control.reference.waypoint_table import WaypointTable, _rows, read_waypoint_csv


def test_a_table_samples_exactly_as_the_moves_of_the_same_waypoints() -> None:
    rng = np.random.default_rng(3)
    times = np.cumsum(rng.uniform(0.01, 2.0, 500))
    values = np.round(rng.uniform(0.0, 1.0, 500), 2)
    values[100:110] = 0.5  # a hold over several rows
    moves = waypoints(list(zip(times.tolist(), values.tolist())))
    table = WaypointTable(times, values, float(times[-1]))
    at = np.concatenate(
        [rng.uniform(-1.0, times[-1] + 5.0, 5000), times, np.nextafter(times, -np.inf), np.nextafter(times, np.inf)]
    )
    for t in at.tolist():
        assert table.sample(t) == moves.sample(t), t
    assert table.initial_m == moves.initial_m and table.duration_s == moves.duration_s


def test_numpy_reads_the_values_the_rows_give_and_angles_go_the_short_way(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    n = 2000
    t = np.arange(n) * 0.1
    cols = [c.tolist() for c in (t, rng.uniform(0, 2, n), rng.uniform(-180, 180, n), rng.normal(0, 3, n))]
    text = "t_s,z_m,yaw_deg,x_m\n" + "".join(f"{a!r},{b!r},{c!r},{d!r}\n" for a, b, c, d in zip(*cols))
    f = tmp_path / "wp.csv"
    f.write_text(text)
    axes, duration_s = read_waypoint_csv(f)
    rows = _rows(f, text.splitlines()[1:], 4, 2)  # the row-by-row reading of the same file
    assert duration_s == t[-1] and sorted(axes) == [0, 2, 5]
    assert np.array_equal(axes[2].values, rows[:, 1]) and np.array_equal(axes[0].values, rows[:, 3])
    yaw = axes[5].values
    assert np.all(np.abs(np.diff(yaw)) <= math.pi)  # continuous: each row the short way from the previous
    assert np.allclose(np.mod(yaw - np.radians(rows[:, 2]) + math.pi, 2 * math.pi) - math.pi, 0.0, atol=1e-12)


def test_what_numpy_refuses_is_read_row_by_row_for_the_error_or_the_values(tmp_path: Path) -> None:
    f = tmp_path / "odd.csv"
    f.write_text('t_s,z_m\n# a comment\n0,"0.3"\n\n10,0.5\n')  # a quoted number and a comment: the csv module's
    traj = load_pose_csv(f)
    assert traj.depth.sample(0.0).depth_m == 0.3 and traj.depth.sample(10.0).depth_m == 0.5
    for ending in ("\r\n", "\r"):  # Windows and old Mac line ends: the same waypoints
        f.write_bytes(ending.join(["t_s,z_m", "", "0,0.3", "10,0.5", ""]).encode())
        assert load_pose_csv(f).depth.sample(10.0).depth_m == 0.5 and load_pose_csv(f).duration_s == 10.0
    for text, message in (
        ("t_s,z_m\n0,0.3\n1,inf\n", r"odd\.csv:3: non-finite"),
        ("t_s,z_m\n0,0.3\n1,0.4,0.5\n", r"odd\.csv:3: expected 2 columns"),
        ("t_s,z_m\n", r"no waypoints after the header"),
        ("# nothing\n\n", r"no waypoints \(expected"),
        ("0,0.3\n", r"duration must be finite and > 0"),
    ):
        f.write_text(text)
        with pytest.raises(TrajectoryError, match=message):
            load_pose_csv(f)
