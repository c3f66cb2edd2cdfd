"""The control loop on the shipped simulator in this process: operator commands, the tick record."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from drivers.zenoh import wire
from groundstation.control import registry
from groundstation.control.schema import Gain
from groundstation.logs.csv_recorder import COLUMNS, Recorder, read_log, row_values
from groundstation.runtime import commands
from tests.integration.loop_helpers import inproc_loop


def _edited(g: Gain, value: object) -> object:
    """Another valid value of gain ``g``."""
    if g.kind == "bool":
        return not value
    if g.kind == "choice":
        return next(c for c in g.choices if c != value)
    x = float(value)  # type: ignore[arg-type]
    y = x * 1.25 if math.isfinite(x) and x > 0.0 else 0.5
    return y if y <= g.high else 0.5 * (x + max(g.low, 0.0))  # within the gain's bounds


@pytest.mark.parametrize("name", registry.names())
def test_every_controller_s_gains_can_be_edited_through_the_operator_interface_and_read_back(name: str) -> None:
    loop, _, _ = inproc_loop("leonard", "nominal", "rpd", trajectory="hold:0.2")
    loop.run(2.0)
    assert loop.handle("set_controller", {"name": name}, loop.clock())[0] or name == "rpd"
    before = loop.status()["gains"]
    active = [g for g in registry.spec(name).gains if g.name in before]  # the active axes' gains (here: depth)
    assert active and len(active) == len(before)
    for g in active:
        value = _edited(g, before[g.name])
        ok, reason = loop.handle("set_gains", {"gains": {g.name: value}}, loop.clock())
        assert ok, f"{name}.{g.name} = {value!r} refused: {reason}"
        loop.run(loop.t_s + 0.05)  # a few ticks on the new gains, still flying
        shown = loop.status()
        assert shown["gains"][g.name] == value and shown["state"] == "ARMED", (g.name, shown["reason"])
        assert shown["controller"] == name
    after = loop.status()["gains"]
    assert all(after[g.name] != before[g.name] for g in active)  # earlier edits are kept


def test_bad_gains_are_refused_with_the_key_and_change_nothing() -> None:
    loop, _, _ = inproc_loop("leonard", "nominal", "pid", trajectory="hold:0.2")
    before = loop.status()["gains"]
    for gains, word in (
        ({"max_force_n": 10.0}, "max_force_n"),
        ({"pos_p_1_s": -1.0}, "pos_p_1_s"),
        ({"vel_p_1_s": "fast"}, "vel_p_1_s"),
    ):
        ok, reason = loop.handle("set_gains", {"gains": gains}, loop.clock())
        assert not ok and word in reason
    assert loop.status()["gains"] == before


def test_the_handlers_answer_every_command_of_the_wire_schema() -> None:
    assert set(commands.HANDLERS) == set(wire.LOOP_COMMANDS)
    loop, _, _ = inproc_loop()
    assert loop.handle("fly", {}, loop.clock()) == (False, "unknown command 'fly'")
    ok, reason = loop.handle("nudge", {}, loop.clock())
    assert not ok and reason.startswith("bad request")


def test_a_tick_returns_the_record_that_the_recorder_and_the_status_show(tmp_path: Path) -> None:
    loop, link, _ = inproc_loop("leonard", "disturbed", "rpd")
    loop.run(3.0)
    with Recorder(tmp_path / "one.csv", loop.params.n_thrusters) as rec:
        loop.recorder = rec
        record = loop.tick(link.wait_newer(loop.last.telemetry.seq, 1.0), loop.clock())
    assert record is loop.last and record.state == "ARMED" and record.control is not None
    assert record.command.commands == record.allocation.commands and record.command.armed
    assert record.heave_force_cmd_n == record.heave.command  # no switch: no bumpless offset
    assert record.truth_depth_m == link.truth_depth(record.telemetry.seq)
    row = read_log(tmp_path / "one.csv")
    assert row["tick"] == [str(record.tick)] and float(row["heave_force_cmd_n"][0]) == record.heave_force_cmd_n
    assert float(row["k_hat"][0]) == record.k_hat and len(row_values(record)) == len(COLUMNS) - 1
    status = loop.status()
    assert (status["seq"], status["t_s"], status["state"]) == (record.tick, record.t_s, "ARMED")
    assert status["heave_force_n"] == record.heave_force_alloc_n
    assert status["info"]["p_term_n"] == record.heave.p_term and status["k_hat"] == record.k_hat
    with pytest.raises(AttributeError):
        record.state = "DISARMED"  # type: ignore[misc]
