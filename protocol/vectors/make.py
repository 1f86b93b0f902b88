"""Write the golden vectors ``valid.json`` and ``invalid.json`` from the definition.

``python -m protocol.vectors.make`` rewrites them; ``--check`` exits 1 when the
committed files differ from what the current definition and codec produce.

valid.json:   {"protocol_version", "schema_hash", "vectors": [
                 {"name", "message", "leg": "serial", "fields", "payload_hex", "frame_hex"} |
                 {"name", "message", "leg": "radio", "fields", "body_hex"}]}
              bytesN field values are hex strings; radio vectors omit the robot field.
invalid.json: {"vectors": [{"name", "leg": "serial", "stream_hex", "error"[, "foreign_ready"]} |
                           {"name", "leg": "radio", "body_hex", "error"}]}
              error is a FrameDecoder counter name (cobs, oversize, truncated, crc,
              version, unknown_id, bad_length, range).
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
from pathlib import Path
from typing import Any

from protocol.codec import encode_frame, encode_radio
from protocol.framing import build_frame, cobs_encode, crc16
from protocol.generated import write_or_check
from protocol.messages import MESSAGE_CLASSES, PROTOCOL_VERSION, SCHEMA_HASH, Message
from protocol.schema import FieldDef, MessageDef, load_definition

HERE = Path(__file__).parent
VALID = HERE / "valid.json"
INVALID = HERE / "invalid.json"


def _value(
    f: FieldDef, case: str, defn_flags: dict[str, dict[str, int]], enums: dict[str, dict[str, int]]
) -> Any:
    if f.is_bytes:
        pattern = {"min": b"\x00" * f.size, "max": b"\xff" * f.size, "zero": b"\x00" * f.size}
        return pattern.get(case, bytes((0xA0 + i) & 0xFF for i in range(f.size)))
    assert f.lo is not None and f.hi is not None
    if f.enum:
        values = sorted(enums[f.enum].values())
        return {"min": values[0], "max": values[-1], "zero": values[0]}.get(case, values[len(values) // 2])
    if f.flags:
        mask = sum(1 << b for b in defn_flags[f.flags].values())
        return {"min": 0, "max": mask, "zero": 0}.get(case, mask & 0x5555_5555 or mask)
    if case == "min":
        return f.lo
    if case == "max":
        return f.hi
    if case == "zero":
        return min(max(0, f.lo), f.hi)
    if case == "negative":
        return max(f.lo, -(f.hi // 3) - 1) if f.lo < 0 else (f.hi - f.lo) // 3 + f.lo
    return f.lo + (f.hi - f.lo) * 2 // 3  # "typical"


CASES = ("zero", "min", "max", "negative", "typical")


def _json_fields(msg: Message, mdef: MessageDef, leg: str) -> dict[str, Any]:
    fields = mdef.fields if leg == "serial" else mdef.radio_fields
    out: dict[str, Any] = {}
    for f in fields:
        v = getattr(msg, f.name)
        out[f.name] = v.hex() if isinstance(v, bytes) else int(v)
    return out


def valid_vectors() -> dict[str, Any]:
    defn = load_definition()
    classes = {c.NAME: c for c in MESSAGE_CLASSES}
    vectors: list[dict[str, Any]] = []
    for mdef in defn.messages:
        cls = classes[mdef.name]
        seen: set[bytes] = set()
        for case in CASES:
            kwargs = {f.name: _value(f, case, defn.flags, defn.enums) for f in mdef.fields}
            msg = cls(**kwargs)
            payload = msg.pack()
            if payload in seen:
                continue
            seen.add(payload)
            if "serial" in mdef.legs:
                vectors.append(
                    {
                        "name": f"{mdef.name}/serial/{case}",
                        "message": mdef.name,
                        "leg": "serial",
                        "fields": _json_fields(msg, mdef, "serial"),
                        "payload_hex": payload.hex(),
                        "frame_hex": encode_frame(msg).hex(),
                    }
                )
            if "radio" in mdef.legs:
                vectors.append(
                    {
                        "name": f"{mdef.name}/radio/{case}",
                        "message": mdef.name,
                        "leg": "radio",
                        "fields": _json_fields(msg, mdef, "radio"),
                        "body_hex": encode_radio(msg).hex(),
                    }
                )
    return {"protocol_version": PROTOCOL_VERSION, "schema_hash": f"0x{SCHEMA_HASH:08X}", "vectors": vectors}


def _raw_frame(raw: bytes) -> bytes:
    """COBS-frame ``raw`` (which already holds its CRC, right or wrong)."""
    return cobs_encode(raw) + b"\x00"


def _with_crc(raw: bytes) -> bytes:
    c = crc16(raw)
    return raw + bytes((c >> 8, c & 0xFF))


#: a READY of the next version, 20 bytes long: only its first 5 bytes (version, hash) are frozen
FOREIGN_READY_HASH = 0xA1B2C3D4
FOREIGN_READY_PREFIX = struct.pack("<BI", (PROTOCOL_VERSION % 255) + 1, FOREIGN_READY_HASH)


def invalid_vectors() -> dict[str, Any]:
    v = PROTOCOL_VERSION
    cmd = struct.pack("<BHhhBH", 1, 7, 100, -100, 1, 100)
    good = build_frame(v, 0x10, cmd)
    flipped = bytearray(_with_crc(bytes((v, 0x10)) + cmd))
    flipped[-1] ^= 0x01
    payload_flip = bytearray(_with_crc(bytes((v, 0x10)) + cmd))
    payload_flip[4] ^= 0x80
    flipped_v2 = bytearray(_with_crc(bytes(((v % 255) + 1, 0x10)) + cmd))
    flipped_v2[-1] ^= 0x01

    def command(robot: int, duty: int, flags: int, expiry: int) -> bytes:
        return build_frame(v, 0x10, struct.pack("<BHhhBH", robot, 7, duty, 0, flags, expiry))

    config = struct.pack("<BBHBBI4s", 126, 1, 10000, 3, 1, 1, b"dftc")
    serial: list[tuple[str, bytes, str]] = [
        ("crc/last-bit-flipped", _raw_frame(bytes(flipped)), "crc"),
        ("crc/payload-bit-flipped", _raw_frame(bytes(payload_flip)), "crc"),
        ("cobs/code-past-end", bytes((0x09, 0x01, 0x10, 0x02)) + b"\x00", "cobs"),
        ("cobs/last-code-past-end", good[:-1] + b"\x7f\x00", "cobs"),
        ("oversize/70-bytes", b"\x01" * 70 + b"\x00", "oversize"),
        ("oversize/long-run", b"\xff" * 300 + b"\x00", "oversize"),
        ("truncated/3-bytes", _raw_frame(bytes((v, 0x10, 0x00))), "truncated"),
        ("truncated/1-byte", b"\x02\x05\x00", "truncated"),
        ("version/v2-command", build_frame((v % 255) + 1, 0x10, cmd), "version"),
        ("version/v0-command", build_frame(0, 0x10, cmd), "version"),
        ("unknown_id/0x55", build_frame(v, 0x55, cmd), "unknown_id"),
        ("unknown_id/0x00", build_frame(v, 0x00, b""), "unknown_id"),
        ("bad_length/command-short", build_frame(v, 0x10, cmd[:-1]), "bad_length"),
        ("bad_length/command-long", build_frame(v, 0x10, cmd + b"\x00"), "bad_length"),
        ("bad_length/estop-empty", build_frame(v, 0x30, b""), "bad_length"),
        ("range/command-duty-300", command(1, 300, 1, 100), "range"),
        ("range/command-robot-32", command(32, 0, 1, 100), "range"),
        ("range/command-expiry-0", command(1, 0, 1, 0), "range"),
        ("range/command-flag-bit7", command(1, 0, 0x80, 9), "range"),
        (
            "range/ready-role-7",
            build_frame(v, 0x02, struct.pack("<BIIBHB", v, SCHEMA_HASH, 0, 7, 0, 0)),
            "range",
        ),
        ("range/config-channel-126", build_frame(v, 0x40, config), "range"),
        # two rules broken at once: the first in README rule 7's order is the one counted
        ("oversize/broken-stuffing", b"\x50" + b"\x01" * 69 + b"\x00", "oversize"),
        ("crc/and-foreign-version", _raw_frame(bytes(flipped_v2)), "crc"),
        ("version/and-unknown-id", build_frame((v % 255) + 1, 0x55, cmd), "version"),
        ("unknown_id/and-bad-length", build_frame(v, 0x55, b""), "unknown_id"),
        ("bad_length/and-out-of-range", build_frame(v, 0x10, struct.pack("<BHhhB", 40, 7, 999, 0, 0xFF)),
         "bad_length"),
        # the size limit sits on the encoded length: 65 bytes before the delimiter pass, 66 do not
        ("unknown_id/60-byte-payload", build_frame(v, 0x55, bytes(range(1, 61))), "unknown_id"),
        ("oversize/61-byte-payload", build_frame(v, 0x55, bytes(range(1, 62))), "oversize"),
        # another version: counted and dropped; a READY's frozen prefix is recorded whatever its length
        ("version/v2-ready-longer", build_frame((v % 255) + 1, 0x02, FOREIGN_READY_PREFIX + bytes(15)),
         "version"),
    ]
    radio: list[tuple[str, bytes, str]] = [
        ("unknown_id/radio-hello", bytes((0x01, v, 0, 0, 0, 0)), "unknown_id"),
        ("unknown_id/radio-0x99", bytes((0x99,)) + cmd[1:], "unknown_id"),
        ("bad_length/radio-command-short", bytes((0x10,)) + cmd[1:-1], "bad_length"),
        ("bad_length/radio-empty", b"", "bad_length"),
        ("range/radio-command-duty-minus-256", b"\x10" + struct.pack("<HhhBH", 7, -256, 0, 1, 100), "range"),
        ("unknown_id/radio-pose", bytes((0x12,)) + bytes(12), "unknown_id"),
        ("unknown_id/radio-link-stats", bytes((0x20,)) + bytes(23), "unknown_id"),
        ("unknown_id/radio-25-bytes-unknown-id", bytes((0x99,)) + bytes(24), "unknown_id"),
        ("bad_length/radio-25-bytes", bytes((0x11,)) + bytes(24), "bad_length"),
        ("bad_length/radio-32-bytes", bytes((0x10,)) + bytes(31), "bad_length"),
        ("bad_length/radio-estop-id-only", bytes((0x30,)), "bad_length"),
    ]
    out: list[dict[str, Any]] = [
        {"name": n, "leg": "serial", "stream_hex": b.hex(), "error": e} for n, b, e in serial
    ]
    for vec in out:  # what a receiver must record of a foreign READY (README, serial rule 4)
        if vec["name"] == "version/v2-ready-longer":
            vec["foreign_ready"] = {"protocol_version": (v % 255) + 1, "schema_hash": FOREIGN_READY_HASH}
    out += [{"name": n, "leg": "radio", "body_hex": b.hex(), "error": e} for n, b, e in radio]
    return {"vectors": out}


def _dump(obj: dict[str, Any]) -> str:
    return json.dumps(obj, indent=1) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Write protocol/vectors/{valid,invalid}.json.")
    parser.add_argument("--check", action="store_true", help="exit 1 if the committed vectors are stale")
    args = parser.parse_args(argv)
    files = {VALID: _dump(valid_vectors()), INVALID: _dump(invalid_vectors())}
    return write_or_check(files, args.check, "python -m protocol.vectors.make")


if __name__ == "__main__":
    sys.exit(main())
