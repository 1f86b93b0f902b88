"""The Python codec passes every golden vector (the C++ codec's test reads the same files)."""

import json
from pathlib import Path
from typing import Any

import pytest

import protocol
from protocol.vectors.make import INVALID, VALID

_VALID: list[dict[str, Any]] = json.loads(Path(VALID).read_text())["vectors"]
_INVALID: list[dict[str, Any]] = json.loads(Path(INVALID).read_text())["vectors"]
_CLASSES = {c.NAME: c for c in protocol.MESSAGE_CLASSES}


def _fields(v: dict[str, Any]) -> dict[str, Any]:
    cls = _CLASSES[v["message"]]
    out = {}
    for name, value in v["fields"].items():
        is_bytes = isinstance(value, str)
        out[name] = bytes.fromhex(value) if is_bytes else value
    if v["leg"] == "radio" and cls.ROBOT_FIELD:
        out = {"robot": 0, **out}
    return out


def test_vectors_cover_every_message_on_every_leg() -> None:
    covered = {(v["message"], v["leg"]) for v in _VALID}
    wanted = {(c.NAME, leg) for c in protocol.MESSAGE_CLASSES for leg in c.LEGS}
    assert covered == wanted
    errors = {v["error"] for v in _INVALID}
    assert errors == set(protocol.COUNTER_NAMES) - {"frames"}


@pytest.mark.parametrize("vec", _VALID, ids=[v["name"] for v in _VALID])
def test_valid_vector(vec: dict[str, Any]) -> None:
    cls = _CLASSES[vec["message"]]
    msg = cls(**_fields(vec))
    if vec["leg"] == "serial":
        assert msg.pack().hex() == vec["payload_hex"]
        assert protocol.encode_frame(msg).hex() == vec["frame_hex"]
        decoder = protocol.FrameDecoder()
        assert decoder.feed(bytes.fromhex(vec["frame_hex"])) == [msg]
        assert decoder.errors == 0
    else:
        assert protocol.encode_radio(msg).hex() == vec["body_hex"]
        assert protocol.decode_radio(bytes.fromhex(vec["body_hex"]), robot=0) == msg


@pytest.mark.parametrize("vec", _INVALID, ids=[v["name"] for v in _INVALID])
def test_invalid_vector(vec: dict[str, Any]) -> None:
    if vec["leg"] == "serial":
        decoder = protocol.FrameDecoder()
        assert decoder.feed(bytes.fromhex(vec["stream_hex"])) == []
        bumped = {k: c for k, c in decoder.counters.items() if c}
        assert bumped == {vec["error"]: 1}
        fr = vec.get("foreign_ready")
        want = None if fr is None else (fr["protocol_version"], fr["schema_hash"])
        assert decoder.foreign_ready == want
    else:
        kinds = {"unknown_id": protocol.errors.UnknownMessageError,
                 "bad_length": protocol.errors.LengthError, "range": protocol.ValidationError}
        with pytest.raises(kinds[vec["error"]]):
            protocol.decode_radio(bytes.fromhex(vec["body_hex"]))


def test_committed_generated_files_are_fresh() -> None:
    from protocol import gen_docs, gen_python
    from protocol.vectors import make

    assert gen_python.main(["--check"]) == 0, "run: python -m protocol.generate"
    assert make.main(["--check"]) == 0, "run: python -m protocol.generate"
    assert gen_docs.main(["--check"]) == 0, "run: python -m protocol.generate"
