"""Write an identified one-axis model as a vehicle preset overlay (TOML that ``extends`` the base).

The overlay holds only what was identified: for heave the net buoyancy (B - W)
in ``[vehicle]``; the axis' entries of the three ``[hydrodynamics]`` vectors
(the other axes copied from the base); and an ``[identification]`` table with
every estimate's value, standard error, 95 % interval, unit and trust flag, the
log it came from and the date. Every number carries its unit, interval and
source in a comment. ``config.load.load_vehicle`` reads it like any preset.
A yaw fit's constant moment is a disturbance (a tether, a current on the hull),
not a property of the vehicle: it is reported in ``[identification]`` only.
To identify heave and yaw, fit the yaw run with the heave overlay as the base.

Untrusted estimates (interval too wide, see ``identify_fit.TRUST_REL_STDERR``)
keep the base's value unless ``keep_untrusted``; negative damping is refused.
A fitted total m + m_A below the preset's rigid-body mass (the added mass would
be negative) says that the preset's mass is wrong, not the fit: heave control
needs only the total, so the overlay writes the fitted total as the mass
(``[vehicle] mass_kg``; for yaw the inertia's z entry) with no added mass on
that axis, and says so (``rigid_body_note``).
"""

from __future__ import annotations

import datetime as _dt
from pathlib import Path

from groundstation.core.model import heave_params, rigid_body_diagonal, yaw_params
from groundstation.core.params import VehicleParams
from groundstation.identify.fit import AxisFit, IdentifyError


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def _vector(values: list[float]) -> str:
    return "[" + ", ".join(_fmt(v) for v in values) + "]"


def _base_values(fit: AxisFit, base: VehicleParams) -> dict[str, float]:
    hp = heave_params(base) if fit.axis.axis == "heave" else yaw_params(base)
    return dict(
        zip(
            fit.axis.parameters,
            (hp.mass_kg, hp.linear_damping_n_s_m, hp.quadratic_damping_n_s2_m2, hp.restoring_n),
            strict=True,
        )
    )


def overlay_values(fit: AxisFit, base: VehicleParams, keep_untrusted: bool = False) -> dict[str, float]:
    """The axis' numbers the overlay will hold: fitted where trusted, the base's otherwise.

    Raises:
        IdentifyError: the fit implies a physically impossible vehicle (negative total or damping).
    """
    spec = fit.axis
    out = {}
    for name, base_value in _base_values(fit, base).items():
        est = fit.estimates[name]
        out[name] = est.value if (est.trusted or keep_untrusted) else base_value
    mass_name = spec.parameters[0]
    if out[mass_name] <= 0.0:
        raise IdentifyError(spec.axis, f"fitted {mass_name} = {out[mass_name]:.4g} is not positive")
    for name in spec.parameters[1:3]:
        if out[name] < 0.0:
            raise IdentifyError(spec.axis, f"fitted {name} = {out[name]:.3g} is negative")
    return out


def rigid_body_note(fit: AxisFit, base: VehicleParams, values: dict[str, float]) -> str:
    """ "" when the fitted total is above the preset's rigid-body value, else the sentence saying the
    preset's mass (inertia) is wrong and what the overlay writes instead."""
    spec = fit.axis
    mass_name = spec.parameters[0]
    rigid = rigid_body_diagonal(base, spec.index)
    if values[mass_name] > rigid:
        return ""
    what = "mass_kg" if spec.axis == "heave" else "yaw inertia (inertia_kg_m2, z)"
    unit = spec.units[mass_name]
    return (
        f"the preset's {what} {rigid:.4g} {unit} is above the fitted total {values[mass_name]:.4g} {unit} "
        f"(m + m_A): the preset's {'mass' if spec.axis == 'heave' else 'inertia'} is wrong (weigh the vehicle); "
        f"the fitted total is written as the {'mass' if spec.axis == 'heave' else 'inertia'}, with no added "
        f"{'mass' if spec.axis == 'heave' else 'inertia'} on this axis"
    )


