"""protocol/stream.py's last_error says what was wrong with a refused frame (issue 20 survivors).

The decoder counts a bad frame and keeps its error in ``last_error`` (what ``daftc protocol
decode`` and the logs show): a CRC error names the CRC it computed over the frame and the one the
frame carries, a short frame its length, an oversize frame the bound, a wrong length the message.
The full mutation run left these texts and fields free (the counters were pinned).
"""

from __future__ import annotations

from binascii import crc_hqx

import protocol
from protocol.errors import CrcError, LengthError, OversizeError, TruncatedError
from protocol.framing import cobs_encode
from protocol.stream import FrameDecoder


def test_a_crc_error_names_the_computed_and_the_received_crc() -> None:
    raw = bytes([protocol.PROTOCOL_VERSION, protocol.Estop.MSG_ID, 7])
    good = crc_hqx(raw, 0xFFFF)
    dec = FrameDecoder()
    assert dec.feed(cobs_encode(raw + (good ^ 0x0101).to_bytes(2, "big")) + b"\x00") == []
    err = dec.last_error
    assert isinstance(err, CrcError)
    assert (err.expected, err.got) == (good, good ^ 0x0101)
    assert str(err) == f"CRC-16 mismatch: computed 0x{good:04X}, frame says 0x{good ^ 0x0101:04X}"


def test_a_short_frame_names_its_length() -> None:
    dec = FrameDecoder()
    dec.feed(cobs_encode(b"\x01\x02\x03") + b"\x00")
    assert isinstance(dec.last_error, TruncatedError)
    assert str(dec.last_error) == "frame of 3 bytes is shorter than version+id+CRC"


def test_an_oversize_frame_names_the_bound() -> None:
    for chunks in ([b"\x01" * 80 + b"\x00"], [b"\x01" * 40, b"\x01" * 40 + b"\x00"]):
        dec = FrameDecoder()
        for c in chunks:
            dec.feed(c)
        assert isinstance(dec.last_error, OversizeError)
        assert str(dec.last_error).startswith("frame exceeds ") and "encoded bytes" in str(dec.last_error)


def test_a_wrong_length_names_the_message() -> None:
    raw = bytes([protocol.PROTOCOL_VERSION, protocol.Estop.MSG_ID, 7, 8])  # ESTOP's payload is 1 byte
    dec = FrameDecoder()
    dec.feed(cobs_encode(raw + crc_hqx(raw, 0xFFFF).to_bytes(2, "big")) + b"\x00")
    err = dec.last_error
    assert isinstance(err, LengthError) and str(err).startswith("ESTOP: payload is 2 bytes")
