"""``groundstation identify``: fly an excitation, fit a one-axis model, write a preset overlay.

Two steps that also work alone, on the heave axis (default) or the yaw axis (``--axis yaw``):

- ``identify --fly [run options]``: writes the excitation profile
  (``identify_excitation``: a depth profile; for yaw, heading turns with depth held,
  flown with ``--axes z,yaw``) beside the log and flies it with the ``run``
  machinery under PD (armed, FAILSAFE and the depth envelope active), then
  fits the recorded run unless ``--no-fit``;
- ``identify LOG --vehicle BASE``: fits a recorded run — our CSV, or (heave) a MAVLink
  ``.tlog`` rebuilt from the vehicle's own messages (``identify_tlog``) — (``identify_fit``)
  and writes the overlay (``identify_preset``) and a fit-quality figure
  (measured vs predicted position, and the residual).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from groundstation.config.load import ConfigError, load_vehicle
from groundstation.core.params import VehicleParams
from groundstation.core.thruster import thrust_from_command
from groundstation.core.types import parse_axes
from groundstation.identify.excitation import (
    ExcitationSpec,
    YawExcitationSpec,
    write_excitation_csv,
    write_yaw_excitation_csv,
)
from groundstation.identify.fit import AXIS_SPECS, HEAVE, YAW, AxisData, AxisFit, IdentifyError, fit_axis
from groundstation.identify.preset_overlay import overlay_toml, write_overlay
from groundstation.identify.tlog_heave import load_tlog_heave_data, load_tlog_yaw_data
from groundstation.logs.readers import read_run


def _armed_columns(log: str | Path, params: VehicleParams, needed: tuple[str, ...]) -> dict[str, np.ndarray]:
    """The ``needed`` columns and the thruster commands of a run log's ARMED ticks, as float arrays.

    Raises:
        IdentifyError: not a run log, a log of another vehicle (thruster count), or no armed ticks.
    """
    try:
        cols = read_run(log)  # .csv, .mcap or a MAVLink run's .tlog
    except (OSError, ValueError) as err:
        raise IdentifyError("log", f"{log}: {err}") from None
    missing = [c for c in (*needed, "state") if c not in cols]
    if missing:
        raise IdentifyError("log", f"{log}: not a run log of this ground station (missing {', '.join(missing)})")
    cmd = [c for c in cols if c.startswith("cmd_")]
    if len(cmd) != params.n_thrusters:
        raise IdentifyError(
            "log",
            f"{log}: recorded with {len(cmd)} thrusters, but {params.name} has "
            f"{params.n_thrusters}: a log of another vehicle?",
        )
    armed = np.array([s == "ARMED" for s in cols["state"]], dtype=bool)
    if not armed.any():
        raise IdentifyError("log", f"{log}: no ARMED ticks")
    try:
        return {k: np.array([float(v) for v in cols[k]], dtype=float)[armed] for k in (*needed, *cmd)}
    except ValueError as err:
        raise IdentifyError("log", f"{log}: corrupt value: {err}") from None


def load_heave_data(log: str | Path, params: VehicleParams) -> AxisData:
    """The ARMED ticks of a run log as heave ``AxisData`` (measured depth, the allocation's earth heave force)."""
    a = _armed_columns(log, params, ("t_s", "depth_meas_m", "heave_force_alloc_n"))
    return AxisData(a["t_s"], a["depth_meas_m"], a["heave_force_alloc_n"], params.thruster.time_constant_s, HEAVE)


def load_yaw_data(log: str | Path, params: VehicleParams) -> AxisData:
    """The ARMED ticks of a run log as yaw ``AxisData``: the AHRS heading (unwrapped, rad) and the
    body yaw moment N the thrusters were commanded to make (allocation row N times each thruster's
    thrust through the preset curve, N m); at level attitude that is the earth yaw moment."""
    a = _armed_columns(log, params, ("t_s", "yaw_rad"))
    cmds = np.column_stack([a[f"cmd_{i}"] for i in range(params.n_thrusters)])
    thrust = np.vectorize(lambda u: thrust_from_command(params.thruster, float(u)))(cmds)
    moment = thrust @ np.asarray(params.allocation[5], dtype=float)
    return AxisData(a["t_s"], np.unwrap(a["yaw_rad"]), moment, params.thruster.time_constant_s, YAW)


def plot_fit(data: AxisData, fit: AxisFit, path: Path, title: str) -> Path:
    """Measured vs predicted position and the residual, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    heave = fit.axis is HEAVE
    scale, label, res_label = (
        (1.0, "depth z, m (down)", "measured - model, mm")
        if heave
        else (180.0 / np.pi, "heading, deg (unwrapped)", "measured - model, deg")
    )
    t = data.t_s - data.t_s[0]
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(10, 6))
    ax1.plot(t, data.position * scale, lw=0.8, label="measured")
    ax1.plot(t, fit.predicted_position * scale, lw=0.8, label="model (per window)")
    if heave:
        ax1.invert_yaxis()
    ax1.set_ylabel(label)
    ax1.legend(loc="best")
    ax1.set_title(title)
    ax2.plot(t, (data.position - fit.predicted_position) * (1000.0 if heave else scale), lw=0.6)
    ax2.set_ylabel(res_label)
    ax2.set_xlabel("time, s")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def load_axis_data(log: str | Path, base: VehicleParams, axis: str, esc_zone_us: int = 0) -> AxisData:
    """The samples of ``axis`` from a run log (CSV or MCAP: the loop's records) or a ``.tlog``: there the
    vehicle's own messages (``identify_tlog``), the thrust its ESCs were given, not the loop's commanded
    force or moment (which a ``.tlog`` of ours also carries, see ``logs.readers``)."""
    if Path(log).suffix == ".tlog":
        if axis == "yaw":
            return load_tlog_yaw_data(log, base, esc_zone_us=esc_zone_us)
        return load_tlog_heave_data(log, base, esc_zone_us=esc_zone_us)
    return load_heave_data(log, base) if axis == "heave" else load_yaw_data(log, base)


def identify_log(
    log: str | Path,
    vehicle: str,
    out: str | Path | None,
    keep_untrusted: bool = False,
    min_depth_m: float = 0.3,
    esc_zone_us: int = 0,
    axis: str = "heave",
) -> tuple[AxisFit, Path, Path]:
    """Fit a log (a run CSV, or a MAVLink ``.tlog``) on ``axis``, write the overlay and the figure;
    returns (fit, overlay path, figure path)."""
    if axis not in AXIS_SPECS:
        raise IdentifyError(axis, f"unknown axis (choose from {', '.join(AXIS_SPECS)})")
    base = load_vehicle(vehicle)
    data = load_axis_data(log, base, axis, esc_zone_us)
    fit = fit_axis(data, min_depth_m=min_depth_m)
    out_path = Path(out) if out else Path(log).with_suffix(".identified.toml")
    text = overlay_toml(fit, vehicle, base, str(log), keep_untrusted=keep_untrusted)
    write_overlay(out_path, text)
    figure = plot_fit(data, fit, out_path.with_suffix(".png"), f"{Path(log).name}: {axis} fit")
    return fit, out_path, figure


def format_fit(fit: AxisFit) -> str:
    """The estimates as a table, untrusted ones flagged."""
    lines = [f"{'parameter':<32}{'value':>12}{'stderr':>11}  {'95 % interval':<24} unit"]
    for e in fit.estimates.values():
        lo, hi = e.interval
        flag = "" if e.trusted else "   UNTRUSTED: interval too wide"
        lines.append(
            f"{e.name:<32}{e.value:>12.5g}{e.stderr:>11.3g}  [{lo:.5g}, {hi:.5g}]".ljust(79) + f" {e.unit}{flag}"
        )
    if fit.axis is HEAVE:
        lines.append(f"residual RMS {fit.residual_rms * 1000:.2f} mm over {fit.excitation.duration_s:.0f} s")
    else:
        lines.append(f"residual RMS {np.degrees(fit.residual_rms):.3f} deg over {fit.excitation.duration_s:.0f} s")
    return "\n".join(lines)


def excitation_spec(args: argparse.Namespace) -> ExcitationSpec:
    """The heave excitation bounds from the command line."""
    return ExcitationSpec(min_depth_m=args.min_depth, max_depth_m=args.max_depth, max_speed_m_s=args.max_speed)


def yaw_excitation_spec(args: argparse.Namespace) -> YawExcitationSpec:
    """The yaw excitation from the command line (depth held at the middle of the depth range)."""
    return YawExcitationSpec(
        depth_m=0.5 * (args.min_depth + args.max_depth), center_deg=args.yaw_center, max_rate_deg_s=args.max_yaw_rate
    )


def fly(args: argparse.Namespace, run: Callable[[argparse.Namespace], int]) -> tuple[int, Path]:
    """Fly the excitation with the ``run`` entry point; returns (exit code, the log to fit).

    Over MAVLink the heave log to fit is the ``.tlog``: it holds the thrust the vehicle's ESCs were
    given (SERVO_OUTPUT_RAW), after the autopilot's input scaling and mixing, which the run CSV's
    commanded force does not (a CSV fit of a run over our simulator's ArduSub face did not converge).
    """
    log = Path(args.log) if args.log else Path("runs") / f"identify-{args.axis}-{args.id}.csv"
    if not log.suffix:  # as ``run --log PATH`` names it: PATH.csv
        log = log.with_suffix(".csv")
    log.parent.mkdir(parents=True, exist_ok=True)
    profile = log.with_suffix(".excitation.csv")
    if args.axis == "yaw":
        duration = write_yaw_excitation_csv(str(profile), yaw_excitation_spec(args))
        axes = "z,yaw"
    else:
        duration = write_excitation_csv(str(profile), excitation_spec(args))
        axes = "z"
    run_args = argparse.Namespace(
        **{
            **vars(args),
            "trajectory": str(profile),
            "controller": "pd",
            "arm": True,
            "duration": duration,
            "log": str(log),
            "no_log": False,
            "axes": parse_axes(axes),
            "reference_limits": None,  # the excitation is flown as designed (its own speed limit), not shaped
            "shape_depth_changes": False,
        }
    )
    if getattr(args, "flight", None) is not None:  # the header says the excitation chose the axes
        run_args.flight = replace(args.flight, axes=axes, sources={**args.flight.sources, "axes": "the excitation"})
    from drivers.zenoh.session import DEFAULT_LOOP_ENDPOINT
    from groundstation.analysis.progress import FollowLoop

    with FollowLoop("identify flight", args.id, list(args.listen or [DEFAULT_LOOP_ENDPOINT]), duration):
        code = run(run_args)
    if args.axis == "heave" and str(getattr(args, "link", "zenoh")).startswith("mavlink:"):
        return code, Path(args.tlog) if getattr(args, "tlog", None) else log.with_suffix(".tlog")
    return code, log


def run_from_args(args: argparse.Namespace, run: Callable[[argparse.Namespace], int]) -> int:
    """CLI entry: ``--fly`` (and fit), or fit ``LOG``. Returns an exit code."""
    try:
        if args.fly:
            (yaw_excitation_spec(args) if args.axis == "yaw" else excitation_spec(args)).validate()
            code, log = fly(args, run)
            if code != 0 or args.no_fit:
                return code
        elif args.log_file:
            log = Path(args.log_file)
        else:
            print("groundstation identify: give LOG to fit, or --fly to fly an excitation", file=sys.stderr)
            return 2
        fit, out_path, figure = identify_log(
            log, args.vehicle.name, args.out, args.keep_untrusted, args.fit_min_depth, args.esc_zone_us, args.axis
        )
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
