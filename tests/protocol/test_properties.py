"""Hypothesis properties of the Python codec."""

from __future__ import annotations

import dataclasses
from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

import protocol
from protocol.schema import MessageDef, load_definition
from protocol.stream import ERROR_COUNTERS

DEFN = load_definition()
CLASSES = {c.NAME: c for c in protocol.MESSAGE_CLASSES}


def _field_strategy(f: Any) -> st.SearchStrategy[Any]:
    if f.is_bytes:
        return st.binary(min_size=f.size, max_size=f.size)
    if f.enum:
        return st.sampled_from(sorted(DEFN.enums[f.enum].values()))
    if f.flags:
        bits = list(DEFN.flags[f.flags].values())
        return st.sets(st.sampled_from(bits)).map(lambda s: sum(1 << b for b in s))
    return st.integers(f.lo, f.hi)


def _message_strategy(mdef: MessageDef) -> st.SearchStrategy[protocol.Message]:
    cls = CLASSES[mdef.name]
    return st.fixed_dictionaries({f.name: _field_strategy(f) for f in mdef.fields}).map(lambda kw: cls(**kw))


ANY_SERIAL = st.one_of(*[_message_strategy(m) for m in DEFN.messages if "serial" in m.legs])
ANY_RADIO = st.one_of(*[_message_strategy(m) for m in DEFN.messages if "radio" in m.legs])


@given(ANY_SERIAL)
def test_serial_roundtrip(msg: protocol.Message) -> None:
    frame = protocol.encode_frame(msg)
    assert frame[-1] == 0 and 0 not in frame[:-1]
    assert len(frame) <= protocol.MAX_ENCODED_FRAME
    assert protocol.FrameDecoder().feed(frame) == [msg]
    assert protocol.decode_payload(msg.MSG_ID, msg.pack()) == msg


@given(ANY_RADIO, st.integers(0, 31))
def test_radio_roundtrip(msg: protocol.Message, robot: int) -> None:
    body = protocol.encode_radio(msg)
    assert len(body) <= protocol.RADIO_MAX_BODY
    back = protocol.decode_radio(body, robot=robot)
    if msg.ROBOT_FIELD:
        assert back == dataclasses.replace(msg, robot=robot)
    else:
        assert back == msg


@settings(max_examples=300)
@given(st.binary(max_size=600), st.lists(st.integers(1, 200), max_size=8))
def test_any_bytes_only_count_errors_and_stay_bounded(data: bytes, cuts: list[int]) -> None:
    decoder = protocol.FrameDecoder()
    previous = dict(decoder.counters)
    pos = 0
    for cut in [*cuts, len(data)]:
        chunk, pos = data[pos : pos + cut], pos + cut
        for msg in decoder.feed(chunk):  # never raises; whatever comes out is valid
            assert isinstance(msg, protocol.MESSAGE_CLASSES)
        assert decoder.pending <= protocol.MAX_ENCODED_FRAME - 1
        assert all(decoder.counters[k] >= previous[k] for k in previous)
        previous = dict(decoder.counters)
    nonempty = sum(1 for part in data.split(b"\x00")[:-1] if part)
    assert decoder.counters["frames"] + sum(decoder.counters[k] for k in ERROR_COUNTERS) <= nonempty + 1


@settings(max_examples=300)
@given(st.binary(max_size=300), ANY_SERIAL, st.integers(1, 64))
def test_garbage_then_delimiter_then_frame_yields_the_frame(
    garbage: bytes, msg: protocol.Message, chunk: int
) -> None:
    stream = garbage + b"\x00" + protocol.encode_frame(msg)
    decoder = protocol.FrameDecoder()
    out: list[protocol.Message] = []
    for i in range(0, len(stream), chunk):
        out += decoder.feed(stream[i : i + chunk])
    assert out[-1:] == [msg]


@given(st.lists(ANY_SERIAL, min_size=1, max_size=20), st.integers(1, 97))
def test_back_to_back_frames_in_any_chunking(msgs: list[protocol.Message], chunk: int) -> None:
    stream = b"".join(protocol.encode_frame(m) for m in msgs)
    decoder = protocol.FrameDecoder()
    out: list[protocol.Message] = []
    for i in range(0, len(stream), chunk):
        out += decoder.feed(stream[i : i + chunk])
    assert out == msgs and decoder.errors == 0


@given(ANY_SERIAL, st.integers(0, 200), st.integers(0, 7))
def test_a_single_bit_flip_is_never_accepted(msg: protocol.Message, pos: int, bit: int) -> None:
    frame = bytearray(protocol.encode_frame(msg))
    frame[pos % (len(frame) - 1)] ^= 1 << bit
    decoder = protocol.FrameDecoder()
    assert decoder.feed(bytes(frame) + b"\x00") == []
    assert decoder.errors >= 1
