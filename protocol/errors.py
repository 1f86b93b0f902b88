"""The one exception hierarchy of daftc.

Every error daftc raises on purpose derives from :class:`DaftcError`::

    DaftcError
    ├── ProtocolError              anything about bytes on a wire (this package)
    │   ├── DefinitionError        protocol/definition.yaml itself is malformed
    │   ├── ValidationError        a message field breaks one of its invariants
    │   │   ├── FieldRangeError    integer outside [min, max]
    │   │   ├── FieldTypeError     wrong Python type for the field
    │   │   ├── EnumValueError     not one of the enum's values
    │   │   └── FlagBitsError      a bit set that the flag set does not define
    │   └── FrameError             one received frame is unusable
    │       ├── CobsError          the byte stuffing is broken
    │       ├── OversizeError      longer than the framing's hard maximum
    │       ├── CrcError           CRC-16 mismatch
    │       ├── TruncatedError     shorter than version + id + CRC
    │       ├── VersionMismatchError  the frame's protocol version is not ours
    │       ├── UnknownMessageError   no message has this id (on this leg)
    │       └── LengthError        payload length differs from the message's
    └── (other packages add theirs: host.errors, sim_robot.errors)

The streaming decoder never raises a :class:`FrameError` out of ``feed``: it
counts it and resynchronises.  Encoding and explicit ``decode_*`` calls raise.
"""

from __future__ import annotations


class DaftcError(Exception):
    """Root of every error daftc raises deliberately."""


class ProtocolError(DaftcError):
    """Root of the wire protocol's errors."""


class DefinitionError(ProtocolError):
    """The protocol definition file is malformed."""


class ValidationError(ProtocolError):
    """A message field violates an invariant of the definition."""

    def __init__(self, message: str, field: str, value: object, detail: str) -> None:
        self.message_name = message
        self.field = field
        self.value = value
        super().__init__(f"{message}.{field}={value!r}: {detail}")


class FieldRangeError(ValidationError):
    """An integer field lies outside its [min, max]."""

    def __init__(self, message: str, field: str, value: int, lo: int, hi: int) -> None:
        self.lo = lo
        self.hi = hi
        super().__init__(message, field, value, f"outside [{lo}, {hi}]")


class FieldTypeError(ValidationError):
    """A field has the wrong Python type (int for integers, bytes of length N for bytesN)."""


class EnumValueError(ValidationError):
    """An enum field holds a value the enum does not define."""


class FlagBitsError(ValidationError):
    """A flags field has a bit set that its flag set does not define."""


class FrameError(ProtocolError):
    """One received frame cannot be used.  ``kind`` names the counter it bumps."""

    kind = "frame"


class CobsError(FrameError):
    kind = "cobs"


class OversizeError(FrameError):
    kind = "oversize"


class CrcError(FrameError):
    kind = "crc"

    def __init__(self, expected: int, got: int) -> None:
        self.expected = expected
        self.got = got
        super().__init__(f"CRC-16 mismatch: computed 0x{expected:04X}, frame says 0x{got:04X}")


class TruncatedError(FrameError):
    kind = "truncated"


class VersionMismatchError(FrameError):
    kind = "version"

    def __init__(self, ours: int, theirs: int) -> None:
        self.ours = ours
        self.theirs = theirs
        super().__init__(f"protocol version mismatch: frame is v{theirs}, this side speaks v{ours}")


class UnknownMessageError(FrameError):
    kind = "unknown_id"

    def __init__(self, msg_id: int, leg: str = "serial") -> None:
        self.msg_id = msg_id
        super().__init__(f"unknown message id 0x{msg_id:02X} on the {leg} leg")


class LengthError(FrameError):
    kind = "bad_length"

    def __init__(self, name: str, expected: int, got: int) -> None:
        self.expected = expected
        self.got = got
        super().__init__(f"{name}: payload is {got} bytes, the definition says {expected}")
