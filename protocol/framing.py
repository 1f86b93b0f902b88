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

from cobs import cobs as _cobs

from protocol.errors import CobsError

CRC_INIT = 0xFFFF
CRC_CHECK = 0x29B1  # crc16(b"123456789")
DELIMITER = 0x00


def crc16(data: bytes | bytearray | memoryview, crc: int = CRC_INIT) -> int:
    """CRC-16/IBM-3740 of ``data``; pass a previous result as ``crc`` to continue."""
    return crc_hqx(data, crc)


def cobs_encode(data: bytes | bytearray) -> bytes:
    """Consistent Overhead Byte Stuffing: the result holds no 0x00 byte.

    PyPI's ``cobs`` package (its C extension) does the work: about 20x faster than the
    hand-written Python this module had (``python bench/codec.py`` measures both).
    """
    return _cobs.encode(data)


def cobs_decode(data: bytes | bytearray) -> bytes:
    """Undo :func:`cobs_encode`; raises :class:`CobsError` on a 0x00 or a code past the end."""
    try:
        return _cobs.decode(data)
    except _cobs.DecodeError as exc:
        raise CobsError(f"COBS: {exc} ({len(data)}-byte frame)") from None


def build_frame(version: int, msg_id: int, payload: bytes) -> bytes:
    """Frame arbitrary bytes (no validation): used by the codec and to craft test frames."""
    raw = bytes((version, msg_id)) + payload
    return _cobs.encode(raw + crc_hqx(raw, CRC_INIT).to_bytes(2, "big")) + b"\x00"


def build_frames(version: int, frames: Iterable[tuple[int, bytes]]) -> bytes:
    """The concatenation of :func:`build_frame` over ``(msg_id, payload)`` pairs, in one call.

    For a sender that writes several frames at once (the emulated gateway's tick).
    """
    return b"".join([build_frame(version, msg_id, payload) for msg_id, payload in frames])
