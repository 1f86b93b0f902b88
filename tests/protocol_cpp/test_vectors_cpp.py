"""The C++ codec (protocol/cpp/daftc_protocol.h) against the golden vectors in protocol/vectors/.

protocol/cpp_tests/vector_runner.cpp is built with g++ and with clang++ (both under ASan and
UBSan); this module turns every vector into a line of the runner's stdin protocol (documented at
the top of vector_runner.cpp) and checks every line the runner prints:

* valid serial vectors: the fields encode to payload_hex and frame_hex; frame_hex decodes to
  exactly one message with that id, payload and every field, which re-encodes to the same bytes;
* valid radio vectors: the fields encode to body_hex; body_hex decodes (with the robot field
  preset, and left untouched) to every field and re-encodes to body_hex;
* invalid serial vectors: the stream yields no message and bumps exactly the named counter, or
  for "range" the frame decodes and <message>_decode returns STATUS_ERR_RANGE;
* invalid radio vectors: radio_body_check or <message>_radio_decode reports the named error.
"""

from __future__ import annotations

import json
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from cpp_build import HOST_COMPILERS, ROOT

from protocol.schema import load_definition

VECTORS = ROOT / "protocol" / "vectors"
VALID: list[dict[str, Any]] = json.loads((VECTORS / "valid.json").read_text())["vectors"]
INVALID: list[dict[str, Any]] = json.loads((VECTORS / "invalid.json").read_text())["vectors"]
COUNTERS = ("frames", "cobs", "oversize", "crc", "truncated", "version", "unknown_id", "bad_length")
#: the robot address preset in the struct before a radio decode; it must survive the decode
RADIO_ROBOT = 23

Block = list[list[str]]  # one command's output: lines split into tokens, without END


def _hex(text: str) -> str:
    return text.lower() if text else "-"


def _field_tokens(fields: dict[str, Any]) -> str:
    return " ".join(f"{k}={v}" for k, v in fields.items())


def _commands() -> list[tuple[str, str]]:
    """(key, command line) for every check; the key says which vector a block belongs to."""
    cmds: list[tuple[str, str]] = [("const", "CONST")]
    for v in VALID:
        name = v["name"]
        if v["leg"] == "serial":
            cmds.append((f"{name}/enc", f"SENC {v['message']} {_field_tokens(v['fields'])}"))
            cmds.append((f"{name}/dec", f"SDEC {_hex(v['frame_hex'])}"))
        else:
            cmds.append((f"{name}/enc", f"RENC {v['message']} {_field_tokens(v['fields'])}"))
            cmds.append((f"{name}/dec", f"RDEC {_hex(v['body_hex'])} {RADIO_ROBOT}"))
    for v in INVALID:
        name = v["name"]
        if v["leg"] == "serial":
            cmds.append((name, f"SDEC {_hex(v['stream_hex'])}"))
        else:
            cmds.append((name, f"RDEC {_hex(v['body_hex'])} {RADIO_ROBOT}"))
    return cmds


