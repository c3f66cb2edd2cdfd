"""Waypoint files kept as float arrays: be at each row's pose at its time, minimum jerk in between.

A waypoint CSV may hold millions of rows (a 23 MB file is about 1.5 M). Built as
``depth_profiles.waypoints`` builds a list of points, it would be a ``Move`` per row:
seconds of interpreter time and hundreds of MB. A ``WaypointTable`` keeps one axis
as two float arrays (times, values) and makes the one ``Move`` it needs when it is
sampled (``Move.sample``: the same quintic, the same move: the whole interval
between two rows, the value held before the first and after the last). So a file
is parsed by numpy's C reader, handed between processes as a few arrays
(``runtime.loading``) and swapped in at once.

``read_waypoint_csv`` reads the file format of ``pose_profiles.load_pose_csv``:
``t_s, z_m[, yaw_rad|yaw_deg][, x_m, y_m][, roll_*, pitch_*]`` named in a header
row; without a header, two columns are (t, depth) and three (t, depth, yaw in rad);
rows starting with ``#`` and blank rows are skipped. A file numpy's reader refuses
is read again row by row, for an error that names the line. Angles go the short
way between consecutive rows (``frames.unwrap``). Units SI (angles rad unless a
column says deg).
"""

from __future__ import annotations

import csv
import io
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from groundstation.control.reference.depth_profiles import Move, TrajectoryError
from groundstation.core.frames import unwrap
from groundstation.core.types import DepthReference

FloatArray = NDArray[np.float64]

COLUMNS: dict[str, int | None] = {
    "t_s": None,
    "z_m": 2,
    "depth_m": 2,
    "x_m": 0,
    "y_m": 1,
    "roll_rad": 3,
    "pitch_rad": 4,
    "yaw_rad": 5,
    "roll_deg": 3,
    "pitch_deg": 4,
    "yaw_deg": 5,
}
"""Column names of a waypoint file and the eta index each gives (``t_s``: the time)."""


@dataclass(frozen=True, eq=False)
class WaypointTable:
    """One axis of a waypoint file: be at ``values[i]`` at ``times_s[i]`` (s), a minimum-jerk move
    over each whole interval; ``values[0]`` before the first time, the last value after the last.

    The sampled trajectory is ``depth_profiles.waypoints`` of the same points (same moves,
    same ``Move.sample``), without an object per row.

    Attributes:
        times_s: strictly increasing times, s (float64, at least one).
        values: the value at each time, m or rad (float64, same length, finite).
        duration_s: nominal length of the run, s.
    """

    times_s: FloatArray
    values: FloatArray
    duration_s: float

    def __post_init__(self) -> None:
        n = len(self.times_s)
        if n == 0 or len(self.values) != n:
            raise TrajectoryError(f"waypoints: {n} times and {len(self.values)} values (need as many, at least one)")
        if not (self.duration_s > 0.0 and math.isfinite(self.duration_s)):
            raise TrajectoryError(f"duration must be finite and > 0 s, got {self.duration_s}")

    @property
    def initial_m(self) -> float:
        """The value before the first waypoint."""
        return float(self.values[0])

    def move_index(self, t_s: float) -> int:
        """Index of the last move started at ``t_s`` (the interval from row i to row i + 1; -1 before
        the first); it may have ended (after the last row, the last move), as ``Trajectory.move_index``."""
        i = int(np.searchsorted(self.times_s, t_s, side="right")) - 1
        return min(i, len(self.times_s) - 2)

    def move(self, i: int) -> Move:
        """The move from row ``i`` to row ``i + 1`` (the one ``sample`` plays over that interval)."""
        t0, t1 = float(self.times_s[i]), float(self.times_s[i + 1])
        return Move(t0, t1 - t0, float(self.values[i]), float(self.values[i + 1]))

    def sample(self, t_s: float) -> DepthReference:
        """Reference (value, rate, acceleration) at ``t_s`` (s)."""
        times, values = self.times_s, self.values
        i = int(np.searchsorted(times, t_s, side="right")) - 1
        if i < 0:
            return DepthReference(float(values[0]))
        if i >= len(times) - 1:
            return DepthReference(float(values[-1]))
        t0, t1, z0, z1 = float(times[i]), float(times[i + 1]), float(values[i]), float(values[i + 1])
        if z1 == z0:
            return DepthReference(z0)
        blend = t1 - t0
        move = Move(t1 - blend, blend, z0, z1)  # as ``waypoints`` places it
        if t_s >= move.end_s:
            return DepthReference(z1)
        return move.sample(t_s)


def read_waypoint_csv(path: str | Path) -> tuple[dict[int, WaypointTable], float]:
    """The axes of a waypoint file (eta index -> table) and its duration (the last time), s.

    Raises:
        TrajectoryError: naming the file, the line and the reason.
    """
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise TrajectoryError(f"{path}: cannot read waypoints: {exc.strerror or exc}") from exc
    names, values = _parse(path, data)
    times = np.ascontiguousarray(values[:, 0])
    steps = np.flatnonzero(~(np.diff(times) > 0.0))
    if steps.size:
        i = int(steps[0])
        t0, t1 = float(times[i]), float(times[i + 1])
        raise TrajectoryError(f"{path}: waypoint {i + 1}: time {t1} s is not after {t0} s")
    duration_s = float(times[-1])
    axes: dict[int, WaypointTable] = {}
    for c, name in enumerate(names[1:], start=1):
        index = COLUMNS[name]
        assert index is not None
        column = values[:, c] * (math.pi / 180.0) if name.endswith("_deg") else values[:, c]
        if index >= 3:
            column = _unwrapped(column)
        try:
            axes[index] = WaypointTable(times, np.ascontiguousarray(column), duration_s)
        except TrajectoryError as exc:
            raise TrajectoryError(f"{path}: {exc}") from None
    return axes, duration_s


