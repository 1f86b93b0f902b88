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
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the real imports, for type checkers and IDEs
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

# Imported on first use, so that the generators (protocol.gen_python, ...) can run while
# protocol/messages.py is stale or missing.
_LAZY: dict[str, str] = {
    'RADIO_CLASSES': 'protocol.codec',
    'SERIAL_CLASSES': 'protocol.codec',
    'decode_payload': 'protocol.codec',
    'decode_radio': 'protocol.codec',
    'encode_frame': 'protocol.codec',
    'encode_payload': 'protocol.codec',
    'encode_radio': 'protocol.codec',
    'DaftcError': 'protocol.errors',
    'FrameError': 'protocol.errors',
    'ProtocolError': 'protocol.errors',
    'ValidationError': 'protocol.errors',
    'build_frame': 'protocol.framing',
    'cobs_decode': 'protocol.framing',
    'cobs_encode': 'protocol.framing',
    'crc16': 'protocol.framing',
    'MAX_ENCODED_FRAME': 'protocol.messages',
    'MAX_PAYLOAD': 'protocol.messages',
    'MAX_RAW_FRAME': 'protocol.messages',
    'MESSAGE_CLASSES': 'protocol.messages',
    'PROTOCOL_VERSION': 'protocol.messages',
    'RADIO_AUTH_TRAILER': 'protocol.messages',
    'RADIO_MAX_BODY': 'protocol.messages',
    'RADIO_MAX_PAYLOAD': 'protocol.messages',
    'SCHEMA_HASH': 'protocol.messages',
    'Capabilities': 'protocol.messages',
    'Command': 'protocol.messages',
    'CommandFlags': 'protocol.messages',
    'Config': 'protocol.messages',
    'DataRate': 'protocol.messages',
    'Error': 'protocol.messages',
    'ErrorCode': 'protocol.messages',
    'Estop': 'protocol.messages',
    'Hello': 'protocol.messages',
    'LinkStats': 'protocol.messages',
    'Message': 'protocol.messages',
    'Pose': 'protocol.messages',
    'Ready': 'protocol.messages',
    'RobotAddress': 'protocol.messages',
    'Role': 'protocol.messages',
    'Telemetry': 'protocol.messages',
    'TelemetryStatus': 'protocol.messages',
    'COUNTER_NAMES': 'protocol.stream',
    'FrameDecoder': 'protocol.stream',
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'protocol' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)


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
