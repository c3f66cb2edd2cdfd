"""What commissioning writes: ``DIR/<name>.toml`` (the vehicle as measured) and ``DIR/report.md``.

The preset ``extends`` the base and holds only what commissioning found, each
number with where it came from in a comment: the identified heave (and yaw)
model with its 95 % intervals (``[identification]``), the measured thrusters
and the vehicle's frame (``[thruster_model]``, ``[ardusub]``), the estimator's
noise figures (``[estimator]``), the link's (``[link]``: actuation delay, ESC
zero zone, real time), the axes and the gains tuned on the twin (``[control]``,
``[gains.*]``), and the raw measurements (``[commission]``).
``groundstation run --vehicle DIR/<name>.toml --link mavlink:URL`` flies it
with no other flags (``config.flight``).
"""

from __future__ import annotations

import datetime as _dt
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from groundstation.core.model import rigid_body_diagonal
from groundstation.core.params import VehicleParams
from groundstation.identify.fit import AxisFit
from groundstation.identify.preset_overlay import overlay_values, rigid_body_note


def _f(x: float) -> str:
    return f"{x:.6g}"


def _vec(values: list[float]) -> str:
    return "[" + ", ".join(_f(v) for v in values) + "]"


def _q(text: str) -> str:
    return json.dumps(str(text))


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return _f(v) if math.isfinite(v) else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
    if isinstance(v, str):
        return _q(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r}")


def _interval(fit: AxisFit, name: str) -> str:
    e = fit.estimates[name]
    lo, hi = e.interval
    trust = "" if e.trusted else " UNTRUSTED (interval too wide): the base's value kept"
    return f"fitted {_f(e.value)} {e.unit}, 95 % [{_f(lo)}, {_f(hi)}]{trust}"


