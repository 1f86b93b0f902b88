"""protocol.gen_cpp on definitions other than the shipped one: the generator, not just its output.

A synthetic definition exercises what definition.yaml does not use yet (i8/i32 bounds at the
type's limits, an enum with gaps, a 16-bit flag set, bytesN fields, a radio message without a
robot field, a message with nothing to check).  Its header must compile warning-free for the AVR
and the host, and the generic vector runner built on it must encode exactly what Python's
``struct`` packing plus ``protocol.framing.build_frame`` produce, and refuse what is out of range.
"""

from __future__ import annotations

import struct
import subprocess
from pathlib import Path
from typing import Any

import pytest
from cpp_build import AVR_COMPILER, CPP_TESTS, HOST_COMPILERS, SANITIZE, compile_cpp

from protocol.framing import build_frame
from protocol.gen_cpp import render
from protocol.schema import Definition, load_definition_text

SYNTHETIC = """
protocol_version: 7
framing: {crc: CRC-16/IBM-3740, crc_check: 0x29B1, crc_byte_order: big, delimiter: 0x00, max_payload: 40}
radio: {max_payload: 32, auth_trailer: 8, max_body: 24}
enums:
  mode: {idle: 0, slow: 2, fast: 5}
flags:
  wide: {a: 0, b: 9, c: 15}
messages:
  - name: EDGES
    id: 0x21
    legs: [serial, radio]
    direction: host->robot
    robot_field: true
    fields:
      - {name: robot, type: u8, max: 9}
      - {name: small, type: i8, min: -100, max: 100}
      - {name: big, type: i32}
      - {name: positive, type: i32, min: 1}
      - {name: counter, type: u32, max: 4000000000}
      - {name: mode, type: u8, enum: mode}
      - {name: bits, type: u16, flags: wide}
      - {name: key, type: bytes3}
  - name: PLAIN
    id: 0x22
    legs: [radio, serial]
    direction: robot->host
    fields:
      - {name: blob, type: bytes6}
      - {name: any, type: u16}
"""


@pytest.fixture(scope="module")
def defn() -> Definition:
    return load_definition_text(SYNTHETIC)


