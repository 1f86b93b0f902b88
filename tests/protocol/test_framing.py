"""CRC and COBS against independent, hand-checked values."""

import pytest

import protocol
from protocol.errors import CobsError
from protocol.framing import CRC_CHECK, cobs_decode, cobs_encode, crc16


def _crc_bitwise(data: bytes) -> int:
    """CRC-16/IBM-3740 straight from its catalogue parameters, bit by bit."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def test_crc_check_value_from_the_catalogue() -> None:
    assert crc16(b"123456789") == 0x29B1 == CRC_CHECK


@pytest.mark.parametrize("data", [b"", b"\x00", b"\xff" * 7, bytes(range(64))])
def test_crc_matches_a_bitwise_reference(data: bytes) -> None:
    assert crc16(data) == _crc_bitwise(data)


@pytest.mark.parametrize(
    ("raw", "encoded"),
    [  # the examples of Cheshire & Baker's COBS paper / the usual reference table
        (b"\x00", b"\x01\x01"),
        (b"\x00\x00", b"\x01\x01\x01"),
        (b"\x11\x22\x00\x33", b"\x03\x11\x22\x02\x33"),
        (b"\x11\x22\x33\x44", b"\x05\x11\x22\x33\x44"),
        (b"\x11\x00\x00\x00", b"\x02\x11\x01\x01\x01"),
        (bytes(range(1, 255)), b"\xff" + bytes(range(1, 255))),  # a full last block needs no code after
        (bytes(range(255)), b"\x01\xff" + bytes(range(1, 255))),
        (bytes(range(1, 256)), b"\xff" + bytes(range(1, 255)) + b"\x02\xff"),
    ],
)
def test_cobs_reference_examples(raw: bytes, encoded: bytes) -> None:
    assert cobs_encode(raw) == encoded
    assert cobs_decode(encoded) == raw


def test_cobs_decode_accepts_a_redundant_last_code() -> None:
    """An encoder that ends a full 254-byte block with a code 0x01 (as this module's hand-written
    COBS did, for raw frames of 254+ bytes only) is decoded to the same bytes."""
    assert cobs_decode(b"\xff" + bytes(range(1, 255)) + b"\x01") == bytes(range(1, 255))


@pytest.mark.parametrize("bad", [b"\x00", b"\x05\x11", b"\x02\x11\x00", b"\x03\x11\x00", b"\x01\x00\x01"])
def test_cobs_rejects_broken_stuffing(bad: bytes) -> None:
    with pytest.raises(CobsError):
        cobs_decode(bad)


def test_a_command_frame_computed_by_hand() -> None:
    """COMMAND robot=1 seq=0x0203 left=-1 right=256 flags=enable expiry=100, laid out by hand."""
    msg = protocol.Command(robot=1, seq=0x0203, duty_left=-1, duty_right=255, flags=1, expiry_ms=100)
    payload = bytes([0x01, 0x03, 0x02, 0xFF, 0xFF, 0xFF, 0x00, 0x01, 0x64, 0x00])
    assert msg.pack() == payload
    raw = bytes([protocol.PROTOCOL_VERSION, 0x10]) + payload
    crc = _crc_bitwise(raw)
    raw += bytes([crc >> 8, crc & 0xFF])
    # COBS by hand: zeros at raw offsets 8 and 11 split it into blocks
    assert raw[8] == 0 and raw[11] == 0
    stuffed = bytes([9]) + raw[0:8] + bytes([3]) + raw[9:11] + bytes([len(raw) - 12 + 1]) + raw[12:]
    assert 0 not in stuffed
    assert protocol.encode_frame(msg) == stuffed + b"\x00"


def test_the_crc_residue_of_a_whole_frame_is_zero() -> None:
    raw = b"\x01\x30\x02"
    c = crc16(raw)
    assert crc16(raw + bytes([c >> 8, c & 0xFF])) == 0


def test_oversize_is_counted_when_the_66th_encoded_byte_arrives() -> None:
    """README serial rule 3: decided on the encoded length, before the stuffing is looked at."""
    dec = protocol.FrameDecoder()
    dec.feed(b"\x50" + b"\x01" * 64)  # 65 bytes, broken stuffing: nothing decided yet
    assert dec.errors == 0 and dec.pending == 65
    dec.feed(b"\x01")  # the 66th: oversize at once, without a delimiter
    assert dec.counters["oversize"] == 1 and dec.errors == 1 and dec.pending == 0
    dec.feed(b"\x01" * 200)  # the rest of that frame is dropped, not counted again
    assert dec.errors == 1 and dec.pending == 0
    good = protocol.encode_frame(protocol.Estop(reason=3))
    assert dec.feed(b"\x00" + good) == [protocol.Estop(reason=3)]
    assert dec.errors == 1 and dec.counters["cobs"] == 0


def test_a_65_byte_encoded_frame_is_not_oversize_byte_by_byte() -> None:
    dec = protocol.FrameDecoder()
    frame = protocol.build_frame(protocol.PROTOCOL_VERSION, 0x55, bytes(range(1, 61)))
    assert len(frame) == 66  # 65 encoded bytes + the delimiter
    for b in frame:
        dec.feed(bytes((b,)))
    assert dec.counters["unknown_id"] == 1 and dec.errors == 1
