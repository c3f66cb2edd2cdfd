"""One scored run of the experiment: a controller flies the paper's profile against the simulator.

A ``RunSpec`` says everything a run depends on (vehicle, scenario and its
dotted-key overrides, controller and gains, seed, rate, duration, the loop's
rate estimator); ``fly`` flies it and returns a ``RunResult`` of metrics, with
the time series kept in memory (for figures) and optionally a per-tick CSV log.

Two transports, the same run sample for sample:

* ``inproc`` (default): the shipped ``Simulation`` in this process behind the
  ``VehicleLink`` interface (``sim_vehicle.inproc.InProcessLink``), in
  simulated time; no sockets.
* ``zenoh``: a ``sim-vehicle --lockstep`` process and the loop over zenoh, as
  on a real deployment.

Both come from ``transports.open_case``; ``fly`` flies several runs (one per
controller) against one simulated vehicle, reset with the seed before each.

Scoring (``score``): the ARMED ticks, against the simulator's *true* depth
(``rmse_z_m``) and the measured depth the controller saw (``rmse_z_meas_m``),
plus the thrust metrics of ``metrics.thrust_metrics``.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from groundstation.analysis.figures import RunSeries
from groundstation.analysis.metrics import compute_metrics, thrust_metrics
from groundstation.config.gains import controller_factory
from groundstation.config.load import load_vehicle
from groundstation.config.reference import reference_limits
from groundstation.control.estimation.depth_rate import DifferentiatorParams
from groundstation.core.params import VehicleParams
from groundstation.core.thruster import thrust_from_command
from groundstation.core.types import AXES, HEAVE_ONLY, AxisSet, parse_axes
from groundstation.logs.csv_recorder import Recorder
from groundstation.logs.tick_record import TickRecord
from groundstation.runtime.loop import ControlLoop, LoopConfig

DEFAULT_DURATION_S = 70.0
"""The paper's profile: surface -> 0.3 m, hold, -> 0.2 m, hold; 70 s."""

TRANSPORTS = ("inproc", "zenoh")


@dataclass(frozen=True)
class RunSpec:
    """Everything one run depends on (picklable: it crosses to worker processes).

    Attributes:
        vehicle: preset name or TOML path.
        case: scenario name or TOML path.
        controller: registered controller name.
        seed: the simulator's seed (sensor noise, currents, biases).
        gains: the controller's gains over the vehicle's shipped ones (tuned gains, or {}).
        overrides: dotted-key scenario overrides, e.g. (("mismatch.thrust_scale", 0.8),).
        estimator: the loop's rate estimator (``DifferentiatorParams`` fields) over its defaults.
        rate_hz: control rate, Hz.
        duration_s: loop time flown, s.
        axes: the closed-loop axes ("z": the paper's experiment; "z,yaw" ...).
        trajectory: the reference (``pose_reference.parse_pose_trajectory``).
        turn_rate_deg_s: peak yaw rate of its heading turns, deg/s.
        sensors: dotted-key scenario overrides of the vehicle's sensor fit, applied under
            ``overrides`` and not part of the case's name (e.g. the accelerometer on for every
            case of a study: (("sensors.accelerometer.enabled", True),)).
    """

    vehicle: str
    case: str
    controller: str
    seed: int
    gains: Mapping[str, Any] = field(default_factory=dict)
    overrides: tuple[tuple[str, Any], ...] = ()
    estimator: Mapping[str, Any] = field(default_factory=dict)
    rate_hz: float = 100.0
    duration_s: float = DEFAULT_DURATION_S
    axes: str = "z"
    trajectory: str = "paper"
    turn_rate_deg_s: float = 10.0
    sensors: tuple[tuple[str, Any], ...] = ()

    @property
    def label(self) -> str:
        """Short name for progress lines and errors."""
        return f"{Path(self.vehicle).stem}/{case_key(self.case, self.overrides)}/{self.controller}/s{self.seed}"


def case_key(case: str, overrides: Sequence[tuple[str, Any]]) -> str:
    """The name a case has in results: ``waves``, or ``waves@disturbance[0].amplitude=2`` for a sweep point."""
    name = Path(case).stem
    if not overrides:
        return name
    return name + "@" + ",".join(f"{k}={_fmt(v)}" for k, v in overrides)


def _fmt(v: Any) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)


@dataclass
class RunResult:
    """What one run gave.

    Attributes:
        spec: the run.
        metrics: JSON-ready metrics (``metrics.RunMetrics`` fields, ``rmse_z_meas_m``, thrust metrics,
            ``ticks``, ``missed_ticks``); a run that left ARMED has only ``failed`` (why) and the counts.
        series: the ARMED part for figures (None when not kept).
        log: the CSV log written, if any.
    """

    spec: RunSpec
    metrics: dict[str, Any]
    series: RunSeries | None = None
    log: Path | None = None