@pytest.fixture(scope="module")
def header_dir(defn: Definition, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("synthetic_header")
    (out / "daftc_protocol.h").write_text(render(defn))
    return out


def test_synthetic_header_shape(header_dir: Path) -> None:
    text = (header_dir / "daftc_protocol.h").read_text()
    assert "constexpr uint8_t PROTOCOL_VERSION = 7u;" in text
    assert "#define DAFTC_LIMITS_EXACT 0" in text  # the enum has gaps
    assert "(m.mode != 0u && m.mode != 2u && m.mode != 5u)" in text
    assert "(m.bits & 0x7DFEu) != 0u" in text
    assert "constexpr uint16_t WIDE_C = 0x8000u;" in text
    assert "if (m.positive < 1L) return STATUS_ERR_RANGE;" in text
    assert "L(big, (-2147483647L - 1), 2147483647L, 0x0UL)" in text
    assert "static inline Status plain_validate(const Plain& m) {\n    (void)m;" in text
    assert "EDGES_RADIO_BODY_SIZE = 20u;" in text


@pytest.mark.parametrize("compiler", ["avr-g++", *sorted(HOST_COMPILERS)])
def test_synthetic_header_compiles(compiler: str, header_dir: Path, tmp_path: Path) -> None:
    command = AVR_COMPILER if compiler == "avr-g++" else HOST_COMPILERS[compiler]
    compile_cpp(command, [CPP_TESTS / "use_everything.cpp"], tmp_path / "ue.o", "-c", header_dir=header_dir)


def _pack(defn: Definition, name: str, fields: dict[str, Any], leg: str) -> bytes:
    mdef = defn.by_name[name]
    chosen = mdef.fields if leg == "serial" else mdef.radio_fields
    values = [bytes.fromhex(fields[f.name]) if f.is_bytes else fields[f.name] for f in chosen]
    body = struct.pack(mdef.struct_format(leg), *values)
    return body if leg == "serial" else bytes((mdef.id,)) + body


EDGES_OK = [
    {"robot": 9, "small": -100, "big": -(2**31), "positive": 1, "counter": 4000000000, "mode": 5,
     "bits": 0x8201, "key": "00ff10"},
    {"robot": 0, "small": 100, "big": 2**31 - 1, "positive": 2**31 - 1, "counter": 0, "mode": 0,
     "bits": 0, "key": "000000"},
]  # fmt: skip
EDGES_BAD = [
    ("robot", 10),
    ("small", -101),
    ("small", 101),
    ("positive", 0),
    ("positive", -5),
    ("counter", 4000000001),
    ("mode", 1),
    ("mode", 3),
    ("bits", 0x0002),
]


@pytest.fixture(scope="module")
def synthetic_runner(header_dir: Path) -> Path:
    """The generic vector runner built on the synthetic header (clang++, ASan + UBSan)."""
    exe = header_dir / "vector_runner"
    compile_cpp(
        HOST_COMPILERS["clang++"], [CPP_TESTS / "vector_runner.cpp"], exe, *SANITIZE, header_dir=header_dir
    )
    return exe


def _run(exe: Path, commands: list[str]) -> list[list[str]]:
    proc = subprocess.run(
        [str(exe)], input="".join(c + "\n" for c in commands), capture_output=True, text=True, check=False
    )
    assert proc.returncode == 0, proc.stderr
    return [line.split(" ") for line in proc.stdout.splitlines() if line != "END"]


def _tokens(fields: dict[str, Any]) -> str:
    return " ".join(f"{k}={v}" for k, v in fields.items())


def test_synthetic_codec_matches_python_packing(defn: Definition, synthetic_runner: Path) -> None:
    plain = {"blob": "0102000304ff", "any": 65535}
    cases = [("EDGES", f) for f in EDGES_OK] + [("PLAIN", plain)]
    commands: list[str] = []
    for name, fields in cases:
        commands.append(f"SENC {name} {_tokens(fields)}")
        radio_fields = {k: v for k, v in fields.items() if k != "robot"}
        commands.append(f"RENC {name} {_tokens(radio_fields)}")
    out = _run(synthetic_runner, commands)
    assert len(out) == 2 * len(cases)
    for i, (name, fields) in enumerate(cases):
        payload = _pack(defn, name, fields, "serial")
        frame = build_frame(7, defn.by_name[name].id, payload)
        assert out[2 * i] == ["ENC", "ok", payload.hex(), frame.hex()]
        assert out[2 * i + 1] == ["ENC", "ok", _pack(defn, name, fields, "radio").hex()]


def test_synthetic_codec_refuses_out_of_range(defn: Definition, synthetic_runner: Path) -> None:
    commands: list[str] = []
    payloads: list[bytes] = []
    for key, value in EDGES_BAD:
        fields = {**EDGES_OK[0], key: value}
        commands.append(f"SENC EDGES {_tokens(fields)}")
        # the same values on the wire (each fits its wire type): the decoder must refuse them too
        payloads.append(_pack(defn, "EDGES", fields, "serial"))
        commands.append(f"SDEC {build_frame(7, 0x21, payloads[-1]).hex()}")
    out = _run(synthetic_runner, commands)
    assert len(out) == 5 * len(EDGES_BAD)  # ENC; PUSH, MSG, DEC, COUNTERS
    for n, ((key, value), payload) in enumerate(zip(EDGES_BAD, payloads, strict=True)):
        enc, push, msg, dec, _counters = out[5 * n : 5 * n + 5]
        assert enc == ["ENC", "range", "-", "-"], (key, value)
        assert push == ["PUSH", "ok"]
        assert msg == ["MSG", str(0x21), payload.hex()]
        assert dec == ["DEC", "range"], (key, value)


def test_render_refuses_what_the_header_cannot_express() -> None:
    empty = SYNTHETIC.replace("      - {name: blob, type: bytes6}\n      - {name: any, type: u16}\n", "")
    empty = empty.replace(
        "    direction: robot->host\n    fields:\n", "    direction: robot->host\n    fields: []\n"
    )
    with pytest.raises(ValueError, match="empty payload"):
        render(load_definition_text(empty))
