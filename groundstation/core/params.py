"""Vehicle and thruster parameter records (docs/design.md §2, §9).

One ``VehicleParams`` feeds the one model in ``model.py``: the controller
passes the nominal parameters, the simulator the true ones (optionally
perturbed with ``with_disturbance``). Hydrodynamic coefficients are stored as
positive magnitudes; the model applies Fossen's signs:

- ``added_mass`` = [-X_udot, -Y_vdot, -Z_wdot, -K_pdot, -M_qdot, -N_rdot]
  (kg, kg m^2), M_A = diag(added_mass);
- ``linear_damping`` = [-X_u, -Y_v, -Z_w, -K_p, -M_q, -N_r] (N s/m, N m s/rad);
- ``quadratic_damping`` = [-X_|u|u, ...] (N s^2/m^2, N m s^2/rad^2).

Arrays are float64 and read-only. Equality is identity (``eq=False``): the
records hold arrays, and the model caches derived matrices per instance.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def frozen_array(values: ArrayLike, shape: tuple[int, ...], name: str) -> FloatArray:
    """Copy ``values`` into a read-only float64 array of exactly ``shape``.

    Raises:
        ValueError: if the shape differs.
    """
    arr = np.array(values, dtype=np.float64)
    if arr.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class ThrusterParams:
    """Static curve and lag of one thruster type (all thrusters of a vehicle share it).

    Attributes:
        max_forward_n: thrust at command +1, N (> 0).
        max_reverse_n: magnitude of the thrust at command -1, N (> 0).
        deadband: normalised command magnitude below which thrust is zero
            (e.g. 25 us / 400 us = 0.0625).
        time_constant_s: first-order lag of the thrust response, s.
        exponent: thrust ~ s**exponent, s the command beyond the deadband
            rescaled to [0, 1].
    """

    max_forward_n: float
    max_reverse_n: float
    deadband: float
    time_constant_s: float
    exponent: float = 2.0

    def __post_init__(self) -> None:
        if not (self.max_forward_n > 0.0 and self.max_reverse_n > 0.0):
            raise ValueError("thruster max_forward_n and max_reverse_n must be > 0")
        if not 0.0 <= self.deadband < 1.0:
            raise ValueError("thruster deadband must be in [0, 1)")
        if not self.time_constant_s >= 0.0:
            raise ValueError("thruster time_constant_s must be >= 0")
        if not self.exponent > 0.0:
            raise ValueError("thruster exponent must be > 0")


@dataclass(frozen=True, eq=False)
class VehicleParams:
    """Rigid-body, hydrostatic, hydrodynamic and actuator parameters (docs/design.md §2).

    Attributes:
        name: preset name or free label.
        mass_kg: dry mass m, kg.
        weight_n: W = m g, N.
        buoyancy_n: B = rho g V, N.
        inertia_kg_m2: (3, 3) inertia tensor about the centre of gravity, kg m^2.
        cog_m: centre of gravity r_g in body axes from the body origin, m.
        cob_m: centre of buoyancy r_b in body axes, m (z < 0 is above).
        added_mass: vec6 positive magnitudes, M_A = diag(added_mass).
        linear_damping: vec6 positive magnitudes, D_lin = diag(linear_damping).
        quadratic_damping: vec6 positive magnitudes, D_quad = diag(quadratic_damping).
        allocation: (6, n) matrix B, body wrench tau = B @ thruster_forces_n.
        thruster: the thruster curve shared by all n thrusters.
        thruster_names: n labels, column order of ``allocation``.
    """

    name: str
    mass_kg: float
    weight_n: float
    buoyancy_n: float
    inertia_kg_m2: FloatArray
    cog_m: FloatArray
    cob_m: FloatArray
    added_mass: FloatArray
    linear_damping: FloatArray
    quadratic_damping: FloatArray
    allocation: FloatArray
    thruster: ThrusterParams
    thruster_names: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        fix = object.__setattr__
        fix(self, "mass_kg", float(self.mass_kg))
        fix(self, "weight_n", float(self.weight_n))
        fix(self, "buoyancy_n", float(self.buoyancy_n))
        fix(self, "inertia_kg_m2", frozen_array(self.inertia_kg_m2, (3, 3), "inertia_kg_m2"))
        for key in ("cog_m", "cob_m"):
            fix(self, key, frozen_array(getattr(self, key), (3,), key))
        for key in ("added_mass", "linear_damping", "quadratic_damping"):
            fix(self, key, frozen_array(getattr(self, key), (6,), key))
        alloc = np.array(self.allocation, dtype=np.float64)
        if alloc.ndim != 2 or alloc.shape[0] != 6:
            raise ValueError(f"allocation: expected shape (6, n), got {alloc.shape}")
        fix(self, "allocation", frozen_array(alloc, alloc.shape, "allocation"))
        names = tuple(self.thruster_names) or tuple(f"T{i + 1}" for i in range(alloc.shape[1]))
        if len(names) != alloc.shape[1]:
            raise ValueError(f"{len(names)} thruster names for {alloc.shape[1]} allocation columns")
        fix(self, "thruster_names", names)

    @property
    def n_thrusters(self) -> int:
        """Number of thrusters (columns of ``allocation``)."""
        return int(self.allocation.shape[1])

    @property
    def net_buoyancy_n(self) -> float:
        """B - W, N; positive means the vehicle floats up."""
        return self.buoyancy_n - self.weight_n


def with_disturbance(
    params: VehicleParams,
    buoyancy_delta_n: float = 0.0,
    damping_scale: ArrayLike | None = None,
) -> VehicleParams:
    """A perturbed copy of ``params`` (the paper's disturbed case, docs/design.md §6).

    Args:
        params: the base parameters (left unchanged).
        buoyancy_delta_n: added to B, N. The paper's +100 % net buoyancy is
            ``params.net_buoyancy_n``.
        damping_scale: vec6 factors applied to both linear and quadratic
            damping per axis (the paper's +90 % heave damping is
            ``[1, 1, 1.9, 1, 1, 1]``); None keeps them.

    Returns:
        A new VehicleParams (same name) with B and the damping changed.
    """
    scale = np.ones(6) if damping_scale is None else frozen_array(damping_scale, (6,), "damping_scale")
    if np.any(scale < 0.0) or not np.all(np.isfinite(scale)):
        raise ValueError("damping_scale must be finite and >= 0")
    return replace(
        params,
        buoyancy_n=params.buoyancy_n + float(buoyancy_delta_n),
        linear_damping=params.linear_damping * scale,
        quadratic_damping=params.quadratic_damping * scale,
    )
