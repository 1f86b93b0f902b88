"""Serial framing: COBS byte stuffing and CRC-16/IBM-3740.

A frame on the serial leg is ``COBS(raw) + b"\\x00"`` where
``raw = version | msg_id | payload | crc16`` and the CRC (big-endian) covers
``version | msg_id | payload``.  See protocol/README.md for the layout.

CRC-16/IBM-3740 (also known as CRC-16/CCITT-FALSE): width 16, poly 0x1021,
init 0xFFFF, refin/refout false, xorout 0x0000, check 0x29B1.  Python's
``binascii.crc_hqx`` computes exactly this non-reflected CCITT CRC, in C.
Because the CRC is appended high byte first, the CRC over a whole valid raw
frame is 0 (the residue of a non-reflected CRC with xorout 0).
"""

from __future__ import annotations

from binascii import crc_hqx
from collections.abc import Iterable

from protocol.errors import CobsError

CRC_INIT = 0xFFFF
CRC_CHECK = 0x29B1  # crc16(b"123456789")
DELIMITER = 0x00


def crc16(data: bytes | bytearray | memoryview, crc: int = CRC_INIT) -> int:
    """CRC-16/IBM-3740 of ``data``; pass a previous result as ``crc`` to continue."""
    return crc_hqx(data, crc)


#: the one-byte COBS codes, ``_CODE[k]`` = ``bytes((k + 1,))`` for a block of k data bytes
_CODE = tuple(bytes((k + 1,)) for k in range(0xFE))


def cobs_encode(data: bytes) -> bytes:
    """Consistent Overhead Byte Stuffing: the result holds no 0x00 byte."""
    if len(data) < 0xFE:  # no block can reach 254 bytes: one code per zero-delimited part
        code = _CODE
        return b"".join([code[len(part)] + part for part in data.split(b"\x00")])
    out = bytearray()
    for part in data.split(b"\x00"):
        while len(part) >= 0xFE:
            out.append(0xFF)
            out += part[:0xFE]
            part = part[0xFE:]
        out.append(len(part) + 1)
        out += part
    return bytes(out)


def cobs_decode(data: bytes | bytearray) -> bytes:
    """Undo :func:`cobs_encode`; raises :class:`CobsError` on a 0x00 or a code past the end."""
    n = len(data)
    if n < 0xFF:  # no 0xFF code can fit: the codes become the zeros, the first is dropped
        buf = bytearray(data)
        i = 0
        while i < n:
            code = buf[i]
            if code == 0:
                raise CobsError(f"COBS: zero byte at offset {i} inside a frame")
            end = i + code
            if end > n:
                raise CobsError(f"COBS: block at offset {i} claims {code - 1} bytes, {n - i - 1} left")
            buf[i] = 0
            i = end
        return bytes(buf[1:])
    out = bytearray()
    i = 0
    while i < n:
        code = data[i]
        if code == 0:
            raise CobsError(f"COBS: zero byte at offset {i} inside a frame")
        end = i + code
        if end > n:
            raise CobsError(f"COBS: block at offset {i} claims {code - 1} bytes, {n - i - 1} left")
        out += data[i + 1 : end]
        i = end
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


def build_frame(version: int, msg_id: int, payload: bytes) -> bytes:
    """Frame arbitrary bytes (no validation): used by the codec and to craft test frames."""
    raw = bytes((version, msg_id)) + payload
    raw += crc_hqx(raw, CRC_INIT).to_bytes(2, "big")
    if len(raw) < 0xFE:  # cobs_encode's short path, with the delimiter in the same join
        code = _CODE
        parts = [code[len(part)] + part for part in raw.split(b"\x00")]
        parts.append(b"\x00")
        return b"".join(parts)
    return cobs_encode(raw) + b"\x00"


def build_frames(version: int, frames: Iterable[tuple[int, bytes]]) -> bytes:
    """The concatenation of :func:`build_frame` over ``(msg_id, payload)`` pairs, in one call.

    For a sender that writes several frames at once (the emulated gateway's tick).
    """
    code = _CODE
    out: list[bytes] = []
    for msg_id, payload in frames:
        raw = bytes((version, msg_id)) + payload
        raw += crc_hqx(raw, CRC_INIT).to_bytes(2, "big")
        if len(raw) < 0xFE:
            out += [code[len(part)] + part for part in raw.split(b"\x00")]
            out.append(b"\x00")
        else:
            out.append(cobs_encode(raw) + b"\x00")
    return b"".join(out)