def preset_text(
    *,
    name: str,
    base_ref: str,
    base: VehicleParams,
    heave: AxisFit,
    yaw: AxisFit | None,
    thrusters: Mapping[str, Any],
    ardusub: Mapping[str, Any],
    estimator: Mapping[str, Any],
    link: Mapping[str, Any],
    axes: str,
    gains: Mapping[str, Mapping[str, Any]],
    gains_source: str,
    commission: Mapping[str, Any],
    sources: Mapping[str, str],
    date: str | None = None,
) -> str:
    """The commissioned preset's text (see the module docstring)."""
    date = date or _dt.date.today().isoformat()
    hv = overlay_values(heave, base)
    yv = overlay_values(yaw, base) if yaw is not None else None
    heave_note = rigid_body_note(heave, base, hv)
    yaw_note = rigid_body_note(yaw, base, yv) if yaw is not None and yv is not None else ""
    added = [float(v) for v in base.added_mass]
    lin = [float(v) for v in base.linear_damping]
    quad = [float(v) for v in base.quadratic_damping]
    added[2] = 0.0 if heave_note else hv["mass_kg"] - rigid_body_diagonal(base, 2)
    lin[2], quad[2] = hv["linear_damping_n_s_m"], hv["quadratic_damping_n_s2_m2"]
    if yaw is not None and yv is not None:
        added[5] = 0.0 if yaw_note else yv["inertia_kg_m2"] - rigid_body_diagonal(base, 5)
        lin[5], quad[5] = yv["linear_damping_n_m_s_rad"], yv["quadratic_damping_n_m_s2_rad2"]
    lines = [
        f"# {name}: {base.name} as groundstation commission measured it on the vehicle ({date}).",
        "# Only what commissioning found is here, each number with its source; the rest is the base preset's.",
        "# Fly it: groundstation run --vehicle THIS_FILE --link mavlink:URL (no other flags needed).",
        f"extends = {_q(base_ref)}",
        "",
        "[vehicle]",
        f"name = {_q(name)}",
        f"description = {_q(f'{base.name} commissioned on the vehicle on {date}')}",
    ]
    if heave_note:
        lines.append(f"mass_kg = {_f(hv['mass_kg'])}    # kg: {heave_note}")
    if yaw_note and yv is not None:
        inertia = [float(base.inertia_kg_m2[k, k]) for k in range(3)]
        inertia[2] += yv["inertia_kg_m2"] - rigid_body_diagonal(base, 5)
        lines.append(f"inertia_kg_m2 = {_vec(inertia)}    # kg m^2: {yaw_note}")
    lines += [
        f"net_buoyancy_n = {_f(hv['net_buoyancy_n'])}    # N, B - W: {_interval(heave, 'net_buoyancy_n')}",
        "",
        "[hydrodynamics]",
        "# order: surge, sway, heave, roll, pitch, yaw; heave (and yaw) identified, the rest the base's",
        f"added_mass = {_vec(added)}    # heave: total {_interval(heave, 'mass_kg')} minus the rigid-body mass"
        + (f"; yaw: total {_interval(yaw, 'inertia_kg_m2')} minus the rigid-body inertia" if yaw else ""),
        f"linear_damping = {_vec(lin)}    # heave: {_interval(heave, 'linear_damping_n_s_m')}"
        + (f"; yaw: {_interval(yaw, 'linear_damping_n_m_s_rad')}" if yaw else ""),
        f"quadratic_damping = {_vec(quad)}    # heave: {_interval(heave, 'quadratic_damping_n_s2_m2')}"
        + (f"; yaw: {_interval(yaw, 'quadratic_damping_n_m_s2_rad2')}" if yaw else ""),
        "",
        "[thruster_model]",
        f"description = {_q(thrusters['description'])}",
        f"max_forward_n = {_f(thrusters['max_forward_n'])}    # N, {sources['thrusters']}",
        f"max_reverse_n = {_f(thrusters['max_reverse_n'])}    # N, {sources['thrusters']}",
        "deadband = 0.0    # the ESCs' zero zone is in [link] esc_zone_us and [ardusub.heave_map] zone",
        "time_constant_s = 0.0    # s: the thrusters' lag is in the actuation delay ([link]) and the fits' delay",
        "exponent = 2.0    # thrust ~ u|u| beyond the zero zone",
        "",
        "[ardusub]",
    ]
    for key, value in ardusub.items():
        if key != "heave_map":
            lines.append(f"{key} = {_value(value)}    # {sources.get('ardusub.' + key, 'read from the vehicle')}")
    hm = ardusub.get("heave_map")
    if hm:
        lines += ["", "[ardusub.heave_map]"] + [f"{k} = {_value(v)}" for k, v in hm.items()]
    lines += ["", "[control]", f"axes = {_q(axes)}    # {sources['axes']}"]
    lines += ["", "[estimator]"] + [
        f"{k} = {_value(v)}    # {sources.get('estimator.' + k, '')}" for k, v in estimator.items()
    ]
    lines += ["", "[link]"] + [f"{k} = {_value(v)}    # {sources.get('link.' + k, '')}" for k, v in link.items()]
    for controller, table in gains.items():
        lines += ["", f"[gains.{controller}]    # {gains_source}"] + [f"{k} = {_value(v)}" for k, v in table.items()]
    lines += ["", "[identification]", f"date = {_q(date)}", 'method = "output error, multiple shooting"']
    for fit in (heave, yaw):
        if fit is None:
            continue
        for pname, e in fit.estimates.items():
            lo, hi = e.interval
            lines += [
                "",
                f"[identification.{fit.axis.axis}.{pname}]",
                f"unit = {_q(e.unit)}",
                f"value = {_f(e.value)}",
                f"stderr = {_f(e.stderr)}",
                f"ci95 = [{_f(lo)}, {_f(hi)}]",
                f"trusted = {'true' if e.trusted else 'false'}",
            ]
    lines += ["", "[commission]"] + [f"{k} = {_value(v)}" for k, v in commission.items()]
    return "\n".join(lines) + "\n"


