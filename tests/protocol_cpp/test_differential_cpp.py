"""The C++ and the Python stream decoders agree on mangled streams, not only on the vectors.

Seeded streams are built from the golden frames and then mangled (bit flips, dropped and inserted
bytes, stray delimiters, garbage runs, frames with another version or id, over-long runs).  Each
stream goes through ``protocol.FrameDecoder`` and through the C++ decoder (the vector runner,
built with clang++ under ASan and UBSan), and the two must report the same messages with the
same field values, in the same order, and the same error counts.  (Python's decoder also does
the range check, so its ``frames + range`` are the C++ ``frames``.)
"""

from __future__ import annotations

import json
import subprocess
from collections.abc import Callable
from pathlib import Path

import numpy as np
from cpp_build import ROOT

import protocol
from protocol.framing import build_frame, cobs_encode
from protocol.schema import load_definition

SEED = 20261213
N_STREAMS = 400
VALID = json.loads((ROOT / "protocol" / "vectors" / "valid.json").read_text())["vectors"]
FRAMES = [bytes.fromhex(v["frame_hex"]) for v in VALID if v["leg"] == "serial"]
FRAME_COUNTERS = ("cobs", "oversize", "crc", "truncated", "version", "unknown_id", "bad_length")


def _mangle(frame: bytes, rng: np.random.Generator) -> bytes:
    data = bytearray(frame)
    kind = int(rng.integers(0, 10))
    if kind == 0 and len(data) > 1:  # flip one bit of the body
        i = int(rng.integers(0, len(data) - 1))
        data[i] ^= 1 << int(rng.integers(0, 8))
    elif kind == 1 and len(data) > 2:  # drop a byte
        del data[int(rng.integers(0, len(data) - 1))]
    elif kind == 2:  # insert a random byte (maybe a delimiter)
        data.insert(int(rng.integers(0, len(data))), int(rng.integers(0, 256)))
    elif kind == 3:  # garbage run without delimiter
        data[:0] = rng.integers(1, 256, size=int(rng.integers(1, 90)), dtype=np.uint8).tobytes()
    elif kind == 4:  # another protocol version or an unknown id, with a correct CRC
        payload = bytes(rng.integers(0, 256, size=int(rng.integers(0, 40)), dtype=np.uint8))
        version = int(rng.choice([protocol.PROTOCOL_VERSION, 0, 2, 255]))
        data = bytearray(build_frame(version, int(rng.integers(0, 256)), payload))
    elif kind == 5:  # a random payload for a known id, with a correct CRC: range errors
        mdef = load_definition().messages[int(rng.integers(0, len(load_definition().messages)))]
        size = mdef.payload_size + int(rng.choice([0, 0, 0, -1, 1]))
        payload = bytes(rng.integers(0, 256, size=max(size, 0), dtype=np.uint8))
        data = bytearray(build_frame(protocol.PROTOCOL_VERSION, mdef.id, payload))
    elif kind == 6:  # idle fill
        data[:0] = b"\x00" * int(rng.integers(1, 4))
    elif kind == 7:  # an over-long run of 0xFF
        data[:0] = b"\xff" * int(rng.integers(60, 300))
    elif kind == 9:  # a frame too short to hold version, id and CRC
        data = bytearray(
            cobs_encode(bytes(rng.integers(0, 256, size=int(rng.integers(0, 4)), dtype=np.uint8)))
        )
        data.append(0)
    return bytes(data)  # kind 8: the frame unchanged


def _streams() -> list[bytes]:
    rng = np.random.default_rng(SEED)
    streams = []
    for _ in range(N_STREAMS):
        parts = [
            _mangle(FRAMES[int(rng.integers(0, len(FRAMES)))], rng) for _ in range(int(rng.integers(1, 6)))
        ]
        streams.append(b"".join(parts))
    return streams


def _python_view(stream: bytes) -> tuple[list[tuple[int, dict[str, str]]], dict[str, int]]:
    dec = protocol.FrameDecoder()
    msgs = dec.feed(stream)
    defn = load_definition()
    out = []
    for m in msgs:
        mdef = defn.by_id[m.MSG_ID]
        fields = {}
        for f in mdef.fields:
            v = getattr(m, f.name)
            fields[f.name] = v.hex() if isinstance(v, bytes) else str(int(v))
        out.append((m.MSG_ID, fields))
    return out, dict(dec.counters)


def test_cpp_and_python_decoders_agree(vector_runner: Callable[[str], Path]) -> None:
    streams = _streams()
    proc = subprocess.run(
        [str(vector_runner("clang++"))],
        input="".join(f"SDEC {s.hex() or '-'}\n" for s in streams),
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    blocks = proc.stdout.split("END\n")[:-1]
    assert len(blocks) == len(streams)
    totals = dict.fromkeys(("frames", "range", *FRAME_COUNTERS), 0)
    for stream, block in zip(streams, blocks, strict=True):
        lines = [line.split(" ") for line in block.splitlines()]
        cpp_msgs = []
        cpp_range = 0
        pending_id = -1
        for i, line in enumerate(lines):
            if line[0] == "MSG":
                pending_id = int(line[1])
            elif line == ["DEC", "range"]:
                cpp_range += 1
            elif line[0] == "FIELDS":
                cpp_msgs.append((pending_id, dict(tok.split("=", 1) for tok in line[1:])))
            assert line[0] in ("PUSH", "MSG", "DEC", "FIELDS", "REENC", "COUNTERS"), (i, line)
        cpp_counts = {k: int(v) for k, v in (tok.split("=") for tok in lines[-1][1:])}
        py_msgs, py_counts = _python_view(stream)
        assert cpp_msgs == py_msgs, stream.hex()
        assert cpp_range == py_counts["range"], stream.hex()
        assert cpp_counts["frames"] == py_counts["frames"] + py_counts["range"], stream.hex()
        for k in FRAME_COUNTERS:
            assert cpp_counts[k] == py_counts[k], (k, stream.hex())
        for k in totals:
            totals[k] += py_counts[k]
    # the mangling reached every kind of outcome, so the agreement above means something
    assert all(n > 0 for n in totals.values()), totals
