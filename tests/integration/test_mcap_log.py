"""The MCAP run log of real runs: every channel and tick, valid schemas, and what a SIGKILL leaves."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path
from types import SimpleNamespace

import jsonschema
from mcap.reader import make_reader

from groundstation.logs import mcap_log
from groundstation.logs.mcap_channels import ALL_SCHEMAS, TOPIC_SCHEMA
from groundstation.logs.readers import read_run
from groundstation.logs.sinks import RunLog, log_paths, open_sinks
from tests.integration.loop_helpers import inproc_loop, sigkill_run_when


class QueuedRequests:
    """Operator requests handed to the loop at its next tick (the zenoh port's role, in this thread)."""

    def __init__(self) -> None:
        self.pending: list[SimpleNamespace] = []
        self.answers: list[tuple[str, bool]] = []
        self.rejected = 0

    def ask(self, cmd: str, **args: object) -> None:
        self.pending.append(
            SimpleNamespace(
                cmd=cmd, args=args, client=None, respond=lambda ok, reason, c=cmd: self.answers.append((c, ok))
            )
        )

    def poll(self) -> list[SimpleNamespace]:
        out, self.pending = self.pending, []
        return out

    def publish_status(self, status: dict[str, object]) -> None:
        pass


def test_an_mcap_of_a_real_run_holds_every_channel_and_tick_with_valid_schemas_and_matches_the_csv(
    tmp_path: Path,
) -> None:
    loop, _, _ = inproc_loop("leonard", "disturbed", "rpd")
    log = RunLog(open_sinks(tmp_path / "run.csv", "both", loop.params.n_thrusters))
    loop.recorder, loop.operator = log, (ops := QueuedRequests())
    loop.run(3.0)
    ops.ask("set_controller", name="pd")
    ops.ask("set_gains", gains={"kp_n_m": -1.0})  # refused: an event too
    loop.run(4.0)
    ops.ask("disarm")
    loop.run(4.5)
    log.close()
    assert ops.answers == [("set_controller", True), ("set_gains", False), ("disarm", True)]
    assert log.errors == [] and log.paths == log_paths(tmp_path / "run.csv", "both")
    csv_cols = read_run(tmp_path / "run.csv")
    n_ticks = len(csv_cols["t_s"])
    with open(tmp_path / "run.mcap", "rb") as f:  # the mcap library's indexed reader: summary and statistics
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics is not None
        topics = {ch.id: ch.topic for ch in summary.channels.values()}
        assert set(topics.values()) == set(TOPIC_SCHEMA)
        counts: Counter[str] = Counter()
        validators: dict[int, jsonschema.Draft202012Validator] = {}
        for schema, channel, message in reader.iter_messages():
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            if schema.id not in validators:
                jsonschema.Draft202012Validator.check_schema(json.loads(schema.data))
                validators[schema.id] = jsonschema.Draft202012Validator(json.loads(schema.data))
            validators[schema.id].validate(json.loads(message.data))
            assert schema.name == TOPIC_SCHEMA[channel.topic]
            counts[channel.topic] += 1
            assert json.loads(channel.metadata["units"])  # every channel names its units
    for topic in ("/tick", "/telemetry", "/reference", "/estimate", "/controller", "/command", "/pose"):
        assert counts[topic] == n_ticks, topic
    assert (
        counts["/operator"] == 3
        and counts["/safety"] >= 1
        and counts["/log"] == counts["/operator"] + counts["/safety"]
    )
    assert {k: summary.statistics.channel_message_counts[i] for i, k in topics.items()} == dict(counts)
    mcap_cols = read_run(tmp_path / "run.mcap")
    assert set(mcap_cols) == set(csv_cols)
    for name, values in csv_cols.items():  # the same numbers and words as the CSV, tick by tick
        assert [str(v) for v in mcap_cols[name]] == [str(v) for v in values], name
    assert "operator set_gains: refused" in " ".join(mcap_cols["event"])
    assert ALL_SCHEMAS["rpd.Tick"]["properties"]["depth_meas_m"]["description"].endswith("[m]")


def test_a_sigkilled_run_leaves_an_mcap_readable_up_to_its_last_chunk(tmp_path: Path) -> None:
    log = tmp_path / "kill.csv"
    mcap = tmp_path / "kill.mcap"

    def readable_ticks() -> int:
        try:
            return len(mcap_log.read(mcap)["tick"]) if mcap.exists() else 0
        except ValueError:  # header written, no tick yet
            return 0

    seen = sigkill_run_when(
        "kl", 3, ["--log", str(log)], lambda: (n := readable_ticks()) > 150 and n, "150 ticks in the MCAP"
    )
    contents = mcap_log.McapContents()
    list(mcap_log.messages(mcap, contents))
    assert not contents.complete  # no footer: the process had no chance to finish the file
    cols = mcap_log.read(mcap)
    ticks = [int(t) for t in cols["tick"]]
    assert len(ticks) >= seen and ticks == list(range(ticks[0], ticks[0] + len(ticks)))  # whole chunks, in order
    assert "ARMED" in cols["state"]  # (a busy machine may add a FAILSAFE: stale telemetry)
    csv_ticks = [int(t) for t in read_run(log)["tick"]]
    n = min(len(ticks), len(csv_ticks))
    assert n >= seen and ticks[:n] == csv_ticks[:n], (len(ticks), len(csv_ticks))  # the two agree tick by tick