def _row(cells: list[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def _num(x: Any, fmt: str = ".1f") -> str:
    return format(x, fmt) if isinstance(x, int | float) and math.isfinite(x) else "-"


def report_text(state: Mapping[str, Any], preset: Path) -> str:
    """``DIR/report.md``: what was checked, measured, identified, tuned and verified, with the figures."""
    m = state.get("measure", {})
    ident = state.get("identify", {})
    tune = state.get("tune", {})
    ver = state.get("verify", {})
    out = [
        f"# Commissioning report: {state.get('name', '?')}",
        "",
        f"Base preset `{state.get('base', '?')}`, link `{state.get('link', '?')}`, "
        f"written `{preset.name}` ({state.get('date', '')}). Fly it with "
        f"`groundstation run --vehicle {preset} --link {state.get('link', 'mavlink:URL')}`.",
        "",
        "## Checks",
        "",
    ]
    for line in state.get("checks", {}).get("notes", []):
        out.append(f"- {line}")
    out += ["", "## Measured", "", _row(["quantity", "value", "how"]), _row(["---"] * 3)]
    for key, (label, unit, how) in MEASURED.items():
        if key in m:
            out.append(_row([label, f"{_num(m[key], '.4g')} {unit}".rstrip(), how]))
    if m.get("water_differs"):
        out += [
            "",
            f"The depth is computed for water of specific gravity {_num(m['depth_specific_gravity'], '.3f')} "
            f"(BARO_SPEC_GRAV), but its readings move {_num(100.0 * (m['depth_scale'] - 1.0), '+.1f')} % against "
            f"the IMU's motion: the vehicle's water is about {_num(m['water_specific_gravity'], '.3f')}. Set "
            "BARO_SPEC_GRAV to it and commission again.",
        ]
    out += [
        "",
        "## Identified (95 % intervals)",
        "",
        "heave: the IMU's acceleration against the force the ESCs' PWM made (written to the preset); yaw: "
        "identify's output-error fit of the heading; heave_depth: identify's output-error fit of the depth "
        "readings (a cross-check).",
        "",
        _row(["parameter", "value", "interval", "trusted"]),
        _row(["---"] * 4),
    ]
    for axis in ("heave", "yaw", "heave_depth"):
        for pname, e in ident.get(axis, {}).items():
            if pname.startswith("_"):
                continue
            out.append(
                _row(
                    [
                        f"{axis} {pname}",
                        f"{e['value']:.4g} {e['unit']}",
                        f"[{e['lo']:.4g}, {e['hi']:.4g}]",
                        str(e["trusted"]),
                    ]
                )
            )
    for note in ident.get("notes", []):
        out.append(f"\n{note}")
    if tune:
        out += [
            "",
            "## Tuned on the twin",
            "",
            f"Cases: {', '.join(tune.get('cases', []))}; budget {tune.get('budget', '?')} runs per controller "
            f"(CMA-ES, `study.tune`); cost = RMSE mm + 0.25 x heave force rms above 2 Hz + 0.25 x thrust variation.",
            "",
            _row(["controller", "start cost", "best cost found", "its RMSE mm", "runs", "written"]),
            _row(["---"] * 6),
        ]
        for c, r in tune.get("controllers", {}).items():
            out.append(
                _row(
                    [
                        c,
                        _num(r.get("start_cost"), ".3f"),
                        _num(r.get("cost"), ".3f"),
                        _num(r.get("rmse_mm"), ".2f"),
                        str(r.get("evaluations", "")),
                        str(r.get("kept", "tuned")),
                    ]
                )
            )
    if ver:
        out += [
            "",
            "## Verified on the vehicle",
            "",
            f"Depth scored: {ver.get('depth_source', '?')}. Every figure is a standard deviation about the "
            "window's mean (ALT_HOLD's own target offset does not count); force = the heave force the ESCs "
            "were given (SERVO_OUTPUT_RAW).",
            "",
            _row(
                [
                    "window",
                    "ours depth sd mm",
                    "ALT_HOLD depth sd mm",
                    "ratio",
                    "ours heading sd deg",
                    "ALT_HOLD heading sd deg",
                    "ours force sd N",
                    "ALT_HOLD force sd N",
                    "ours / ALT_HOLD mean crossings per s",
                ]
            ),
            _row(["---"] * 9),
        ]
        for phase in ("hold", "step", "sway"):
            a, b = ver.get("ours", {}).get(phase), ver.get("alt", {}).get(phase)
            if not a or not b:
                continue
            out.append(
                _row(
                    [
                        phase,
                        _num(a["depth_sd_mm"], ".2f"),
                        _num(b["depth_sd_mm"], ".2f"),
                        _num(ver.get(f"{phase}_ratio"), ".2f"),
                        _num(a["heading_sd_deg"], ".2f"),
                        _num(b["heading_sd_deg"], ".2f"),
                        _num(a["force_sd_n"], ".2f"),
                        _num(b["force_sd_n"], ".2f"),
                        f"{_num(a.get('crossings_per_s'), '.2f')} / {_num(b.get('crossings_per_s'), '.2f')}",
                    ]
                )
            )
        for who, label in (("ours", "ours"), ("alt", "ALT_HOLD")):
            c = ver.get(who, {}).get("change", {})
            if c:
                out.append(
                    f"\nDepth change ({label}): overshoot {_num(c.get('overshoot_mm'))} mm, within 1 cm after "
                    f"{_num(c.get('within_1cm_s'))} s."
                )
    out += ["", f"Stages flown and their times: {json.dumps(state.get('timing', {}))}", ""]
    return "\n".join(out)


MEASURED = {
    "imu_bias_m_s2": ("IMU vertical acceleration bias", "m/s^2", "mean at rest, disarmed at the surface"),
    "imu_sd_m_s2": ("IMU vertical acceleration noise", "m/s^2", "first differences at rest"),
    "imu_hold_sd_m_s2": ("IMU noise, thrusters running", "m/s^2", "first differences over the throttle steps"),
    "imu_white_psd": ("IMU sample noise as a PSD", "(m/s^2)^2/Hz", "sample noise^2 x sample interval"),
    "imu_rest_psd": ("IMU noise PSD at rest", "(m/s^2)^2/Hz", "noise at rest^2 x sample interval"),
    "imu_accel_psd": ("IMU noise PSD (estimator)", "(m/s^2)^2/Hz", "the noise PSD at rest, at least 1e-8"),
    "imu_bias_psd": ("IMU bias random walk (estimator)", "(m/s^2)^2/s", "a steady bias (not measured)"),
    "depth_sd_m": ("depth reading noise", "m", "first differences of the readings at a hold"),
    "depth_rate_hz": ("depth reading rate", "Hz", "distinct readings per second"),
    "depth_offset_ekf_m": ("depth reading - the vehicle's EKF depth", "m", "mean at a hold"),
    "depth_offset_truth_m": ("depth reading - the true depth (SITL)", "m", "mean at a hold"),
    "depth_scale": ("depth readings' motion / the IMU's", "", "the heave excitation (1: the depth's water is right)"),
    "depth_specific_gravity": ("water the depth is computed for", "", "BARO_SPEC_GRAV as the link read it"),
    "water_specific_gravity": ("the vehicle's water", "", "that times the depth readings' scale"),
    "actuation_delay_s": ("actuation delay", "s", "median command -> half-way IMU response, throttle pulses"),
    "zone_us": ("ESC zero zone", "us", "small throttle inputs either side of neutral"),
    "k_up_n": ("heave thrust at full throttle up", "N", "throttle steps, scaled by the base's thrusters"),
    "k_down_n": ("heave thrust at full throttle down", "N", "throttle steps, scaled by the base's thrusters"),
    "steps_mass_kg": ("heave mass from the steps", "kg", "the same scale (a cross-check of the fit)"),
}
