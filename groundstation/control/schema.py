"""Gains schemas: each gain declared once with its unit, range and one-line meaning.

A law's module declares its gains as a tuple of ``Gain`` (e.g. ``pd.PD_GAINS``);
its gains record checks itself against that tuple (``check``), and the
controller registry, the TOML loader, ``--gain``, the operator's ``set_gains``,
the TUI's gains editor and the docs' gains table all read the same tuple.
Errors name the gain: ``GainsError(path, key, reason)``, a ValueError with the
fields of ``groundstation.config.load.ConfigError``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

Kind = Literal["number", "bool", "choice"]


class GainsError(ValueError):
    """A gains mapping is invalid: names the source, the key and the reason."""

    def __init__(self, path: str, key: str, reason: str) -> None:
        self.path, self.key, self.reason = str(path), key, reason
        super().__init__(f"{self.path}: {key}: {reason}")


@dataclass(frozen=True, slots=True)
class Gain:
    """One gain of a controller.

    Attributes:
        name: the key in TOML tables, ``--gain``, ``set_gains`` and logs (unit suffix
            where it has one, e.g. ``kp_n_m``).
        unit: SI unit, or "1" for a pure number, "-" for a flag or a choice.
        doc: one line: what it does, with the paper's equation where it has one.
        kind: "number", "bool" or "choice".
        low, high: bounds of a number (``low_open``: > low, else >= low; high inclusive).
        allow_inf: +inf is accepted (e.g. an unbounded K_hat, the paper's law).
        choices: the accepted strings of a choice.
        axis: the pose axis the gain acts on ("x" ... "yaw"), or "" for a gain every
            axis shares (a controller reports the gains of its active axes only).
    """

    name: str
    unit: str
    doc: str
    kind: Kind = "number"
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    allow_inf: bool = False
    choices: tuple[str, ...] = ()
    axis: str = ""

    def check(self, value: Any) -> float | bool | str:
        """The value in its canonical type (numbers as float).

        Raises:
            GainsError: wrong type or outside the range (path "(gains)").
        """
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise GainsError("(gains)", self.name, f"must be true or false, got {value!r}")
            return value
        if self.kind == "choice":
            if value not in self.choices:
                raise GainsError("(gains)", self.name, f"must be one of {', '.join(self.choices)}, got {value!r}")
            return str(value)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise GainsError("(gains)", self.name, f"must be a number, got {value!r}")
        x = float(value)
        finite_ok = math.isfinite(x) or (self.allow_inf and x == math.inf)
        below = x <= self.low if self.low_open else x < self.low
        if not finite_ok or below or x > self.high:
            raise GainsError("(gains)", self.name, f"must be {self.range_text()}, got {value!r}")
        return x

    def parse(self, text: str) -> float | bool | str:
        """A value typed as text (``--gain KEY=VALUE``, the TUI's editor), checked.

        Raises:
            GainsError: as ``check``.
        """
        t = text.strip()
        if self.kind == "bool":
            value: Any = {"true": True, "false": False, "1": True, "0": False}.get(t.lower(), t)
        elif self.kind == "choice":
            value = t
        else:
            try:
                value = float(t)
            except ValueError:
                value = t
        return self.check(value)

    def range_text(self) -> str:
        """The accepted values in words, e.g. "> 0", "in [0, 1]", "true|false"."""
        if self.kind == "bool":
            return "true|false"
        if self.kind == "choice":
            return "|".join(self.choices)
        low = f"{'>' if self.low_open else '>='} {self.low:g}" if self.low > -math.inf else ""
        if self.high < math.inf:
            return f"in {'(' if self.low_open else '['}{self.low:g}, {self.high:g}]" if low else f"<= {self.high:g}"
        text = low or "finite"
        return text + (" (inf allowed)" if self.allow_inf else "")


Schema = tuple[Gain, ...]


def names(schema: Schema) -> tuple[str, ...]:
    """The gain names of a schema, in declaration order."""
    return tuple(g.name for g in schema)


def for_axes(schema: Schema, axes: Iterable[str]) -> Schema:
    """The gains of ``schema`` that apply on ``axes``: the shared ones and those of these axes."""
    active = set(axes)
    return tuple(g for g in schema if not g.axis or g.axis in active)


def check(schema: Schema, values: Mapping[str, Any]) -> None:
    """Check each gain of ``schema`` present in ``values`` (a gains record checks itself with this).

    Raises:
        GainsError: the first gain that is out of range or of the wrong type.
    """
    for g in schema:
        if g.name in values:
            g.check(values[g.name])


def merge(schema: Schema, values: Mapping[str, Any], base: Mapping[str, Any] | None, path: str) -> dict[str, Any]:
    """``base`` overridden by ``values``: every gain of ``schema``, in its canonical type.

    Raises:
        GainsError: an unknown key, a missing one (no base), a wrong type or range.
    """
    allowed = names(schema)
    for key in values:
        if key not in allowed:
            raise GainsError(path, str(key), f"unknown gain; allowed: {', '.join(allowed)}")
    merged = {**(base or {}), **values}
    out: dict[str, Any] = {}
    for g in schema:
        if g.name not in merged:
            raise GainsError(path, g.name, "missing")
        try:
            out[g.name] = g.check(merged[g.name])
        except GainsError as err:
            raise GainsError(path, err.key, err.reason) from None
    return out


def culprit(message: str, keys: Iterable[str]) -> str:
    """The longest of ``keys`` that a record's error message names, else "(gains)"."""
    return next((k for k in sorted(keys, key=len, reverse=True) if k in message), "(gains)")
