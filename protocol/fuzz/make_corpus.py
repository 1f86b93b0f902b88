"""Write the libFuzzer seed corpora for protocol/fuzz/fuzz_frame_decoder.cpp from the golden vectors.

``python -m protocol.fuzz.make_corpus OUTDIR`` creates ``OUTDIR/raw`` (byte streams: every valid
frame, all of them back to back, every invalid stream, every radio body) and ``OUTDIR/structured``
(the record format described at the top of fuzz_frame_decoder.cpp: every valid serial frame and
every invalid one that survives COBS and CRC as a frame record, the rest as garbage records).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path
from typing import Any

from protocol.errors import CobsError
from protocol.framing import cobs_decode, crc16
from protocol.schema import load_definition

VECTORS = Path(__file__).resolve().parents[1] / "vectors"

#: structured-record tag bits (see fuzz_frame_decoder.cpp)
GARBAGE = 0x80
EXPLICIT_VERSION = 0x40
LENGTH_MASK = 0x3F


def frame_record(version: int, msg_id: int, payload: bytes) -> bytes:
    """A structured frame record; its length must fit the tag's 6 bits (0x3F means 'auto')."""
    if len(payload) >= LENGTH_MASK:
        raise ValueError(f"payload of {len(payload)} bytes does not fit a frame record")
    if version == load_definition().protocol_version:
        return bytes((len(payload), msg_id)) + payload
    return bytes((EXPLICIT_VERSION | len(payload), version, msg_id)) + payload


def garbage_records(data: bytes) -> bytes:
    """``data`` as structured garbage records of at most 64 bytes each."""
    out = bytearray()
    for start in range(0, len(data), 64):
        chunk = data[start : start + 64]
        out.append(GARBAGE | (len(chunk) - 1))
        out += chunk
    return bytes(out)


def stream_records(stream: bytes) -> bytes:
    """A serial stream as structured records: frames that pass COBS and CRC become frame records."""
    out = bytearray()
    for part in stream.split(b"\x00"):
        try:
            raw = cobs_decode(part) if part else b""
        except CobsError:
            raw = b""
        if len(raw) >= 4 and crc16(raw) == 0 and len(raw) - 4 < LENGTH_MASK:
            out += frame_record(raw[0], raw[1], raw[2:-2])
        elif part:
            out += garbage_records(part + b"\x00")
    return bytes(out)


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)


def seeds(valid: list[dict[str, Any]], invalid: list[dict[str, Any]]) -> dict[str, dict[str, bytes]]:
    """{"raw": {file name: bytes}, "structured": {...}} from the vectors' JSON lists."""
    defn = load_definition()
    raw: dict[str, bytes] = {}
    structured: dict[str, bytes] = {}
    frames = bytearray()
    records = bytearray()
    for v in valid:
        name = _safe(v["name"])
        if v["leg"] == "serial":
            frame = bytes.fromhex(v["frame_hex"])
            payload = bytes.fromhex(v["payload_hex"])
            msg_id = defn.by_name[v["message"]].id
            raw[f"valid-{name}"] = frame
            frames += frame
            rec = frame_record(defn.protocol_version, msg_id, payload)
            structured[f"valid-{name}"] = rec
            records += rec
        else:
            raw[f"radio-{name}"] = bytes.fromhex(v["body_hex"])
    raw["valid-all-frames"] = bytes(frames)
    structured["valid-all-frames"] = bytes(records)
    for v in invalid:
        name = _safe(v["name"])
        if v["leg"] == "serial":
            stream = bytes.fromhex(v["stream_hex"])
            raw[f"invalid-{name}"] = stream
            structured[f"invalid-{name}"] = stream_records(stream)
        else:
            raw[f"radio-invalid-{name}"] = bytes.fromhex(v["body_hex"])
    return {"raw": raw, "structured": structured}


def write(outdir: Path) -> dict[str, int]:
    """Write both corpora under ``outdir``; return how many seeds each got."""
    valid = json.loads((VECTORS / "valid.json").read_text())["vectors"]
    invalid = json.loads((VECTORS / "invalid.json").read_text())["vectors"]
    counts: dict[str, int] = {}
    for mode, files in seeds(valid, invalid).items():
        target = outdir / mode
        target.mkdir(parents=True, exist_ok=True)
        for name, data in files.items():
            (target / name).write_bytes(data)
        counts[mode] = len(files)
    return counts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m protocol.fuzz.make_corpus", description=__doc__.split("\n")[0]
    )
    parser.add_argument("outdir", type=Path)
    args = parser.parse_args(argv)
    counts = write(args.outdir)
    sys.stderr.write(", ".join(f"{mode}: {n} seeds" for mode, n in counts.items()) + f" in {args.outdir}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