class TickSink:
    """Keeps what scoring needs of every tick in memory (the loop's ``recorder`` interface).

    With ``csv`` it also writes the usual per-tick log through ``Recorder``.
    """

    def __init__(self, n_thrusters: int, csv: Path | None = None, axes: AxisSet = HEAVE_ONLY) -> None:
        self.rows: list[tuple[float, ...]] = []
        self.commands: list[tuple[float, ...]] = []
        self.axes = axes
        self.poses: list[tuple[tuple[float, ...], tuple[float, ...]]] = []  # (true, reference), multi-axis only
        self._csv = Recorder(csv, n_thrusters) if csv is not None else None
        self.path = str(csv) if csv is not None else "(memory)"

    def write_tick(self, r: TickRecord) -> None:
        """Every tick to the CSV log (if any); the ARMED ones kept for scoring."""
        if self._csv is not None:
            self._csv.write_tick(r)
        if r.state != "ARMED":
            return
        t = r.telemetry
        self.rows.append(
            (
                r.t_s,
                r.truth_depth_m,
                r.reference.depth_m,
                r.reference.depth_rate_m_s,
                t.depth_m if t is not None else math.nan,
                r.heave_force_cmd_n,
            )
        )
        self.commands.append(r.command.commands)
        if self.axes != HEAVE_ONLY:
            self.poses.append((r.truth_pose, r.reference.pose))

    def close(self) -> None:
        if self._csv is not None:
            self._csv.close()


def score(sink: TickSink, params: VehicleParams, rate_hz: float) -> tuple[dict[str, Any], RunSeries]:
    """Metrics of the ARMED ticks against true and measured depth, and the series for a figure."""
    if not sink.rows:
        raise RuntimeError("no ARMED tick to score")
    a = np.asarray(sink.rows, dtype=float)
    t, truth, ref, ref_rate, meas, force = a.T
    dt = 1.0 / rate_hz
    record = compute_metrics(truth, ref, ref_rate, force, dt).as_dict()
    record["rmse_z_meas_m"] = compute_metrics(meas, ref, ref_rate, force, dt).rmse_z_m
    tp = params.thruster
    thrust = np.array([[thrust_from_command(tp, u) for u in cmd] for cmd in sink.commands], dtype=float)
    record.update(thrust_metrics(force, thrust, dt))
    if sink.axes != HEAVE_ONLY:
        record.update(axis_rmse(sink.poses, sink.axes))
    return record, RunSeries(t - t[0], truth, ref, force)


AXIS_METRICS = {
    "x": "rmse_x_m",
    "y": "rmse_y_m",
    "roll": "rmse_roll_rad",
    "pitch": "rmse_pitch_rad",
    "yaw": "rmse_yaw_rad",
}
"""The per-axis RMSE a multi-axis run adds (true pose against the reference; depth keeps ``rmse_z_m``)."""


def axis_rmse(poses: Sequence[tuple[Sequence[float], Sequence[float]]], axes: AxisSet) -> dict[str, float]:
    """RMSE of the true pose against the reference on each controlled axis but depth (angles the short way)."""
    a = np.asarray(poses, dtype=float)  # (n, 2, 6)
    err = a[:, 0, :] - a[:, 1, :]
    err[:, 3:] = (err[:, 3:] + np.pi) % (2.0 * np.pi) - np.pi  # frames.ssa, vectorised
    return {
        AXIS_METRICS[name]: float(np.sqrt(np.mean(err[:, AXES.index(name)] ** 2)))
        for name in axes
        if name in AXIS_METRICS
    }


def _controller_factory(spec: RunSpec, params: VehicleParams) -> tuple[Any, tuple[str, ...]]:
    """The registry factory with the run's gains over the vehicle's shipped ones for its controller."""
    make, names = controller_factory(params, spec.vehicle, None)
    tuned = dict(spec.gains)

    def build(name: str, overrides: Mapping[str, Any] | None = None, axes: Any = HEAVE_ONLY) -> Any:
        return make(name, {**tuned, **(overrides or {})} if name == spec.controller else overrides, axes)

    build(spec.controller, None, parse_axes(spec.axes))  # refuse bad gains or axes before flying
    return build, names


