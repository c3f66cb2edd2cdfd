"""``groundstation report LOG``: RMSE, maximum error, control effort and a figure."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from groundstation.figures import RunSeries, plot_runs
from groundstation.metrics import RunMetrics, compute_metrics
from groundstation.recorder import read_log


def _floats(cols: dict[str, list[str]], name: str) -> np.ndarray:
    return np.array([float(v) for v in cols[name]], dtype=float)


def analyse_log(path: str | Path) -> tuple[RunMetrics, RunSeries, str]:
    """Metrics and series of the ARMED part of a recorded run, and its controller(s)."""
    cols = read_log(path)
    armed = np.array([s == "ARMED" for s in cols["state"]])
    if not armed.any():
        raise ValueError(f"{path}: no ARMED ticks to analyse")
    t = _floats(cols, "t_s")[armed]
    depth = _floats(cols, "depth_meas_m")[armed]
    ref = _floats(cols, "ref_depth_m")[armed]
    rate = _floats(cols, "ref_depth_rate_m_s")[armed]
    force = _floats(cols, "heave_force_cmd_n")[armed]
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.01
    names = sorted({c for c, a in zip(cols["controller"], armed) if a})
    return compute_metrics(depth, ref, rate, force, dt), RunSeries(t, depth, ref, force), "+".join(names)


def run_from_args(args: argparse.Namespace) -> int:
    """Print the metrics of a log as JSON and write ``<log>.png``."""
    try:
        metrics, series, controller = analyse_log(args.log)
    except (OSError, ValueError, KeyError) as err:
        print(f"groundstation report: {err}", file=sys.stderr)
        return 2
    out_dir = Path(args.out) if args.out else Path(args.log).parent
    figure = plot_runs({controller: series}, out_dir / (Path(args.log).stem + ".png"),
                       f"{Path(args.log).name}: {controller}")
    print(json.dumps({"log": str(args.log), "controller": controller, **metrics.as_dict(),
                      "figure": str(figure)}, indent=2))
    return 0
