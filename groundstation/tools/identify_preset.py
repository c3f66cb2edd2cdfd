"""Write an identified heave model as a vehicle preset overlay (TOML that ``extends`` the base).

The overlay holds only what was identified: the net buoyancy (B - W) in
``[vehicle]``, the heave entries of the three ``[hydrodynamics]`` vectors (the
other axes copied from the base), and an ``[identification]`` table with
every estimate's value, standard error, 95 % interval, unit and trust flag,
the log it came from and the date. Every number carries its unit, interval and
source in a comment. ``config.load.load_vehicle`` reads it like any preset.

Untrusted estimates (interval too wide, see ``identify_fit.TRUST_REL_STDERR``)
keep the base's value unless ``keep_untrusted``; a physically impossible
preset (m + m_A below the rigid-body mass, negative damping) is refused.
"""

from __future__ import annotations

import datetime as _dt
from pathlib import Path

from groundstation.core.model import heave_params
from groundstation.core.params import VehicleParams
from groundstation.tools.identify_fit import HeaveFit, IdentifyError

HEAVE = 2  # index of heave (w, Z) in the 6-vectors


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def _vector(values: list[float]) -> str:
    return "[" + ", ".join(_fmt(v) for v in values) + "]"


def overlay_values(fit: HeaveFit, base: VehicleParams, keep_untrusted: bool = False) -> dict[str, float]:
    """The heave numbers the overlay will hold: fitted where trusted, the base's otherwise.

    Raises:
        IdentifyError: the fit implies a physically impossible vehicle.
    """
    hp = heave_params(base)
    base_values = {"mass_kg": hp.mass_kg, "linear_damping_n_s_m": hp.linear_damping_n_s_m,
                   "quadratic_damping_n_s2_m2": hp.quadratic_damping_n_s2_m2, "net_buoyancy_n": hp.restoring_n}
    out = {}
    for name, base_value in base_values.items():
        est = fit.estimates[name]
        out[name] = est.value if (est.trusted or keep_untrusted) else base_value
    if out["mass_kg"] <= base.mass_kg:
        raise IdentifyError("heave", f"fitted m + m_A = {out['mass_kg']:.2f} kg is not above the preset's rigid-body "
                                     f"mass {base.mass_kg:.2f} kg (added mass would be negative): check mass_kg "
                                     f"(weigh the vehicle) or the thrust calibration")
    for name in ("linear_damping_n_s_m", "quadratic_damping_n_s2_m2"):
        if out[name] < 0.0:
            raise IdentifyError("heave", f"fitted {name} = {out[name]:.3g} is negative")
    return out


def overlay_toml(fit: HeaveFit, base_ref: str, base: VehicleParams, log: str, date: str | None = None,
                 keep_untrusted: bool = False) -> str:
    """The overlay's text; see the module docstring."""
    date = date or _dt.date.today().isoformat()
    values = overlay_values(fit, base, keep_untrusted)
    source = f"identified from {log} on {date}"
    e = fit.estimates

    def note(name: str) -> str:
        est = e[name]
        lo, hi = est.interval
        kept = "" if (est.trusted or keep_untrusted) else " UNTRUSTED (interval too wide): base value kept"
        return f"{est.unit}, fitted {_fmt(est.value)}, 95 % [{_fmt(lo)}, {_fmt(hi)}]{kept}; {source}"

    added = [float(v) for v in base.added_mass]
    added[HEAVE] = values["mass_kg"] - base.mass_kg
    lin = [float(v) for v in base.linear_damping]
    lin[HEAVE] = values["linear_damping_n_s_m"]
    quad = [float(v) for v in base.quadratic_damping]
    quad[HEAVE] = values["quadratic_damping_n_s2_m2"]
    lines = [
        f"# {base.name} with its heave model identified by `groundstation identify` ({source}).",
        "# Only the identified numbers are here; everything else comes from the base preset.",
        f"# Fit: {fit.excitation.duration_s:.0f} s of armed ticks, output-error multiple shooting over "
        f"{fit.window_s:g} s windows, residual RMS {fit.residual_rms_m * 1000:.2f} mm.",
        f'extends = "{base_ref}"',
        "",
        "[vehicle]",
        f'name = "{base.name}-identified"',
        f'description = "{base.name}, heave identified from {Path(log).name} on {date}"',
        f"net_buoyancy_n = {_fmt(values['net_buoyancy_n'])}    # B - W: {note('net_buoyancy_n')}",
        "",
        "[hydrodynamics]",
        "# order: surge, sway, heave, roll, pitch, yaw; only heave (index 2) identified, the rest from the base",
        f"added_mass = {_vector(added)}    # heave: m + m_A - mass_kg, where m + m_A is {note('mass_kg')}",
        f"linear_damping = {_vector(lin)}    # heave: {note('linear_damping_n_s_m')}",
        f"quadratic_damping = {_vector(quad)}    # heave: {note('quadratic_damping_n_s2_m2')}",
        "",
        "[identification]",
        f'source = "{source}"',
        f'log = "{log}"',
        f'date = "{date}"',
        'axis = "heave"',
        'method = "output error, multiple shooting (scipy.optimize.least_squares)"',
        f"residual_rms_m = {_fmt(fit.residual_rms_m)}",
    ]
    for name, est in e.items():
        lo, hi = est.interval
        lines += ["", f"[identification.{name}]", f'unit = "{est.unit}"', f"value = {_fmt(est.value)}",
                  f"stderr = {_fmt(est.stderr)}", f"ci95 = [{_fmt(lo)}, {_fmt(hi)}]",
                  f"trusted = {'true' if est.trusted else 'false'}"]
    return "\n".join(lines) + "\n"


def write_overlay(path: str | Path, text: str) -> Path:
    """Write the overlay file (parents created); returns its path."""
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text, encoding="utf-8")
    return out
