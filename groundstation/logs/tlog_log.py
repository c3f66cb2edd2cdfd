"""A MAVLink ``.tlog`` run: the ground station's per-tick records and the vehicle's own messages.

``read`` gives the CSV's columns from the ``rpd.tick`` records the run log
writes into the link's ``.tlog`` (``logs.tlog_recorder``; float32, so
values agree with the CSV to ~7 significant digits). ``message_series`` gives
any message type's fields over time (the vehicle's SCALED_PRESSURE2, ATTITUDE,
the pilot input sent, ...), for a ``.tlog`` recorded by any tool (MAVProxy,
QGroundControl), e.g. for identification.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

from drivers.mavlink.connection import mavlink_connection
from groundstation.control import registry
from groundstation.core.types import AXES
from groundstation.logs.columns import Columns
from groundstation.logs.tlog_recorder import ARRAY_NAME, CODES, STATES, TLOG_PARTS

GCS_SYSTEM_ID = 200


def messages(path: str | Path) -> Iterator[Any]:
    """Every parsed message of a ``.tlog``, in order (its ``_timestamp``: the UNIX receive time, s)."""
    if not Path(path).is_file():
        raise OSError(f"{path}: no such file")
    conn = mavlink_connection(str(path), robust_parsing=True)
    try:
        while True:
            msg = conn.recv_msg()
            if msg is None:
                return
            if msg.get_type() != "BAD_DATA":
                yield msg
    finally:
        conn.close()


def read(path: str | Path) -> Columns:
    """The columns of the ground station's ``rpd.tick`` records in a ``.tlog``.

    Raises:
        ValueError: no ``rpd.tick`` record (a ``.tlog`` recorded by another tool: use ``message_series``).
    """
    names = registry.names()
    ticks: list[dict[str, Any]] = []
    current: dict[str, Any] | None = None
    current_usec = -1
    for msg in messages(path):
        kind = msg.get_type()
        if kind == "DEBUG_FLOAT_ARRAY" and msg.get_srcSystem() == GCS_SYSTEM_ID and _name(msg.name) == ARRAY_NAME:
            if msg.array_id == 0 or msg.time_usec != current_usec:
                current = {"t_s": msg.time_usec / 1e6, "event": []}
                current_usec = msg.time_usec
                ticks.append(current)
            assert current is not None
            if msg.array_id < len(TLOG_PARTS):
                current.update(zip(TLOG_PARTS[msg.array_id], msg.data))
            else:
                current["cmd"] = list(msg.data[1 : 1 + int(msg.data[0])])
        elif kind == "STATUSTEXT" and msg.get_srcSystem() == GCS_SYSTEM_ID and current is not None:
            current["event"].append(_name(msg.text))
    if not ticks:
        raise ValueError(
            f"{path}: no ground-station tick records ({ARRAY_NAME}) in this .tlog (recorded by another tool?)"
        )
    return _columns(ticks, names)


def _columns(ticks: list[dict[str, Any]], controllers: tuple[str, ...]) -> Columns:
    nan = math.nan
    cols: Columns = {"t_s": [t["t_s"] for t in ticks]}
    numeric = [c for part in TLOG_PARTS for c in part if c not in CODES]
    for c in numeric:
        cols[c] = [float(t.get(c, nan)) for t in ticks]
    cols["state"] = [_index(STATES, t.get("state_code")) for t in ticks]
    cols["controller"] = [_index(controllers, t.get("controller_code")) for t in ticks]
    cols["axes"] = [",".join(a for i, a in enumerate(AXES) if int(t.get("axes_mask", 0)) >> i & 1) for t in ticks]
    n = _n_thrusters(ticks)
    for k in range(n):
        cols[f"cmd_{k}"] = [float(t["cmd"][k]) if "cmd" in t else nan for t in ticks]
    cols["event"] = ["; ".join(t["event"]) for t in ticks]
    return cols


def _n_thrusters(ticks: list[dict[str, Any]]) -> int:
    return max((len(t.get("cmd", [])) for t in ticks), default=0)


def _index(names: tuple[str, ...], code: Any) -> str:
    i = int(code) if code is not None and code == code else -1
    return names[i] if 0 <= i < len(names) else ""


def _name(v: Any) -> str:
    return (v.decode(errors="replace") if isinstance(v, bytes) else str(v)).rstrip("\x00")


def message_series(
    path: str | Path, types: Iterable[str], source_system: int | None = None
) -> dict[str, dict[str, list[Any]]]:
    """For each message type, its fields over the ``.tlog`` (``time_s``: the log's UNIX stamp, s).

    Args:
        types: MAVLink message names, e.g. ``("SCALED_PRESSURE2", "ATTITUDE", "MANUAL_CONTROL")``.
        source_system: keep only messages from this system id (None: all).
    """
    wanted = set(types)
    out: dict[str, dict[str, list[Any]]] = {t: {} for t in wanted}
    for msg in messages(path):
        kind = msg.get_type()
        if kind not in wanted or (source_system is not None and msg.get_srcSystem() != source_system):
            continue
        series = out[kind]
        series.setdefault("time_s", []).append(getattr(msg, "_timestamp", math.nan))
        for field in msg.get_fieldnames():
            series.setdefault(field, []).append(getattr(msg, field))
    return out