def _parse(path: Path, data: bytes) -> tuple[list[str], FloatArray]:
    """(column names, rows x columns) of a waypoint file: numpy's reader when the text is plain
    (``_plain``), else (or when it refuses a row) the csv module, row by row."""
    text = data.decode("utf-8")
    plain = _plain(text)
    lines = None if plain else text.splitlines()
    found = _first_row(text) if lines is None else next(((k, r) for k, r in enumerate(lines) if _is_data(r)), None)
    if found is None:
        raise TrajectoryError(f"{path}: no waypoints (expected rows 't_s, z_m[, yaw_rad, ...]')")
    first, line = found
    row0 = next(csv.reader([line]))
    header = _header(path, row0)
    names = header or (["t_s", "z_m"] if len(row0) == 2 else ["t_s", "z_m", "yaw_rad"][: len(row0)])
    if header is None and len(row0) > 3:
        raise TrajectoryError(f"{path}:1: more than 3 columns need a header naming them (t_s, z_m, yaw_deg, ...)")
    skip = first + 1 if header is not None else first
    values = _fast(data, skip, len(names)) if plain else None
    if values is None:
        body = (lines if lines is not None else text.splitlines())[skip:]
        values = _rows(path, body, len(names), 2 if header is not None else 1)
    if len(values) == 0:
        raise TrajectoryError(f"{path}: no waypoints after the header")
    return names, values


def _plain(text: str) -> bool:
    """Text numpy's reader reads as the csv module does: ASCII, no comment, no quote, lines that end
    in ``\n`` or ``\r\n`` only."""
    return (
        text.isascii()
        and "#" not in text
        and '"' not in text
        and not any(c in text for c in "\x0b\x0c\x1c\x1d\x1e")
        and text.count("\r") == text.count("\r\n")
    )


def _first_row(text: str) -> tuple[int, str] | None:
    """(index, text) of the first line that is data or a header, in a plain text (None: none)."""
    pos, k = 0, 0
    while pos <= len(text):
        end = text.find("\n", pos)
        end = len(text) if end < 0 else end
        line = text[pos:end].removesuffix("\r")
        if _is_data(line):
            return k, line
        pos, k = end + 1, k + 1
    return None


def _is_data(line: str) -> bool:
    """A row that is neither blank nor a comment (as the csv module splits it)."""
    row = next(csv.reader([line]), [])
    return bool(row) and bool("".join(row).strip()) and not row[0].lstrip().startswith("#")


def _fast(data: bytes, skip: int, n: int) -> FloatArray | None:
    """The rows after the first ``skip`` lines by numpy's C reader (None: it refused one, or a value is
    not finite: the row-by-row reading says where)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # a header and no rows: said by the caller
            values = np.loadtxt(
                io.BytesIO(data), delimiter=",", skiprows=skip, dtype=np.float64, ndmin=2, comments=None
            )
    except ValueError:
        return None
    if values.size and values.shape[1] != n:
        return None
    if not np.isfinite(values).all():
        return None
    return values.reshape(-1, n)


def _rows(path: Path, body: list[str], n: int, first_lineno: int) -> FloatArray:
    """The rows one by one (blank and comment rows skipped), or the error naming the line."""
    rows = [r for r in csv.reader(body) if r and "".join(r).strip() and not r[0].lstrip().startswith("#")]
    return np.array([_row(path, k, r, n) for k, r in enumerate(rows, start=first_lineno)], dtype=np.float64)


def _header(path: Path, row: list[str]) -> list[str] | None:
    """The column names of a header row, or None when the first row is data."""
    try:
        [float(x) for x in row]
        return None
    except ValueError:
        pass
    names = [x.strip() for x in row]
    if len(names) == 2 and any(n not in COLUMNS for n in names):
        return ["t_s", "z_m"]  # a (t, depth) file with a header of its own words
    unknown = [n for n in names if n not in COLUMNS]
    if unknown or names[0] != "t_s" or ("z_m" not in names and "depth_m" not in names):
        raise TrajectoryError(
            f"{path}:1: header {','.join(names)!r}: expected t_s, z_m, then any of "
            f"{', '.join(k for k in COLUMNS if k not in ('t_s', 'z_m', 'depth_m'))}"
        )
    if len({COLUMNS[n] for n in names[1:]}) != len(names) - 1:
        raise TrajectoryError(f"{path}:1: header names an axis twice")
    return names


def _row(path: Path, lineno: int, row: list[str], n: int) -> list[float]:
    if len(row) != n:
        raise TrajectoryError(f"{path}:{lineno}: expected {n} columns, got {len(row)}")
    try:
        out = [float(x) for x in row]
    except ValueError:
        raise TrajectoryError(f"{path}:{lineno}: not a number: {','.join(row)!r}") from None
    if not all(math.isfinite(x) for x in out):
        raise TrajectoryError(f"{path}:{lineno}: non-finite value in {','.join(row)!r}")
    return out


def _unwrapped(angles: FloatArray) -> FloatArray:
    """Angles made continuous: each row from the previous one the short way (``frames.unwrap``)."""
    out = angles.tolist()
    for k in range(1, len(out)):
        out[k] = unwrap(out[k - 1], out[k])
    return np.array(out, dtype=np.float64)
