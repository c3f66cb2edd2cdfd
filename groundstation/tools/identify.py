"""``groundstation identify``: fly an excitation, fit the heave model, write a preset overlay.

Two steps that also work alone:

- ``identify --fly [run options]``: writes the excitation profile
  (``identify_excitation``) beside the log and flies it with the ``run``
  machinery under PD (armed, FAILSAFE and the depth envelope active), then
  fits the recorded run unless ``--no-fit``;
- ``identify LOG --vehicle BASE``: fits a recorded run (``identify_fit``)
  and writes the overlay (``identify_preset``) and a fit-quality figure
  (measured vs predicted depth, and the residual).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from groundstation.config.load import ConfigError, load_vehicle
from groundstation.core.params import VehicleParams
from groundstation.tools.logs import read_run
from groundstation.tools.identify_excitation import ExcitationSpec, write_excitation_csv
from groundstation.tools.identify_fit import HeaveData, HeaveFit, IdentifyError, fit_heave
from groundstation.tools.identify_preset import overlay_toml, write_overlay

_COLUMNS = ("t_s", "depth_meas_m", "heave_force_alloc_n")


def load_heave_data(log: str | Path, params: VehicleParams) -> HeaveData:
    """The ARMED ticks of a run log as ``HeaveData`` for ``params``' thrusters.

    Raises:
        IdentifyError: not a run log, a log of another vehicle (thruster count), or no armed ticks.
    """
    try:
        cols = read_run(log)  # .csv, .mcap or a MAVLink run's .tlog
    except (OSError, ValueError) as err:
        raise IdentifyError("log", f"{log}: {err}") from None
    missing = [c for c in (*_COLUMNS, "state") if c not in cols]
    if missing:
        raise IdentifyError("log", f"{log}: not a run log of this ground station (missing {', '.join(missing)})")
    n_cmd = sum(1 for c in cols if c.startswith("cmd_"))
    if n_cmd != params.n_thrusters:
        raise IdentifyError("log", f"{log}: recorded with {n_cmd} thrusters, but {params.name} has "
                                   f"{params.n_thrusters}: a log of another vehicle?")
    armed = np.array([s == "ARMED" for s in cols["state"]], dtype=bool)
    if not armed.any():
        raise IdentifyError("log", f"{log}: no ARMED ticks")
    try:
        arrays = {k: np.array([float(v) for v in cols[k]], dtype=float)[armed] for k in _COLUMNS}
    except ValueError as err:
        raise IdentifyError("log", f"{log}: corrupt value: {err}") from None
    return HeaveData(arrays["t_s"], arrays["depth_meas_m"], arrays["heave_force_alloc_n"],
                     params.thruster.time_constant_s)


def plot_fit(data: HeaveData, fit: HeaveFit, path: Path, title: str) -> Path:
    """Measured vs predicted depth and the residual, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = data.t_s - data.t_s[0]
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(10, 6))
    ax1.plot(t, data.depth_m, lw=0.8, label="measured")
    ax1.plot(t, fit.predicted_depth_m, lw=0.8, label="model (per window)")
    ax1.invert_yaxis()
    ax1.set_ylabel("depth z, m (down)")
    ax1.legend(loc="best")
    ax1.set_title(title)
    ax2.plot(t, (data.depth_m - fit.predicted_depth_m) * 1000.0, lw=0.6)
    ax2.set_ylabel("measured - model, mm")
    ax2.set_xlabel("time, s")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def identify_log(log: str | Path, vehicle: str, out: str | Path | None, keep_untrusted: bool = False,
                 min_depth_m: float = 0.3) -> tuple[HeaveFit, Path, Path]:
    """Fit a log, write the overlay and the figure; returns (fit, overlay path, figure path)."""
    base = load_vehicle(vehicle)
    data = load_heave_data(log, base)
    fit = fit_heave(data, min_depth_m=min_depth_m)
    out_path = Path(out) if out else Path(log).with_suffix(".identified.toml")
    text = overlay_toml(fit, vehicle, base, str(log), keep_untrusted=keep_untrusted)
    write_overlay(out_path, text)
    figure = plot_fit(data, fit, out_path.with_suffix(".png"), f"{Path(log).name}: heave fit")
    return fit, out_path, figure


def format_fit(fit: HeaveFit) -> str:
    """The estimates as a table, untrusted ones flagged."""
    lines = [f"{'parameter':<28}{'value':>12}{'stderr':>11}  {'95 % interval':<24} unit"]
    for e in fit.estimates.values():
        lo, hi = e.interval
        flag = "" if e.trusted else "   UNTRUSTED: interval too wide"
        lines.append(f"{e.name:<28}{e.value:>12.5g}{e.stderr:>11.3g}  [{lo:.5g}, {hi:.5g}]".ljust(75)
                     + f" {e.unit}{flag}")
    lines.append(f"residual RMS {fit.residual_rms_m * 1000:.2f} mm over {fit.excitation.duration_s:.0f} s")
    return "\n".join(lines)


def excitation_spec(args: argparse.Namespace) -> ExcitationSpec:
    """The excitation bounds from the command line."""
    return ExcitationSpec(min_depth_m=args.min_depth, max_depth_m=args.max_depth, max_speed_m_s=args.max_speed)


def fly(args: argparse.Namespace, run: Callable[[argparse.Namespace], int]) -> tuple[int, Path]:
    """Fly the excitation with the ``run`` entry point; returns (exit code, log path)."""
    spec = excitation_spec(args)
    log = Path(args.log) if args.log else Path("runs") / f"identify-{args.id}.csv"
    log.parent.mkdir(parents=True, exist_ok=True)
    profile = log.with_suffix(".excitation.csv")
    duration = write_excitation_csv(str(profile), spec)
    run_args = argparse.Namespace(**{**vars(args), "trajectory": str(profile), "controller": "pd", "arm": True,
                                     "duration": duration, "log": str(log), "no_log": False})
    from drivers.zenoh_session import DEFAULT_LOOP_ENDPOINT
    from groundstation.tools.progress import FollowLoop

    with FollowLoop("identify flight", args.id, list(args.listen or [DEFAULT_LOOP_ENDPOINT]), duration):
        return run(run_args), log


def run_from_args(args: argparse.Namespace, run: Callable[[argparse.Namespace], int]) -> int:
    """CLI entry: ``--fly`` (and fit), or fit ``LOG``. Returns an exit code."""
    try:
        if args.fly:
            excitation_spec(args).validate()
            code, log = fly(args, run)
            if code != 0 or args.no_fit:
                return code
        elif args.log_file:
            log = Path(args.log_file)
        else:
            print("groundstation identify: give LOG to fit, or --fly to fly an excitation", file=sys.stderr)
            return 2
        fit, out_path, figure = identify_log(log, args.vehicle, args.out, args.keep_untrusted, args.fit_min_depth)
    except (IdentifyError, ConfigError, ValueError) as err:
        print(f"groundstation identify: {err}", file=sys.stderr)
        return 2
    print(format_fit(fit))
    untrusted = fit.untrusted()
    if untrusted:
        kept = "written anyway (--keep-untrusted)" if args.keep_untrusted else "the base's values kept"
        print(f"warning: too uncertain to trust: {', '.join(untrusted)}; {kept}", file=sys.stderr)
    print(f"preset overlay: {out_path}  (use --vehicle {out_path})")
    print(f"figure: {figure}")
    return 0
