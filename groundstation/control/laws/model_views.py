"""Model views: the nominal vehicle model in the form the control law needs (``control.laws.rpd_law``).

A view evaluates the one model (``core.model``, ``core.model_earth``) at the
measured state and offers, on its active axes A: the feed-forward
M_eta eta_dd_d + C_eta eta_dot_d + D_eta eta_dot_d + g_eta (eqs. 9, 27), the
products with M_eta (the disturbance term of eq. 27 and the bumpless start),
the observer's known acceleration F + Lambda x2 + G tau_eta (eq. 25), and
tau = J^T tau_eta. Two views:

* ``HeaveView``: the heave reduction at level attitude (docs/design.md §6), plain
  floats, ``m_z z_dd + d(w) w + g_z = tau_z``: the paper's experiment and the
  loop's ``--axes z``. Its earth heave force reaches the body as F_z R^T e_z.
* ``EarthView``: the full earth-frame model (eq. 2) for any axis set; the
  active axes' terms come out of the coupled six-axis model
  (``model_earth.earth_fast_of``). Rates it has no
  source for (x, y without a position fix) are taken as zero inside the model
  terms, and the reference's rate and acceleration of the inactive axes are
  ignored, so an axis under no control never feeds forward into another.

A view is the model's floats for the law's kernel (``constants``, read by
``rpd_law.law_kernel``, which evaluates them and checks that a measurement has what
the view needs).

Symbols: eta = [x, y, z, roll, pitch, yaw], nu the body velocity, J = J(eta).
"""

from __future__ import annotations

from groundstation.core import model
from groundstation.core.jit import jittable
from groundstation.core.model import HeaveParams, heave_damping
from groundstation.core.params import VehicleParams
from groundstation.core.types import AXES, HEAVE_ONLY, AxisSet, parse_axes

Vec = tuple[float, ...]
ZERO6: Vec = (0.0,) * 6


def heave_feedforward_n(hp: HeaveParams, accel_d: float, rate_d: float, rate_m_s: float) -> float:
    """m_z z_dd_d + d(w) z_dot_d + g_z, N (eq. 9's feed-forward on heave, d(w) at the measured rate w)."""
    return heave_feedforward(
        hp.mass_kg, hp.linear_damping_n_s_m, hp.quadratic_damping_n_s2_m2, hp.restoring_n, accel_d, rate_d, rate_m_s
    )


@jittable
def heave_feedforward(
    mass_kg: float, lin: float, quad: float, restoring_n: float, accel_d: float, rate_d: float, rate_m_s: float
) -> float:
    """``heave_feedforward_n`` on the heave model's floats (m_z, |Z_w|, |Z_|w|w||, g_z)."""
    return mass_kg * accel_d + heave_damping(lin, quad, rate_m_s) * rate_d + restoring_n


V_KIND = 0
"""The view's constants: its kind first (0 heave, 1 earth frame)."""
V_HEAVE = 1
"""Then the heave model: m_z, |Z_w|, |Z_|w|w||, g_z (zeros in an earth-frame view's)."""
V_EARTH = 5
"""Then the earth-frame model (``earth_floats``; zeros in a heave view's)."""
EARTH_FLOATS = 101
"""Length of ``earth_floats``: the diagonal flag, M's diagonal and rows, M^-1's diagonal and rows,
D_lin, D_quad, the hydrostatic moments."""


def earth_floats(m: model.PreparedModel) -> list[float]:
    """The nominal model's floats the law's kernel reads (``rpd_law._earth_model``)."""
    diag = m.mass_diag or (0.0,) * 6
    inv_diag = m.mass_inv_diag or (0.0,) * 6
    out = [1.0 if m.mass_diag is not None else 0.0, *diag]
    out += [x for row in m.mass_rows for x in row]
    out += [*inv_diag]
    out += [x for row in m.mass_inv_rows for x in row]
    out += [*m.damping_lin, *m.damping_quad, *m.moments_wb]
    assert len(out) == EARTH_FLOATS
    return [float(x) for x in out]


class HeaveView:
    """The heave reduction of the model (docs/design.md §6) on the axis set ``z``.

    feed-forward m_z z_dd_d + d(w) z_dot_d + g_z (d(w) at the measured rate w);
    known acceleration -(d(w) w + g_z) / m_z + lam w + F / m_z; M_eta = m_z; the
    earth heave force reaches the body as F_z R^T e_z (``rpd_law.law_kernel``).
    """

    axes: AxisSet = HEAVE_ONLY
    index: tuple[int, ...] = (2,)
    __slots__ = ("hp",)

    def __init__(self, hp: HeaveParams) -> None:
        self.hp = hp

    def constants(self) -> list[float]:
        """The kind (0) and the heave model, then zeros for the earth-frame part."""
        hp = self.hp
        return [0.0, hp.mass_kg, hp.linear_damping_n_s_m, hp.quadratic_damping_n_s2_m2, hp.restoring_n] + [
            0.0
        ] * EARTH_FLOATS


class EarthView:
    """The full earth-frame model (eq. 2) on any axis set (``core.model_earth.earth_fast_of``).

    Rates it has no source for (x, y without a position fix) are taken as zero inside
    the model terms, and the reference's rate and acceleration of the inactive axes
    are ignored, so an axis under no control never feeds forward into another.

    Args:
        params: the nominal vehicle parameters.
        axes: the active axes ("z,yaw", ("z", "yaw"), "all", ...).
    """

    __slots__ = ("axes", "index", "model")

    def __init__(self, params: VehicleParams, axes: str | AxisSet) -> None:
        self.axes = parse_axes(axes)
        self.index = tuple(AXES.index(a) for a in self.axes)
        self.model = model.prepare(params)

    def constants(self) -> list[float]:
        """The kind (1), zeros for the heave part, then the earth-frame model (``earth_floats``)."""
        return [1.0, 0.0, 0.0, 0.0, 0.0, *earth_floats(self.model)]


ModelViewLike = HeaveView | EarthView
"""Either model view (both satisfy ``rpd_law.ModelView``)."""