@pytest.fixture(scope="module", params=sorted(HOST_COMPILERS))
def runner_output(request: pytest.FixtureRequest, vector_runner: Callable[[str], Path]) -> dict[str, Block]:
    """Build the runner with one host compiler, run every command once, split the output by command."""
    compiler = request.param
    exe = vector_runner(compiler)
    cmds = _commands()
    proc = subprocess.run(
        [str(exe)],
        input="".join(line + "\n" for _, line in cmds),
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, f"vector_runner ({compiler}) exit {proc.returncode}:\n{proc.stderr}"
    assert proc.stderr == "", proc.stderr
    blocks: list[Block] = [[]]
    for line in proc.stdout.splitlines():
        if line == "END":
            blocks.append([])
        else:
            blocks[-1].append(line.split(" "))
    assert blocks[-1] == [], "output does not end with END"
    assert len(blocks) - 1 == len(cmds), "one END per command"
    return {key: block for (key, _), block in zip(cmds, blocks, strict=False)}


def _fields_of(line: list[str]) -> dict[str, str]:
    assert line[0] == "FIELDS", line
    return dict(tok.split("=", 1) for tok in line[1:])


def _expected_fields(fields: dict[str, Any]) -> dict[str, str]:
    return {k: v.lower() if isinstance(v, str) else str(v) for k, v in fields.items()}


def _counters(line: list[str]) -> dict[str, int]:
    assert line[0] == "COUNTERS", line
    values = {k: int(v) for k, v in (tok.split("=") for tok in line[1:])}
    assert tuple(values) == COUNTERS
    return values


def test_constants_match_definition(runner_output: dict[str, Block]) -> None:
    defn = load_definition()
    [line] = runner_output["const"]
    consts = {k: int(v) for k, v in (tok.split("=") for tok in line[1:])}
    header = json.loads((VECTORS / "valid.json").read_text())
    assert consts == {
        "protocol_version": defn.protocol_version,
        "schema_hash": defn.schema_hash,
        "max_payload": defn.max_payload,
        "max_raw_frame": defn.max_raw_frame,
        "max_encoded_frame": defn.max_encoded_frame,
        "radio_max_payload": int(defn.radio["max_payload"]),
        "radio_max_body": defn.radio_max_body,
        "radio_auth_trailer": int(defn.radio["auth_trailer"]),
        "crc_check": int(defn.framing["crc_check"]),
    }
    assert int(header["schema_hash"], 16) == consts["schema_hash"]
    assert header["protocol_version"] == consts["protocol_version"]


def test_vectors_cover_every_message_and_error() -> None:
    """The C++ checks below are only as good as the vectors: every message and leg, every error."""
    defn = load_definition()
    covered = {(v["message"], v["leg"]) for v in VALID}
    wanted = {(m.name, leg) for m in defn.messages for leg in m.legs}
    assert covered == wanted
    errors = {(v["leg"], v["error"]) for v in INVALID}
    serial = {"cobs", "oversize", "crc", "truncated", "version", "unknown_id", "bad_length", "range"}
    assert {e for leg, e in errors if leg == "serial"} == serial
    assert {e for leg, e in errors if leg == "radio"} >= {"unknown_id", "bad_length", "range"}


@pytest.mark.parametrize("vec", [v for v in VALID if v["leg"] == "serial"], ids=lambda v: v["name"])
def test_valid_serial(runner_output: dict[str, Block], vec: dict[str, Any]) -> None:
    defn = load_definition()
    msg_id = defn.by_name[vec["message"]].id
    payload, frame = vec["payload_hex"].lower(), vec["frame_hex"].lower()

    assert runner_output[f"{vec['name']}/enc"] == [["ENC", "ok", payload, frame]]

    push, msg, dec, fields, reenc, counters = runner_output[f"{vec['name']}/dec"]
    assert push == ["PUSH", "ok"]
    assert msg == ["MSG", str(msg_id), payload]
    assert dec == ["DEC", "ok"]
    assert _fields_of(fields) == _expected_fields(vec["fields"])
    assert reenc == ["REENC", payload, frame]
    assert _counters(counters) == {k: int(k == "frames") for k in COUNTERS}


@pytest.mark.parametrize("vec", [v for v in VALID if v["leg"] == "radio"], ids=lambda v: v["name"])
def test_valid_radio(runner_output: dict[str, Block], vec: dict[str, Any]) -> None:
    mdef = load_definition().by_name[vec["message"]]
    body = vec["body_hex"].lower()

    assert runner_output[f"{vec['name']}/enc"] == [["ENC", "ok", body]]

    check, dec, fields, reenc = runner_output[f"{vec['name']}/dec"]
    assert check == ["CHECK", "ok"]
    assert dec == ["DEC", "ok"]
    expected = _expected_fields(vec["fields"])
    if mdef.robot_field:
        assert "robot" not in expected
        expected = {"robot": str(RADIO_ROBOT), **expected}  # preset, left untouched by the decode
    assert _fields_of(fields) == expected
    assert reenc == ["REENC", body]


@pytest.mark.parametrize("vec", [v for v in INVALID if v["leg"] == "serial"], ids=lambda v: v["name"])
def test_invalid_serial(runner_output: dict[str, Block], vec: dict[str, Any]) -> None:
    block = runner_output[vec["name"]]
    *events, counters_line = block
    counts = _counters(counters_line)
    if vec["error"] == "range":
        push, msg, dec = events
        assert push == ["PUSH", "ok"]
        assert msg[0] == "MSG"
        assert dec == ["DEC", "range"]
        assert counts == {k: int(k == "frames") for k in COUNTERS}
    else:
        assert events == [["PUSH", vec["error"]]]
        assert counts == {k: int(k == vec["error"]) for k in COUNTERS}


@pytest.mark.parametrize("vec", [v for v in INVALID if v["leg"] == "radio"], ids=lambda v: v["name"])
def test_invalid_radio(runner_output: dict[str, Block], vec: dict[str, Any]) -> None:
    block = runner_output[vec["name"]]
    # the body is refused by radio_body_check, or accepted there and refused by the decoder
    assert block in ([["CHECK", vec["error"]]], [["CHECK", "ok"], ["DEC", vec["error"]]])
