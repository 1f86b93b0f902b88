"""What one robot's agent tells the others (docs/architecture.md principle 5; docs/model.md §7-8).

Exactly the paper's exchanged quantities, on two topics:

* :class:`ErrorMessage` - the wheel-speed tracking error e_i, every tick, to the robot's graph
  neighbours (the only robots whose γ_j uses it);
* :class:`StatusMessage` - the broadcast LOCE factor ζ_i and the health answer NR (1 member,
  0 excluded after a severe fault), to everyone, sent when either changes (ζ by at least
  ``team.zeta_quantum``) and refreshed every ``team.status_period`` ticks; the bus keeps the newest
  one per sender (a retained state topic), so a robot that missed one still converges.

Every message carries its **sample time** ``sample_time`` (s, on the controller's time scale: the
sum of the tick dt, host.team.controller): the time of the state it was computed from.  A sender
may set it; a bus with a clock (host.team.bus.TeamBus) stamps the messages published without one,
so every message a receiver reads says how old it is (``TeamBus.age``).  ``None`` only on a bus
without a clock.

:func:`encode_message` / :func:`decode_message` are the wire form a bus that leaves the process
uses (host.team.bus_zenoh): fixed-layout little-endian binary (struct), so one message always
encodes to the same bytes and a float arrives bit for bit (lockstep replays stay exact); a payload
that is not exactly one valid message raises :class:`host.errors.BusPayloadError`.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

import numpy as np

from host.errors import BusError, BusPayloadError


def _check_time(sender: object, t: float | None) -> None:
    if t is not None and not (isinstance(t, (int, float)) and math.isfinite(t)):
        raise BusError(f"message from {sender}: sample_time must be a finite number or None, got {t!r}")


@dataclass(frozen=True)
class ErrorMessage:
    sender: int  # robot id
    tick: int  # the sender's tick number when it was published
    error: tuple[float, float]  # e_i = η_out − η_υ, rad/s, (right, left)
    sample_time: float | None = None  # s, controller time of the state e_i was computed from

    def __post_init__(self) -> None:
        _check_time(self.sender, self.sample_time)
        e = self.error
        if len(e) != 2 or not (math.isfinite(e[0]) and math.isfinite(e[1])):
            raise BusError(f"message from {self.sender}: error must be two finite numbers, "
                           f"got {self.error!r}")


@dataclass(frozen=True)
class StatusMessage:
    sender: int
    tick: int
    zeta: float  # broadcast LOCE factor in [0, 1]; 0 while healthy
    health: int  # NR bit: 1 healthy member, 0 excluded (severe fault, motors off)
    sample_time: float | None = None  # s, controller time of the state ζ and NR describe

    def __post_init__(self) -> None:
        _check_time(self.sender, self.sample_time)
        if self.health not in (0, 1):
            raise BusError(f"message from {self.sender}: health must be 0 or 1, got {self.health!r}")
        if not (0.0 <= self.zeta <= 1.0):
            raise BusError(f"message from {self.sender}: zeta must lie in [0, 1], got {self.zeta!r}")


@dataclass(frozen=True)
class ErrorBatch:
    """The ErrorMessages of several agents that share a process, published at once (one tick):
    ``ErrorMessage(senders[i], tick, errors[i])`` for each i.  A bus routes and delivers each of
    them exactly as if it had been published on its own; it only saves building the objects."""

    senders: tuple[int, ...]  # robot ids, distinct
    tick: int  # the senders' tick number when it was published
    errors: np.ndarray  # (N, 2) e_i = η_out − η_υ, rad/s, (right, left), row i from senders[i]
    sample_time: float | None = None  # s, controller time of the states (one tick: one time)

    def __post_init__(self) -> None:
        _check_time(self.senders, self.sample_time)
        e = self.errors
        if e.shape != (len(self.senders), 2):
            raise BusError(f"error batch: errors must have shape ({len(self.senders)}, 2), got {e.shape}")
        if len(set(self.senders)) != len(self.senders):
            raise BusError(f"error batch: senders must be distinct, got {self.senders}")
        if np.count_nonzero(np.isfinite(e)) != e.size:
            bad = self.senders[int(np.nonzero(~np.isfinite(e).all(axis=1))[0][0])]
            raise BusError(f"message from {bad}: error must be two finite numbers, got {e.tolist()!r}")

    def messages(self) -> list[ErrorMessage]:
        """The single messages this batch stands for."""
        t = self.sample_time
        return [ErrorMessage(s, self.tick, (v[0], v[1]), t)
                for s, v in zip(self.senders, self.errors.tolist(), strict=True)]


AgentMessage = ErrorMessage | StatusMessage | ErrorBatch

# -- wire form ----------------------------------------------------------------------------------------
# Every payload: kind u8, then the kind's fixed layout, little-endian, no padding.  A missing
# sample time travels as NaN (a real one is finite).  sender/robot ids u16, tick i64.
WIRE_ERROR, WIRE_STATUS, WIRE_BATCH = 1, 2, 3
_ERROR = struct.Struct("<BHqddd")  # kind, sender, tick, sample_time, e_right, e_left
_STATUS = struct.Struct("<BHqddB")  # kind, sender, tick, sample_time, zeta, health
_BATCH = struct.Struct("<BHqd")  # kind, n, tick, sample_time; then n u16 senders, then (n, 2) f64
_NAN = float("nan")


def _t(x: float) -> float | None:
    return None if math.isnan(x) else x


def encode_message(msg: AgentMessage) -> bytes:
    """The wire form of one message (see the module docstring); deterministic."""
    t = _NAN if msg.sample_time is None else float(msg.sample_time)
    try:
        if isinstance(msg, ErrorMessage):
            return _ERROR.pack(WIRE_ERROR, msg.sender, msg.tick, t, float(msg.error[0]), float(msg.error[1]))
        if isinstance(msg, StatusMessage):
            return _STATUS.pack(WIRE_STATUS, msg.sender, msg.tick, t, float(msg.zeta), msg.health)
        if isinstance(msg, ErrorBatch):
            n = len(msg.senders)
            return (_BATCH.pack(WIRE_BATCH, n, msg.tick, t) + struct.pack(f"<{n}H", *msg.senders)
                    + np.ascontiguousarray(msg.errors, dtype="<f8").tobytes())
    except struct.error as exc:  # an id beyond u16, a tick beyond i64
        raise BusError(f"message {msg!r} does not fit the wire form: {exc}") from exc
    raise BusError(f"not a team message: {msg!r}")


def decode_message(data: bytes) -> AgentMessage:
    """The message ``data`` holds (exactly one); raises :class:`BusPayloadError` on anything else."""
    if not data:
        raise BusPayloadError("empty payload")
    kind = data[0]
    try:
        if kind == WIRE_ERROR:
            _, s, tick, t, e0, e1 = _ERROR.unpack(data)
            return ErrorMessage(s, tick, (e0, e1), _t(t))
        if kind == WIRE_STATUS:
            _, s, tick, t, zeta, health = _STATUS.unpack(data)
            return StatusMessage(s, tick, zeta, health, _t(t))
        if kind == WIRE_BATCH:
            _, n, tick, t = _BATCH.unpack_from(data)
            if len(data) != _BATCH.size + 2 * n + 16 * n:
                raise BusPayloadError(f"error batch of {n}: {len(data)} bytes, expected "
                                      f"{_BATCH.size + 18 * n}")
            senders = struct.unpack_from(f"<{n}H", data, _BATCH.size)
            errors = np.frombuffer(data, dtype="<f8", count=2 * n, offset=_BATCH.size + 2 * n)
            return ErrorBatch(tuple(senders), tick, errors.reshape(n, 2).astype(float), _t(t))
    except struct.error as exc:
        raise BusPayloadError(f"kind {kind}: {len(data)} bytes do not hold one message ({exc})") from exc
    except BusPayloadError:
        raise
    except BusError as exc:  # well-formed bytes, values a message refuses (NaN error, zeta 2, ...)
        raise BusPayloadError(str(exc)) from exc
    raise BusPayloadError(f"unknown message kind {kind}")
