"""The disturbance classes the study flies, by name (the scenarios themselves are ``config/scenarios/``).

``--case`` takes scenario names or paths, and two group names:

* ``heave``: every shipped class that acts on the depth axis (``HEAVE_CLASSES``):
  the paper's two cases, waves, a payload released or picked up, a tether
  pull, a turbulent current, a slow depth sensor, a weakened thruster and a
  shifted centre of gravity. This is the study's default: today's controllers
  close the loop on depth alone.
* ``all``: every shipped scenario file, including the yaw-moment classes and
  station keeping, which leave the depth unchanged with a heave-only loop
  (they are for heading and position control) and so add runs
  without information to a depth study.

The physical story and parameter range of each class is in its file's
header and the scenarios table of docs/guides/configuration.md.
"""

from __future__ import annotations

from collections.abc import Sequence

from groundstation.config.load import CONFIG_DIR

HEAVE_CLASSES = (
    "nominal",
    "disturbed",
    "waves",
    "payload_drop",
    "payload_pickup",
    "tether_pull",
    "current_gm",
    "slow_depth_sensor",
    "weak_thruster",
    "cg_shift",
)
"""Shipped classes that disturb the depth axis, in the study's order."""

BUOYANCY_OR_FORCE = (
    "disturbed",
    "waves",
    "payload_drop",
    "payload_pickup",
    "tether_pull",
    "current_gm",
    "weak_thruster",
)
"""Classes with a buoyancy or force disturbance on heave (the goal RPD <= 0.2 x PD applies to them)."""


def shipped_scenarios() -> list[str]:
    """Names of every shipped scenario file, nominal and disturbed first."""
    names = sorted(p.stem for p in (CONFIG_DIR / "scenarios").glob("*.toml"))
    first = [n for n in ("nominal", "disturbed") if n in names]
    return first + [n for n in names if n not in first]


def heave_classes() -> list[str]:
    """``HEAVE_CLASSES`` that are shipped here (a checkout without a class simply lacks it)."""
    shipped = set(shipped_scenarios())
    return [c for c in HEAVE_CLASSES if c in shipped]


def expand_cases(cases: Sequence[str]) -> list[str]:
    """``--case`` values with ``heave`` and ``all`` expanded, without repeats, in order."""
    out: list[str] = []
    for c in cases:
        group = heave_classes() if c == "heave" else shipped_scenarios() if c == "all" else [c]
        out.extend(x for x in group if x not in out)
    return out