def overlay_toml(
    fit: AxisFit, base_ref: str, base: VehicleParams, log: str, date: str | None = None, keep_untrusted: bool = False
) -> str:
    """The overlay's text; see the module docstring."""
    spec, i = fit.axis, fit.axis.index
    date = date or _dt.date.today().isoformat()
    values = overlay_values(fit, base, keep_untrusted)
    source = f"identified from {log} on {date}"
    e = fit.estimates
    mass_name, lin_name, quad_name, bias_name = spec.parameters

    def note(name: str) -> str:
        est = e[name]
        lo, hi = est.interval
        kept = "" if (est.trusted or keep_untrusted) else " UNTRUSTED (interval too wide): base value kept"
        return f"{est.unit}, fitted {_fmt(est.value)}, 95 % [{_fmt(lo)}, {_fmt(hi)}]{kept}; {source}"

    added = [float(v) for v in base.added_mass]
    wrong_rigid = rigid_body_note(fit, base, values)
    added[i] = 0.0 if wrong_rigid else values[mass_name] - rigid_body_diagonal(base, i)
    lin = [float(v) for v in base.linear_damping]
    lin[i] = values[lin_name]
    quad = [float(v) for v in base.quadratic_damping]
    quad[i] = values[quad_name]
    rigid = "mass_kg" if spec.axis == "heave" else "M_RB's yaw entry (inertia about the body origin)"
    unit = spec.position_unit if spec.position_unit != "m" else "mm"
    scale = 1000.0 if unit == "mm" else 1.0
    lines = [
        f"# {base.name} with its {spec.axis} model identified by `groundstation identify` ({source}).",
        "# Only the identified numbers are here; everything else comes from the base preset.",
        f"# Fit: {fit.excitation.duration_s:.0f} s of armed ticks, output-error multiple shooting over "
        f"{fit.window_s:g} s windows, residual RMS {fit.residual_rms * scale:.3g} {unit}.",
        f'extends = "{base_ref}"',
        "",
        "[vehicle]",
        f'name = "{base.name}-identified"' if not base.name.endswith("-identified") else f'name = "{base.name}"',
        f'description = "{base.name}, {spec.axis} identified from {Path(log).name} on {date}"',
    ]
    if wrong_rigid and spec.axis == "heave":
        lines.append(f"mass_kg = {_fmt(values[mass_name])}    # kg: {wrong_rigid}")
    elif wrong_rigid:
        inertia = [float(base.inertia_kg_m2[k, k]) for k in range(3)]
        inertia[2] += values[mass_name] - rigid_body_diagonal(base, i)
        lines.append(f"inertia_kg_m2 = {_vector(inertia)}    # kg m^2 (diagonal): {wrong_rigid}")
    if spec.axis == "heave":
        lines.append(f"net_buoyancy_n = {_fmt(values[bias_name])}    # B - W: {note(bias_name)}")
    lines += [
        "",
        "[hydrodynamics]",
        f"# order: surge, sway, heave, roll, pitch, yaw; only {spec.axis} (index {i}) identified, "
        "the rest from the base",
        f"added_mass = {_vector(added)}    # {spec.axis}: fitted total - {rigid}, the total being {note(mass_name)}",
        f"linear_damping = {_vector(lin)}    # {spec.axis}: {note(lin_name)}",
        f"quadratic_damping = {_vector(quad)}    # {spec.axis}: {note(quad_name)}",
        "",
        "[identification]",
        f'source = "{source}"',
        f'log = "{log}"',
        f'date = "{date}"',
        f'axis = "{spec.axis}"',
        'method = "output error, multiple shooting (scipy.optimize.least_squares)"',
        f"residual_rms = {_fmt(fit.residual_rms)}    # {spec.position_unit}",
    ]
    if wrong_rigid:
        lines.append(f"note = {_quote(wrong_rigid)}")
    for name, est in e.items():
        lo, hi = est.interval
        lines += [
            "",
            f"[identification.{name}]",
            f'unit = "{est.unit}"',
            f"value = {_fmt(est.value)}",
            f"stderr = {_fmt(est.stderr)}",
            f"ci95 = [{_fmt(lo)}, {_fmt(hi)}]",
            f"trusted = {'true' if est.trusted else 'false'}",
        ]
    return "\n".join(lines) + "\n"


def _quote(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def write_overlay(path: str | Path, text: str) -> Path:
    """Write the overlay file (parents created); returns its path."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    return out
