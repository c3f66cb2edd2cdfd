"""Per-axis scoring of a multi-axis run: RMSE of the true pose against the reference, and a figure per axis.

Read from the run log (``runtime.recorder``): depth from ``truth_depth_m`` /
``ref_depth_m``, every other axis from ``truth_<axis>`` / ``ref_<axis>`` (the
simulator's truth, scoring only) and the controller's earth-frame command
``cmd_<axis>``. Angle errors take the short way (``frames.ssa``), so a
reference crossing +-180 deg scores what the vehicle really missed. Units: m
and rad in the metrics; the figures show angles in degrees.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from groundstation.runtime.recorder import read_log

ANGLES = ("roll", "pitch", "yaw")
COLOURS = {"pd": "tab:blue", "rpd": "tab:red", "pid": "tab:green"}


@dataclass(frozen=True)
class AxisSeries:
    """One axis of one run (equal-length arrays, SI)."""

    t_s: np.ndarray
    truth: np.ndarray
    reference: np.ndarray
    error: np.ndarray
    command: np.ndarray


def _columns(axis: str) -> tuple[str, str, str]:
    if axis == "z":
        return "truth_depth_m", "ref_depth_m", "heave_force_cmd_n"
    return f"truth_{axis}", f"ref_{axis}", f"cmd_{axis}"


def axis_series(log: str | Path, axis: str) -> AxisSeries:
    """The ARMED ticks of ``axis`` in a run log.

    Raises:
        ValueError: not a log of this format, or no ARMED tick.
    """
    cols = read_log(log)
    armed = np.array([s == "ARMED" for s in cols["state"]])
    if not armed.any():
        raise ValueError(f"{log}: no ARMED ticks to score")
    truth_c, ref_c, cmd_c = _columns(axis)
    f = {k: np.array([float(v) for v in cols[k]])[armed] for k in ("t_s", truth_c, ref_c, cmd_c)}
    err = f[truth_c] - f[ref_c]
    if axis in ANGLES:
        err = (err + np.pi) % (2.0 * np.pi) - np.pi  # the short way (frames.ssa, vectorised)
    return AxisSeries(f["t_s"] - f["t_s"][0], f[truth_c], f[ref_c], err, f[cmd_c])


def axis_metrics(log: str | Path, axes: tuple[str, ...]) -> dict[str, dict[str, float]]:
    """Per controlled axis: ``rmse`` and ``max_abs_err`` of the true pose (m or rad)."""
    out = {}
    for a in axes:
        e = axis_series(log, a).error
        out[a] = {"rmse": float(np.sqrt(np.mean(e ** 2))), "max_abs_err": float(np.max(np.abs(e)))}
    return out


def plot_axis(runs: Mapping[str, AxisSeries], axis: str, path: str | Path, title: str) -> Path:
    """Three panels for one axis: true value vs reference, error, command; every controller."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    angle = axis in ANGLES
    scale = 180.0 / np.pi if angle else 1.0
    unit = "deg" if angle else "m"
    fig, ax = plt.subplots(3, 1, figsize=(9, 8), sharex=True, constrained_layout=True)
    first = next(iter(runs.values()))
    ref = np.unwrap(first.reference) if angle else first.reference
    ax[0].plot(first.t_s, ref * scale, "k--", lw=1.2, label="reference")
    for name, r in runs.items():
        colour = COLOURS.get(name)
        truth = ref + r.error if angle else r.truth  # an angle drawn the short way round its reference
        ax[0].plot(r.t_s, truth * scale, color=colour, lw=1.0, label=name.upper())
        ax[1].plot(r.t_s, r.error * scale * (1.0 if angle else 1e3), color=colour, lw=0.8, label=name.upper())
        ax[2].plot(r.t_s, r.command, color=colour, lw=0.6, label=name.upper())
    ax[0].set_ylabel(f"{axis} [{unit}]")
    if axis == "z":
        ax[0].invert_yaxis()
    ax[1].set_ylabel(f"error [{'deg' if angle else 'mm'}]")
    ax[2].set_ylabel(f"command [{'N m' if angle else 'N'}]")
    ax[2].set_xlabel("time [s]")
    for a in ax:
        a.grid(True, alpha=0.3)
        a.legend(loc="best", fontsize=8)
    ax[0].set_title(title)
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
