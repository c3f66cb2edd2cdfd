"""Fuzz of the wire decoders (hypothesis): any bytes, any JSON, mutated valid records — a decoder
returns a value or raises WireError, never anything else."""

from __future__ import annotations

import json

from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.zenoh import wire
from groundstation.core.types import Telemetry, ThrusterCommand

JSON = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=50),
    lambda children: st.lists(children, max_size=6) | st.dictionaries(st.text(max_size=12), children, max_size=6),
    max_leaves=40,
)
VALID_T = wire.encode_telemetry(Telemetry(seq=7, depth_m=0.3, depth_stamp_s=1.0, received_s=0.0), 1.0)
VALID_C = wire.encode_command(ThrusterCommand(3, (0.1, -0.2, 0.0, 0.5, 0.0, 0.0), 7, True))


def _decodes_or_wire_error(decode, data: bytes) -> None:
    try:
        decode(data)
    except wire.WireError:
        pass


@settings(max_examples=400, deadline=None)
@given(st.binary(max_size=300))
def test_binary_decoders_take_any_bytes(data: bytes) -> None:
    for decode in (wire.decode_telemetry, wire.decode_command, wire.decode_truth, wire.decode_json):
        _decodes_or_wire_error(decode, data)
    _decodes_or_wire_error(lambda d: wire.decode_request(d, wire.LOOP_COMMANDS), data)


@settings(max_examples=400, deadline=None)
@given(
    st.sampled_from([VALID_T, VALID_C]),
    st.lists(st.tuples(st.integers(0, 200), st.integers(0, 255)), min_size=1, max_size=4),
)
def test_mutated_records_decode_or_are_rejected(valid: bytes, flips: list[tuple[int, int]]) -> None:
    buf = bytearray(valid)
    for pos, value in flips:
        buf[pos % len(buf)] = value
    for decode in (wire.decode_telemetry, wire.decode_command):
        _decodes_or_wire_error(decode, bytes(buf))


@settings(max_examples=400, deadline=None)
@given(st.one_of(JSON, st.dictionaries(st.sampled_from(["v", "cmd", "args", "client", "name"]), JSON)), st.booleans())
def test_request_decoder_takes_any_json(obj: object, versioned: bool) -> None:
    if versioned and isinstance(obj, dict):
        obj = {**obj, "v": 1}
    _decodes_or_wire_error(lambda d: wire.decode_request(d, wire.LOOP_COMMANDS), json.dumps(obj).encode())


def test_deep_nesting_and_huge_numbers_are_rejected_with_a_reason() -> None:
    deep = b'{"v":1,"cmd":"arm","args":{"a":' + b"[" * 30000 + b"]" * 30000 + b"}}"
    for payload, reason in (
        (deep, "nested"),
        (b'{"v":1,"cmd":"nudge","args":{"delta_m":1e400}}', "non-finite"),
        (b"[" * 70000, "exceeds"),
    ):
        try:
            wire.decode_request(payload, wire.LOOP_COMMANDS)
            raise AssertionError("accepted")
        except wire.WireError as err:
            assert reason in str(err)
