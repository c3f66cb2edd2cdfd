"""The loop's status record is typed once: every field a real loop writes has its ``LoopStatus`` attribute."""

from __future__ import annotations

import dataclasses
import math

from groundstation.client.status import LoopStatus
from tests.integration.loop_helpers import inproc_loop

RENAMED = {"id": "vehicle_id", "operator": "operator_rejected"}
"""Record keys whose attribute has another name (``id`` is a builtin's name; ``operator`` holds one counter)."""


def test_every_field_of_a_real_status_is_typed() -> None:
    loop, link, _ = inproc_loop(trajectory="paper+heading:2=20")
    try:
        loop.run(3.0)
        record = loop.status()
    finally:
        link.close()
    status = LoopStatus.of(record)
    attributes = {f.name for f in dataclasses.fields(LoopStatus)}
    untyped = sorted(k for k in record if RENAMED.get(k, k) not in attributes)
    assert not untyped, f"status fields without a LoopStatus attribute: {untyped}"
    assert status.seq == record["seq"] and status.state == record["state"] == "ARMED"
    assert status.vehicle_id == "inproc" and status.loop.ticks == record["loop"]["ticks"] > 0
    assert status.link.connected and status.link.received == record["link"]["received"]
    assert len(status.commands) == len(record["commands"]) > 0
    assert math.isclose(status.info.p_term_n, record["info"]["p_term_n"])
    assert set(status.axis) == set(record["axis"]) and status.pilot.rates == tuple(record["pilot"]["rates"])
    assert status.control is None or status.control.holder == (record["control"] or {}).get("holder")
