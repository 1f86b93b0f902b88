"""Encode and decode messages: serial payloads, whole serial frames, radio bodies.

These functions raise (a :class:`~protocol.errors.ProtocolError` subclass);
the streaming :class:`~protocol.stream.FrameDecoder` is the one that counts
errors instead.
"""

from __future__ import annotations

from protocol.errors import LengthError, ProtocolError, UnknownMessageError
from protocol.framing import build_frame
from protocol.messages import MESSAGE_CLASSES, PAYLOAD_DECODERS, PROTOCOL_VERSION, Message

#: message id -> class, for every message carried on the serial leg
SERIAL_CLASSES: dict[int, type[Message]] = {c.MSG_ID: c for c in MESSAGE_CLASSES if "serial" in c.LEGS}
READY_ID = 0x02  # frozen across protocol versions, with READY's first 5 payload bytes
#: message id -> class, for every message carried on the radio leg
RADIO_CLASSES: dict[int, type[Message]] = {c.MSG_ID: c for c in MESSAGE_CLASSES if "radio" in c.LEGS}


def encode_payload(msg: Message) -> bytes:
    """The serial payload of ``msg`` (its fields, little-endian)."""
    return msg.pack()


def encode_frame(msg: Message, version: int = PROTOCOL_VERSION) -> bytes:
    """A whole serial frame, COBS-stuffed and delimited, ready to write to a port."""
    if "serial" not in msg.LEGS:
        raise ProtocolError(f"{msg.NAME} is not carried on the serial leg")
    return build_frame(version, msg.MSG_ID, msg.pack())


def decode_payload(msg_id: int, payload: bytes) -> Message:
    """The message of id ``msg_id`` from its serial payload."""
    cls = SERIAL_CLASSES.get(msg_id)
    if cls is None:
        raise UnknownMessageError(msg_id, "serial")
    if len(payload) != cls.PAYLOAD_SIZE:
        raise LengthError(cls.NAME, cls.PAYLOAD_SIZE, len(payload))
    return PAYLOAD_DECODERS[msg_id](payload)


def encode_radio(msg: Message) -> bytes:
    """The radio body of ``msg``: msg_id and the fields, without ``robot``."""
    if "radio" not in msg.LEGS:
        raise ProtocolError(f"{msg.NAME} is not carried on the radio leg")
    return msg.pack_radio()  # type: ignore[union-attr]


def radio_ready_prefix(body: bytes | bytearray | memoryview) -> tuple[int, int] | None:
    """``(protocol_version, schema_hash)`` of a radio READY of any protocol version, else None.

    READY's id and its first 5 bytes (``protocol_version:u8 schema_hash:u32``) are frozen across
    versions (protocol/README.md), but a READY of another version may have another length, which
    :func:`decode_radio` refuses; this reads the prefix whatever the length (C++:
    ``radio_ready_prefix``).
    """
    if len(body) < 6 or body[0] != READY_ID:
        return None
    return body[1], int.from_bytes(body[2:6], "little")


def decode_radio(body: bytes, robot: int = 0) -> Message:
    """The message in a radio body; ``robot`` fills the field the radio leg drops."""
    if not body:
        raise LengthError("radio body", 1, 0)
    cls = RADIO_CLASSES.get(body[0])
    if cls is None:
        raise UnknownMessageError(body[0], "radio")
    size = cls.RADIO_BODY_SIZE  # type: ignore[union-attr]
    if len(body) != size:
        raise LengthError(cls.NAME, size, len(body))
    values = cls.RADIO_STRUCT.unpack_from(body, 1)  # type: ignore[union-attr]
    if cls.ROBOT_FIELD:
        return cls(robot, *values)
    return cls(*values)
