"""Argument value types: argparse ``type=`` callables that parse and check one value, once.

Each takes the text of one command-line value and returns it typed (a number in its range, a
loaded vehicle preset, an axis set, ...), or raises ``argparse.ArgumentTypeError`` with the
reason; argparse then names the option, and ``OneLineParser`` prints it as one line, exit 2:
``groundstation run: error: argument --rate: must be > 0, got 0``.

Every command's ``add_arguments`` may use these (the command modules of ``launch``, the firmware
rig, identification and the study too): this module imports only the loop's lower layers, and
those only inside the functions that need them, so building the parser stays cheap.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from groundstation.control.estimation.depth_fusion import FusionParams
    from groundstation.core.params import VehicleParams

ENDPOINT_PROTOCOLS = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream", "serial")
"""The zenoh endpoint protocols ``--connect`` / ``--listen`` accept."""

MAX_RATE_HZ = 1000.0
"""The fastest control rate ``run`` accepts."""


def _bad(reason: str) -> argparse.ArgumentTypeError:
    return argparse.ArgumentTypeError(reason.replace("\n", " "))


def _number(text: str, kind: type[float] | type[int]) -> float:
    try:
        value = kind(text)
    except ValueError:
        raise _bad(f"invalid {kind.__name__} value: {text!r}") from None
    if not math.isfinite(value):
        raise _bad(f"must be a finite number, got {value}")
    return value


def finite(text: str) -> float:
    """A finite float (``nan`` and ``inf`` refused)."""
    return _number(text, float)


def positive(text: str) -> float:
    """A float > 0."""
    value = _number(text, float)
    if value <= 0:
        raise _bad(f"must be > 0, got {value:g}")
    return value


def non_negative(text: str) -> float:
    """A float >= 0."""
    value = _number(text, float)
    if value < 0:
        raise _bad(f"must be >= 0, got {value:g}")
    return value


def positive_int(text: str) -> int:
    """An integer > 0."""
    value = int(_number(text, int))
    if value <= 0:
        raise _bad(f"must be > 0, got {value}")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0."""
    value = int(_number(text, int))
    if value < 0:
        raise _bad(f"must be >= 0, got {value}")
    return value


def int_in(lo: int, hi: int, what: str = "") -> Callable[[str], int]:
    """An integer in ``lo..hi`` (e.g. a port 1..65535, a SITL instance 0..9)."""

    def parse(text: str) -> int:
        value = int(_number(text, int))
        if not lo <= value <= hi:
            raise _bad(f"expected {what + ' ' if what else ''}{lo}..{hi}, got {value}")
        return value

    parse.__name__ = "int"
    return parse


port = int_in(1, 65535, "a port")
"""A TCP/UDP port number."""


def rate_hz(text: str) -> float:
    """A control rate, Hz: > 0 and at most ``MAX_RATE_HZ``."""
    value = positive(text)
    if value > MAX_RATE_HZ:
        raise _bad(f"at most {MAX_RATE_HZ:g} Hz, got {value:g}")
    return value


def existing_file(text: str) -> str:
    """A file that exists (the path as given)."""
    if not Path(text).is_file():
        raise _bad(f"{text}: no such file")
    return text


def existing_path(text: str) -> str:
    """A file or directory that exists (the path as given)."""
    if not Path(text).exists():
        raise _bad(f"{text}: no such file")
    return text


def vehicle_id(text: str) -> str:
    """A vehicle id: one zenoh key chunk (non-empty, none of ``/ * $ ? #`` or spaces)."""
    if not text or any(c in text for c in "/*$?# "):
        raise _bad(f"{text!r} must be non-empty, without / * $ ? # or spaces")
    return text


def endpoint(text: str) -> str:
    """A zenoh endpoint ``PROTOCOL/ADDRESS``, e.g. ``tcp/127.0.0.1:7447``."""
    proto, sep, address = text.partition("/")
    if not sep or proto not in ENDPOINT_PROTOCOLS or not address:
        raise _bad(f"{text!r} is not a zenoh endpoint (PROTOCOL/ADDRESS, e.g. tcp/127.0.0.1:7447)")
    return text


def link_url(text: str) -> str:
    """``zenoh`` or ``mavlink:URL``."""
    if text != "zenoh" and not (text.startswith("mavlink:") and len(text) > len("mavlink:")):
        raise _bad(f"expected 'zenoh' or 'mavlink:URL', got {text!r}")
    return text


def _checked(fn: Callable[[], Any], option: str) -> Any:
    """``fn()``, with any error of a project parser turned into the option's one-line reason."""
    try:
        return fn()
    except Exception as err:  # each spec parser raises its own error type; all mean "bad value"
        text = str(err).replace("\n", " ")
        raise _bad(text[len(option) + 2 :] if text.startswith(f"{option}: ") else text) from None


@dataclass(frozen=True)
class VehiclePreset:
    """``--vehicle`` loaded: the name or path as given (it also finds the gains file) and its parameters."""

    name: str
    params: VehicleParams

    def __str__(self) -> str:
        return self.name


def vehicle_preset(text: str) -> VehiclePreset:
    """A vehicle preset name or ``PATH.toml``, loaded and checked (``config.load.load_vehicle``)."""
    from groundstation.config.load import load_vehicle

    return VehiclePreset(text, _checked(lambda: load_vehicle(text), "--vehicle"))


def vehicle_name(text: str) -> str:
    """A vehicle preset name or path that loads (kept as given: the runs load it where they fly)."""
    vehicle_preset(text)
    return text


def axes(text: str) -> tuple[str, ...]:
    """Closed-loop axes (``z``, ``z,yaw``, ``all``, ...) -> an ``AxisSet`` in eta order."""
    from groundstation.core.types import parse_axes

    return _checked(lambda: parse_axes(text), "--axes")


def gain_item(text: str) -> tuple[str, str]:
    """``KEY=VALUE`` of ``--gain`` -> (key, value text); the key and value are checked against the
    chosen controller's gains once every option is known (``run_options.resolve``)."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise _bad(f"{text}: expected KEY=VALUE")
    return key.strip(), value.strip()


def fusion_item(text: str) -> str:
    """One ``KEY=VALUE`` of ``--fusion`` (a known key, a number but for ``mode``), kept as given."""
    from groundstation.control.estimation.depth_fusion import fusion_from_items

    _checked(lambda: fusion_from_items([text]), "--fusion")
    return text


class FusionAction(argparse.Action):
    """``--fusion KEY=VALUE`` (repeatable) -> one ``FusionParams`` of every item given so far."""

    def __call__(
        self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any, option: str | None = None
    ) -> None:
        from groundstation.control.estimation.depth_fusion import fusion_from_items

        items = [*getattr(namespace, "fusion_items", []), str(values)]
        try:
            fusion: FusionParams = fusion_from_items(items)
        except ValueError as err:
            parser.error(f"argument {'/'.join(self.option_strings)}: {err}")
        namespace.fusion_items = items
        setattr(namespace, self.dest, fusion)


def faults(option: str) -> Callable[[str], Any]:
    """A fault-relay spec (``delay=50ms,loss=10%``) -> its parsed faults (``drivers.faults``)."""

    def parse(text: str) -> Any:
        from drivers.faults.injection import parse_faults

        return _checked(lambda: parse_faults(text), option)

    parse.__name__ = "faults"
    return parse
