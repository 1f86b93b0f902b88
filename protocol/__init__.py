"""The daftc wire protocol: one definition (definition.yaml), this Python codec,
and the generated C++ header in protocol/cpp/.

Quick use::

    import protocol
    frame = protocol.encode_frame(protocol.Command(robot=1, seq=7, duty_left=120,
                                  duty_right=118, flags=protocol.CommandFlags.ENABLE,
                                  expiry_ms=100))
    decoder = protocol.FrameDecoder()
    messages = decoder.feed(frame)          # -> [Command(...)]
    decoder.counters                        # {'frames': 1, 'crc': 0, ...}

Errors: see :mod:`protocol.errors` (the one hierarchy, rooted at DaftcError).
"""

from protocol.codec import (
    RADIO_CLASSES,
    SERIAL_CLASSES,
    decode_payload,
    decode_radio,
    encode_frame,
    encode_payload,
    encode_radio,
)
from protocol.errors import DaftcError, FrameError, ProtocolError, ValidationError
from protocol.framing import build_frame, cobs_decode, cobs_encode, crc16
from protocol.messages import (
    MAX_ENCODED_FRAME,
    MAX_PAYLOAD,
    MAX_RAW_FRAME,
    MESSAGE_CLASSES,
    PROTOCOL_VERSION,
    RADIO_AUTH_TRAILER,
    RADIO_MAX_BODY,
    RADIO_MAX_PAYLOAD,
    SCHEMA_HASH,
    Capabilities,
    Command,
    CommandFlags,
    Config,
    DataRate,
    Error,
    ErrorCode,
    Estop,
    Hello,
    LinkStats,
    Message,
    Pose,
    Ready,
    RobotAddress,
    Role,
    Telemetry,
    TelemetryStatus,
)
from protocol.stream import COUNTER_NAMES, FrameDecoder

__all__ = [
    "COUNTER_NAMES",
    "MAX_ENCODED_FRAME",
    "MAX_PAYLOAD",
    "MAX_RAW_FRAME",
    "MESSAGE_CLASSES",
    "PROTOCOL_VERSION",
    "RADIO_AUTH_TRAILER",
    "RADIO_CLASSES",
    "RADIO_MAX_BODY",
    "RADIO_MAX_PAYLOAD",
    "SCHEMA_HASH",
    "SERIAL_CLASSES",
    "Capabilities",
    "Command",
    "CommandFlags",
    "Config",
    "DaftcError",
    "DataRate",
    "Error",
    "ErrorCode",
    "Estop",
    "FrameDecoder",
    "FrameError",
    "Hello",
    "LinkStats",
    "Message",
    "Pose",
    "ProtocolError",
    "Ready",
    "RobotAddress",
    "Role",
    "Telemetry",
    "TelemetryStatus",
    "ValidationError",
    "build_frame",
    "cobs_decode",
    "cobs_encode",
    "crc16",
    "decode_payload",
    "decode_radio",
    "encode_frame",
    "encode_payload",
    "encode_radio",
]