def _loop_config(spec: RunSpec, names: tuple[str, ...], params: VehicleParams, vehicle_id: str) -> LoopConfig:
    return LoopConfig(
        rate_hz=spec.rate_hz,
        lockstep=True,
        controller=spec.controller,
        controllers=names,
        trajectory=spec.trajectory,
        vehicle_id=vehicle_id,
        vehicle_name=params.name,
        axes=spec.axes,
        turn_rate_deg_s=spec.turn_rate_deg_s,
        estimator=replace(DifferentiatorParams(), **dict(spec.estimator)),
        reference_limits=reference_limits(spec.vehicle, params),
    )


def load_case(case: str, overrides: Sequence[tuple[str, Any]] = ()) -> Any:
    """The scenario of ``case`` with its dotted-key overrides (validated like a file)."""
    from sim_vehicle.scenario import load_scenario

    return load_scenario(case, dict(overrides))


def _fly_loop(
    spec: RunSpec,
    params: VehicleParams,
    link: Any,
    first_seq: int,
    truth: Any,
    clock: Any,
    vehicle_id: str,
    log: Path | None,
    truth_pose: Any = None,
) -> tuple[TickSink, Any, str | None]:
    """Arm when the first sample after the reset is there, fly the profile.

    Returns:
        The ticks, the loop's summary and why the run failed (None: it stayed ARMED to the end).

    Raises:
        RuntimeError: the simulator did not answer or the loop could not arm.
    """
    make, names = _controller_factory(spec, params)
    sink = TickSink(params.n_thrusters, log, parse_axes(spec.axes))
    kwargs = {"clock": clock} if clock is not None else {}
    try:
        loop = ControlLoop(
            link,
            params,
            make,
            _loop_config(spec, names, params, vehicle_id),
            recorder=sink,
            truth_depth=truth,
            truth_pose=truth_pose,
            **kwargs,
        )
        if not loop.expect_lockstep_sample(first_seq):
            raise RuntimeError(f"{spec.label}: the simulator's first sample after reset never came")
        ok, reason = loop.arm_when_ready(timeout_s=10.0)
        if not ok:
            raise RuntimeError(f"{spec.label}: could not arm: {reason}")
        summary = loop.run(spec.duration_s)
        loop.finish()
    finally:
        sink.close()
    failed = None
    if summary.final_state != "ARMED" or loop.failsafe_count:
        failed = f"left ARMED during the run ({loop.safety.reason})"
    return sink, summary, failed


def _result(
    spec: RunSpec,
    params: VehicleParams,
    sink: TickSink,
    summary: Any,
    failed: str | None,
    log: Path | None,
    keep_series: bool,
) -> RunResult:
    """The scored run; a failed one (it left ARMED: FAILSAFE, envelope) has no metrics but its reason."""
    if failed is not None:
        return RunResult(spec, {"failed": failed, "ticks": summary.ticks, "missed_ticks": summary.missed}, None, log)
    metrics, series = score(sink, params, spec.rate_hz)
    metrics.update(ticks=summary.ticks, missed_ticks=summary.missed)
    return RunResult(spec, metrics, series if keep_series else None, log)


def fly(
    specs: Sequence[RunSpec],
    transport: str = "inproc",
    logs: Mapping[str, Path | None] | None = None,
    keep_series: bool = False,
) -> list[RunResult]:
    """Fly runs that share vehicle, case, overrides and seed against one simulated vehicle.

    Args:
        specs: the runs (typically one per controller).
        transport: "inproc" or "zenoh" (``transports.open_case``); the same results either way.
        logs: per controller, a CSV log to write.
        keep_series: keep the time series in the results (for figures).
    """
    from groundstation.analysis.transports import open_case

    first = specs[0]
    if any(
        (s.vehicle, s.case, s.overrides, s.sensors, s.seed)
        != (first.vehicle, first.case, first.overrides, first.sensors, first.seed)
        for s in specs
    ):
        raise ValueError("fly: the runs must share vehicle, case, overrides, sensors and seed")
    params = load_vehicle(first.vehicle)
    vid = f"exp-{os.getpid()}-{first.seed}"
    out: list[RunResult] = []
    scenario_overrides = {**dict(first.sensors), **dict(first.overrides)}
    with open_case(transport, first.vehicle, first.case, vid, first.seed, scenario_overrides) as sim:
        for spec in specs:
            log = (logs or {}).get(spec.controller)
            with sim.run(spec.rate_hz, spec.seed) as run:
                sink, summary, failed = _fly_loop(
                    spec, params, run.link, run.first_seq, run.truth_depth, run.clock, vid, log, run.truth_pose
                )
            out.append(_result(spec, params, sink, summary, failed, log, keep_series))
    return out


def fly_inproc(spec: RunSpec, log: Path | None = None, keep_series: bool = False) -> RunResult:
    """One run against the simulator in this process (simulated time, no sockets)."""
    return fly([spec], "inproc", {spec.controller: log}, keep_series)[0]
