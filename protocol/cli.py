"""daftc protocol: inspect the wire protocol and check this installation's codec.

    daftc protocol info              messages, ids, sizes and budgets
    daftc protocol selftest          every golden vector through the Python codec
    daftc protocol decode HEX|FILE   decode serial frames (hex text of any length, or a raw capture file)
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import protocol
from protocol.errors import ProtocolError
from protocol.schema import load_definition
from protocol.vectors.make import INVALID, VALID


def _info(_: argparse.Namespace) -> int:
    d = load_definition()
    print(f"daftc protocol v{d.protocol_version}, schema hash 0x{d.schema_hash:08X}")
    print(f"serial frame: COBS(version|id|payload|CRC-16/IBM-3740) + 0x00, "
          f"payload <= {d.max_payload} B, encoded <= {d.max_encoded_frame} B")
    print(f"radio body:   id|fields <= {d.radio_max_body} B (+{d.radio['auth_trailer']} B auth trailer "
          f"reserved, nRF24L01 max {d.radio['max_payload']} B)")
    print()
    print(f"{'message':<14} {'id':>4}  {'payload':>7}  {'frame':>5}  {'radio':>5}  legs")
    for m in d.messages:
        frame = m.payload_size + 4 + 2  # version, id, CRC; one COBS code byte; the delimiter
        radio = str(m.radio_body_size) if "radio" in m.legs else "-"
        print(f"{m.name:<14} 0x{m.id:02X}  {m.payload_size:>7}  {frame:>5}  {radio:>5}  {', '.join(m.legs)}")
    return 0


def _selftest(_: argparse.Namespace) -> int:
    valid: list[dict[str, Any]] = json.loads(Path(VALID).read_text())["vectors"]
    invalid: list[dict[str, Any]] = json.loads(Path(INVALID).read_text())["vectors"]
    classes = {c.NAME: c for c in protocol.MESSAGE_CLASSES}
    failures: list[str] = []
    for v in valid:
        cls = classes[v["message"]]
        fields = {k: bytes.fromhex(x) if isinstance(x, str) else x for k, x in v["fields"].items()}
        if v["leg"] == "radio":
            if cls.ROBOT_FIELD:
                fields = {"robot": 0, **fields}
            ok = protocol.decode_radio(bytes.fromhex(v["body_hex"])) == cls(**fields)
        else:
            ok = protocol.FrameDecoder().feed(bytes.fromhex(v["frame_hex"])) == [cls(**fields)]
        if not ok:
            failures.append(v["name"])
    for v in invalid:
        if v["leg"] != "serial":
            continue
        dec = protocol.FrameDecoder()
        out = dec.feed(bytes.fromhex(v["stream_hex"]))
        if out or dec.counters[v["error"]] != 1 or dec.errors != 1:
            failures.append(v["name"])
    total = len(valid) + sum(1 for v in invalid if v["leg"] == "serial")
    print(f"daftc protocol v{protocol.PROTOCOL_VERSION} schema 0x{protocol.SCHEMA_HASH:08X}: "
          f"{total - len(failures)}/{total} golden vectors pass")
    for name in failures:
        print(f"  FAILED {name}")
    return 1 if failures else 0


class DecodeInputError(ProtocolError):
    """``daftc protocol decode`` was given something that is neither hex text nor a readable file."""


_HEX_DIGITS = frozenset("0123456789abcdefABCDEF")


def _not_hex(text: str) -> str:
    """Why ``text`` (whitespace removed) is not hex, or "" if it is."""
    for i, c in enumerate(text):
        if c not in _HEX_DIGITS:
            return f"{c!r} at position {i} is not a hex digit"
    return ""


def decode_input(arg: str) -> bytes:
    """The bytes ``daftc protocol decode ARG`` means: hex text (whitespace ignored) when ARG is made
    of hex digits only, else the raw contents of the file ARG (``./NAME`` for a file named like hex).

    The hex is never probed as a file name first: a long capture is far past the OS's 255-byte
    limit on a name, which made the probe itself fail.
    """
    text = "".join(arg.split())
    if not text:
        raise DecodeInputError("nothing to decode: the argument is empty "
                               "(give hex such as 03010101010101030c0f00, or a capture file)")
    why = _not_hex(text)
    if not why:
        if len(text) % 2:
            raise DecodeInputError(f"odd number of hex digits ({len(text)}): each byte is two digits")
        return bytes.fromhex(text)
    shown = arg if len(arg) <= 60 else arg[:57] + "..."
    try:
        data = Path(arg).read_bytes()
    except FileNotFoundError:
        if "/" in arg or "." in arg:  # meant as a path
            raise DecodeInputError(f"{shown}: no such file") from None
        raise DecodeInputError(f"{shown!r} is neither hex ({why}) nor an existing file") from None
    except IsADirectoryError:
        raise DecodeInputError(f"{shown}: is a directory, not a capture file") from None
    except OSError as exc:
        raise DecodeInputError(f"{shown!r} is neither hex ({why}) nor a readable file "
                               f"({exc.strerror or exc})") from None
    if not data:
        raise DecodeInputError(f"{shown}: the file is empty, nothing to decode")
    return data


def _decode(args: argparse.Namespace) -> int:
    data = decode_input(args.data)
    decoder = protocol.FrameDecoder()
    for msg in decoder.feed(data):
        print(msg)
    bad = {k: v for k, v in decoder.counters.items() if v and k != "frames"}
    tail = f", {decoder.pending} bytes after the last delimiter not decoded (an unfinished frame)" \
        if decoder.pending else ""
    print(f"{decoder.counters['frames']} frames decoded from {len(data)} bytes"
          + (f", errors: {bad}" if bad else "") + tail, file=sys.stderr)
    return 1 if bad or decoder.pending else 0


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("protocol", help="inspect the wire protocol and self-check the codec",
                       description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ps = p.add_subparsers(dest="protocol_command", metavar="ACTION")
    ps.required = True
    ps.add_parser("info", help="list messages, ids, sizes and budgets").set_defaults(func=_info)
    ps.add_parser("selftest", help="run every golden vector through the Python codec").set_defaults(
        func=_selftest)
    d = ps.add_parser("decode", help="decode serial frames from hex text or a capture file",
                      description="Decode serial frames.  An argument of hex digits only (spaces allowed, "
                      "any length) is hex; anything else is a file of raw captured bytes (write ./NAME "
                      "for a file whose name looks like hex).  Exit 1 if a frame is bad or unfinished.")
    d.add_argument("data", metavar="HEX|FILE", help="hex string of frames, or a file of raw bytes")
    d.set_defaults(func=_decode)
