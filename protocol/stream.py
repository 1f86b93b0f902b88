"""The streaming frame decoder for the serial leg.

``FrameDecoder.feed`` takes bytes in chunks of any size and returns the whole
messages they complete.  It never raises for bad input: every unusable frame
bumps exactly one counter and the decoder resynchronises on the next 0x00.

Invariants (tested by the hypothesis properties in tests/protocol):

1. the pending buffer never holds more than ``MAX_ENCODED_FRAME - 1`` bytes;
2. every call returns only fully validated message objects;
3. ``counters["frames"]`` + the error counters equals the number of
   non-empty delimited frames seen (an empty frame, ``00 00``, is idle fill);
4. counters never decrease;
5. garbage never swallows a following valid frame: after any bytes, a 0x00
   followed by a valid frame yields that frame.
"""

from __future__ import annotations

from binascii import crc_hqx

from protocol.codec import SERIAL_CLASSES
from protocol.errors import (
    CrcError,
    FrameError,
    LengthError,
    OversizeError,
    ProtocolError,
    TruncatedError,
    UnknownMessageError,
    ValidationError,
    VersionMismatchError,
)
from protocol.framing import cobs_decode
from protocol.messages import MAX_ENCODED_FRAME, PAYLOAD_DECODERS, PROTOCOL_VERSION, Message, Ready

#: counter names, in the order the frame is checked
COUNTER_NAMES = (
    "frames",
    "cobs",
    "oversize",
    "truncated",
    "crc",
    "version",
    "unknown_id",
    "bad_length",
    "range",
)
ERROR_COUNTERS = COUNTER_NAMES[1:]

_MAX_BODY = MAX_ENCODED_FRAME - 1  # encoded bytes before the delimiter
_LOOKUP = {mid: (cls, cls.PAYLOAD_SIZE, PAYLOAD_DECODERS[mid]) for mid, cls in SERIAL_CLASSES.items()}


class FrameDecoder:
    """Bounded, resynchronising decoder of delimited COBS frames.

    Attributes:
        counters: ``dict[str, int]`` with the keys of :data:`COUNTER_NAMES`.
        last_error: the last :class:`FrameError` or :class:`ValidationError`, or None.
        foreign_ready: ``(protocol_version, schema_hash)`` of the last READY that came
            with another protocol version (its first 5 payload bytes are frozen across
            versions), so the handshake can name both sides' versions; else None.
    """

    __slots__ = ("_buf", "_discarding", "counters", "foreign_ready", "last_error", "version")

    def __init__(self, version: int = PROTOCOL_VERSION) -> None:
        self.version = version
        self._buf = bytearray()
        self._discarding = False
        self.counters: dict[str, int] = dict.fromkeys(COUNTER_NAMES, 0)
        self.last_error: ProtocolError | None = None
        self.foreign_ready: tuple[int, int] | None = None

    @property
    def pending(self) -> int:
        """Bytes buffered for an unfinished frame (at most MAX_ENCODED_FRAME - 1)."""
        return len(self._buf)

    @property
    def errors(self) -> int:
        """All bad frames counted so far."""
        c = self.counters
        return sum(c[k] for k in ERROR_COUNTERS)

    def reset(self) -> None:
        """Drop any partial frame (e.g. after reopening the port); counters are kept."""
        self._buf.clear()
        self._discarding = False

    def feed(self, data: bytes | bytearray | memoryview) -> list[Message]:
        """Consume ``data``; return the messages completed by it, in order."""
        data = bytes(data)
        out: list[Message] = []
        buf = self._buf
        n = len(data)
        if not buf and not self._discarding and 1 < n <= _MAX_BODY + 1 and data.find(b"\x00") == n - 1:
            self._frame(data[:-1], out)  # exactly one whole frame: the common chunk
            return out
        start = 0
        while start < n:
            end = data.find(b"\x00", start)
            if end < 0:
                if not self._discarding:
                    if len(buf) + n - start > _MAX_BODY:
                        self._error(OversizeError(f"frame exceeds {_MAX_BODY} encoded bytes"))
                        buf.clear()
                        self._discarding = True
                    else:
                        buf += data[start:]
                break
            if self._discarding:
                self._discarding = False
            elif buf:
                if len(buf) + end - start > _MAX_BODY:
                    self._error(OversizeError(f"frame exceeds {_MAX_BODY} encoded bytes"))
                else:
                    buf += data[start:end]
                    self._frame(bytes(buf), out)
            elif end > start:
                if end - start > _MAX_BODY:
                    self._error(OversizeError(f"frame exceeds {_MAX_BODY} encoded bytes"))
                else:
                    self._frame(data[start:end], out)
            buf.clear()
            start = end + 1
        return out

    def _error(self, exc: ProtocolError) -> None:
        self.counters["range" if isinstance(exc, ValidationError) else exc.kind] += 1  # type: ignore[attr-defined]
        self.last_error = exc

    def _frame(self, encoded: bytes, out: list[Message]) -> None:
        try:
            raw = cobs_decode(encoded)
            if len(raw) < 4:
                raise TruncatedError(f"frame of {len(raw)} bytes is shorter than version+id+CRC")
            if crc_hqx(raw, 0xFFFF):
                body = raw[:-2]
                raise CrcError(crc_hqx(body, 0xFFFF), int.from_bytes(raw[-2:], "big"))
            version = raw[0]
            msg_id = raw[1]
            if version != self.version:
                if msg_id == Ready.MSG_ID and len(raw) >= 4 + 5:
                    self.foreign_ready = (raw[2], int.from_bytes(raw[3:7], "little"))
                raise VersionMismatchError(self.version, version)
            entry = _LOOKUP.get(msg_id)
            if entry is None:
                raise UnknownMessageError(msg_id)
            cls, size, decode = entry
            if len(raw) - 4 != size:
                raise LengthError(cls.NAME, size, len(raw) - 4)
            out.append(decode(raw[2:-2]))
            self.counters["frames"] += 1
        except (FrameError, ValidationError) as exc:
            self._error(exc)
