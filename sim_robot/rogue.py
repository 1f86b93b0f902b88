"""A rogue transmitter on the lab's channel (issue 15; docs/security.md §1).

It hears every authenticated unit on the air and sends its own at a given rate, each one of:

- ``forged``: a unit of the right size with a made-up tag, its ``ctr_lo`` either just ahead of
  what it heard (the plausible guess) or anywhere (the lock-out attempt);
- ``replayed``: a unit it heard, sent again (the robot already acted on it);
- ``reordered``: a unit it heard, held back and sent at least ``WINDOW`` counters late (beyond
  the reorder window);
- ``bitflip``: a unit it heard with one bit flipped.

It holds no key.  :class:`RogueTransmitter` is pure: explicit time, seeded randomness, no radio
model of its own.  :func:`run_attack` interleaves a genuine stream with its units into any
``open`` (the host's ``host.link.auth.Endpoint.open``, or the firmware's ``auth_open`` through
firmware/tools/auth_tool.cpp in tests/auth/test_rogue.py) and scores the verdicts as
:class:`SecurityCounts` (the ``security`` keys issue 15 wants in summary.json).  :class:`RogueRadio`
puts it on the emulator's channel (sim_robot/security.py), toward the robots and, with
``uplink_rate_hz``, toward the gateway and the host (forged uplinks).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from host.link.auth import TRAILER_SIZE, WINDOW
from sim_robot.errors import ParameterError

KINDS = ("forged", "replayed", "reordered", "bitflip")


@dataclass(frozen=True)
class RogueConfig:
    """``rate_hz`` units per second (Poisson), drawn from ``kinds``; ``seed`` fixes everything."""

    rate_hz: float = 50.0
    kinds: tuple[str, ...] = KINDS
    seed: int = 0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.rate_hz) and 0.0 <= self.rate_hz <= 10_000.0):
            raise ParameterError(f"rogue.rate_hz: {self.rate_hz} must lie in [0, 10000]")
        if not self.kinds or any(k not in KINDS for k in self.kinds):
            raise ParameterError(f"rogue.kinds: {list(self.kinds)} must be a non-empty subset of "
                                 f"{list(KINDS)}")


@dataclass(frozen=True)
class Injection:
    """One rogue unit: sent at ``t`` (s), of ``kind``, the bytes ``data``."""

    t: float
    kind: str
    data: bytes


@dataclass
class SecurityCounts:
    """The rogue's units by kind: how many were sent, how many were rejected; and any accepted."""

    sent: dict[str, int] = field(default_factory=lambda: dict.fromkeys(KINDS, 0))
    rejected: dict[str, int] = field(default_factory=lambda: dict.fromkeys(KINDS, 0))
    accepted_forged: int = 0  # any rogue unit the receiver accepted: must stay 0

    @property
    def forged_rejected(self) -> int:
        return self.rejected["forged"] + self.rejected["bitflip"]

    @property
    def replayed_rejected(self) -> int:
        return self.rejected["replayed"] + self.rejected["reordered"]

    def summary(self) -> dict[str, int]:
        """The summary.json ``security`` keys of issue 15."""
        return {"forged_rejected": self.forged_rejected, "replayed_rejected": self.replayed_rejected,
                "accepted_forged": self.accepted_forged}


class RogueTransmitter:
    """Hears genuine units (:meth:`overhear`) and sends its own (:meth:`emit`)."""

    def __init__(self, config: RogueConfig) -> None:
        self.config = config
        self._rng = np.random.default_rng(config.seed)
        self._heard: list[bytes] = []
        self._held: deque[tuple[int, bytes]] = deque()  # (index heard, unit) for `reordered`
        self._next_t: float | None = None

    def overhear(self, unit: bytes) -> None:
        """A genuine unit went over the air (the rogue records everything)."""
        self._heard.append(bytes(unit))
        self._held.append((len(self._heard) - 1, bytes(unit)))

    def _draw_next(self, t: float) -> float:
        rate = self.config.rate_hz
        return math.inf if rate <= 0 else t + float(self._rng.exponential(1.0 / rate))

    def emit(self, t_from: float, t_to: float) -> list[Injection]:
        """The units the rogue sends in (t_from, t_to], in time order."""
        if self._next_t is None:
            self._next_t = self._draw_next(t_from)
        out: list[Injection] = []
        while self._next_t <= t_to:
            inj = self._make(self._next_t)
            if inj is not None:
                out.append(inj)
            self._next_t = self._draw_next(self._next_t)
        return out

    def _make(self, t: float) -> Injection | None:
        kind = self.config.kinds[int(self._rng.integers(len(self.config.kinds)))]
        if kind == "forged":
            return Injection(t, kind, self._forge())
        if not self._heard:
            return None
        if kind == "replayed":
            return Injection(t, kind, self._heard[int(self._rng.integers(len(self._heard)))])
        if kind == "bitflip":
            unit = bytearray(self._heard[-1])
            bit = int(self._rng.integers(len(unit) * 8))
            unit[bit // 8] ^= 1 << (bit % 8)
            return Injection(t, kind, bytes(unit))
        # reordered: the oldest held unit that is at least WINDOW units behind what it heard last
        newest = len(self._heard) - 1
        while self._held and newest - self._held[0][0] > 4 * WINDOW:
            self._held.popleft()  # keep the queue bounded: stale enough is stale enough
        if self._held and newest - self._held[0][0] >= WINDOW:
            return Injection(t, kind, self._held.popleft()[1])
        return None

    def _forge(self) -> bytes:
        if self._heard:
            size = len(self._heard[-1])
            lo = int.from_bytes(self._heard[-1][-TRAILER_SIZE:-TRAILER_SIZE + 2], "little")
            # half the guesses just ahead of the last counter heard, half anywhere
            lo = (lo + 1 + int(self._rng.integers(64))) & 0xFFFF if self._rng.random() < 0.5 \
                else int(self._rng.integers(65536))
        else:
            size, lo = 14, int(self._rng.integers(65536))
        body = self._rng.integers(0, 256, size - TRAILER_SIZE, dtype=np.uint8).tobytes()
        tag = self._rng.integers(0, 256, 4, dtype=np.uint8).tobytes()
        return body + lo.to_bytes(2, "little") + tag


@dataclass(frozen=True)
class AttackResult:
    """What a receiver made of a genuine stream under attack."""

    genuine_sent: int
    genuine_accepted: int
    security: SecurityCounts


def run_attack(genuine: Sequence[tuple[float, bytes]], rogue: RogueTransmitter,
               open_many: Callable[[list[bytes]], list[bool]]) -> AttackResult:
    """Interleave ``genuine`` ((t, unit) in time order) with the rogue's units by time (the rogue
    hears each genuine unit as it is sent) and pass the whole stream to ``open_many``, which
    returns per unit whether the receiver accepted it."""
    stream: list[tuple[str | None, bytes]] = []
    t_prev = genuine[0][0] if genuine else 0.0
    for t, unit in genuine:
        for inj in rogue.emit(t_prev, t):
            stream.append((inj.kind, inj.data))
        stream.append((None, unit))
        rogue.overhear(unit)
        t_prev = t
    verdicts = open_many([data for _, data in stream])
    if len(verdicts) != len(stream):
        raise ParameterError(f"open_many returned {len(verdicts)} verdicts for {len(stream)} units")
    counts = SecurityCounts()
    sent = accepted = 0
    for (kind, _), ok in zip(stream, verdicts, strict=True):
        if kind is None:
            sent += 1
            accepted += int(ok)
            continue
        counts.sent[kind] += 1
        if ok:
            counts.accepted_forged += 1
        else:
            counts.rejected[kind] += 1
    return AttackResult(sent, accepted, counts)


# ---- the rogue on the emulator's radio channel (radio schedule v2) ---------------------------

GROUP_ID = 0x13          # protocol/radio_v2.py MSG_GROUP
NO_SLOT = 0xFF
UNIT_SIZE = 14
UPLINK_PAYLOAD = 31      # protocol/radio_v2.py TELEMETRY_V2_PAYLOAD: an UPLINK after its id byte
STATUS_AT = 23           # the TELEMETRY status byte in that payload (the gateway range-checks it)
STATUS_MASK = 0x7F       # the defined telemetry_status bits
UPLINK_SEED = 1000       # the uplink rogues' seeds: seed + UPLINK_SEED + robot


def rogue_group(unit: bytes) -> bytes:
    """A GROUP radio body carrying one (rogue) unit, no telemetry slot: what a transmitter on the
    broadcast address sends (header: id, window_us 0, slot0 NO_SLOT)."""
    return bytes([GROUP_ID, 0, 0, NO_SLOT]) + bytes(unit)


@dataclass(frozen=True)
class RadioInjection:
    """One rogue GROUP body on the air at ``t``: its kind, the robot its unit names, the body."""

    t: float
    kind: str
    robot: int
    body: bytes


@dataclass(frozen=True)
class UplinkInjection:
    """One rogue UPLINK on the air at ``t``, as the gateway would relay it: its kind, the robot
    it names, the TELEMETRY_V2 payload (the UPLINK after its id byte)."""

    t: float
    kind: str
    robot: int
    payload: bytes


class RogueRadio:
    """A rogue transmitter on the emulator's channel: per target robot one
    :class:`RogueTransmitter` (rate split evenly, seeds ``seed + robot``) that hears that robot's
    units in the genuine GROUP broadcasts (:meth:`overhear`) and sends GROUP bodies of its own
    (:meth:`emit`).  Forged units name a target robot (else no robot would even look at them);
    :meth:`score` takes the receiver's verdict and keeps :attr:`counts`.  ``start_s``: quiet
    before (the host's start-up).

    ``uplink_rate_hz`` > 0: it also forges the robots' UPLINKs toward the gateway (and so the
    host): per target robot one more :class:`RogueTransmitter` (seeds ``seed + UPLINK_SEED +
    robot``) hears that robot's uplinks (:meth:`overhear_uplink`) and sends forged, replayed,
    reordered and bit-flipped ones (:meth:`emit_uplinks`), scored by the host's verdicts
    (:meth:`score_uplink`, :attr:`uplink_counts`)."""

    def __init__(self, config: RogueConfig, robots: Sequence[int], start_s: float = 0.0,
                 uplink_rate_hz: float = 0.0) -> None:
        if not robots:
            raise ParameterError("rogue_transmitter.robots: needs at least one robot")
        RogueConfig(uplink_rate_hz, config.kinds, 0)  # range check
        self.robots = list(robots)
        self.start_s = start_s
        share = config.rate_hz / len(self.robots)
        self._tx = {r: RogueTransmitter(RogueConfig(share, config.kinds, config.seed + r))
                    for r in self.robots}
        self.counts = SecurityCounts()
        up_share = uplink_rate_hz / len(self.robots)
        self._up = {r: RogueTransmitter(RogueConfig(up_share, config.kinds,
                                                    config.seed + UPLINK_SEED + r))
                    for r in self.robots} if uplink_rate_hz > 0 else {}
        self.uplink_counts = SecurityCounts()

    @property
    def forges_uplinks(self) -> bool:
        return bool(self._up)

    def overhear_uplink(self, payload: bytes) -> None:
        """A robot's UPLINK went over the air (``payload``: the TELEMETRY_V2 payload it makes)."""
        tx = self._up.get(payload[0]) if len(payload) == UPLINK_PAYLOAD else None
        if tx is not None:
            tx.overhear(payload)

    def emit_uplinks(self, t_from: float, t_to: float) -> list[UplinkInjection]:
        """The UPLINKs the rogue sends in (t_from, t_to], in time order.  A forged one names its
        target robot and carries defined status bits (what gets past the gateway's checks)."""
        t_from = max(t_from, self.start_s)
        if t_to <= t_from or not self._up:
            return []
        out: list[UplinkInjection] = []
        for r, tx in self._up.items():
            for inj in tx.emit(t_from, t_to):
                p = bytearray(inj.data)
                if len(p) != UPLINK_PAYLOAD:
                    continue  # forged before any uplink was heard: it does not know the size
                if inj.kind == "forged":
                    p[0] = r
                    p[STATUS_AT] &= STATUS_MASK
                out.append(UplinkInjection(inj.t, inj.kind, p[0], bytes(p)))
        out.sort(key=lambda i: i.t)
        return out

    def score_uplink(self, kind: str, accepted: bool) -> None:
        """The host's verdict on one rogue uplink (accepted: the host used it as telemetry)."""
        self.uplink_counts.sent[kind] += 1
        if accepted:
            self.uplink_counts.accepted_forged += 1
        else:
            self.uplink_counts.rejected[kind] += 1

    def overhear(self, body: bytes) -> None:
        """A radio body went over the air: the units of a GROUP are recorded per robot."""
        if len(body) < 4 + UNIT_SIZE or body[0] != GROUP_ID:
            return
        for off in range(4, len(body) - UNIT_SIZE + 1, UNIT_SIZE):
            unit = body[off:off + UNIT_SIZE]
            tx = self._tx.get(unit[0])
            if tx is not None:
                tx.overhear(unit)

    def emit(self, t_from: float, t_to: float) -> list[RadioInjection]:
        """The GROUP bodies the rogue sends in (t_from, t_to], in time order."""
        t_from = max(t_from, self.start_s)
        if t_to <= t_from:
            return []
        out: list[RadioInjection] = []
        for r, tx in self._tx.items():
            for inj in tx.emit(t_from, t_to):
                unit = inj.data
                if inj.kind == "forged":
                    unit = bytes([r]) + unit[1:]
                if len(unit) != UNIT_SIZE:
                    continue
                out.append(RadioInjection(inj.t, inj.kind, unit[0], rogue_group(unit)))
        out.sort(key=lambda i: i.t)
        return out

    def score(self, inj: RadioInjection, accepted: bool) -> None:
        """The receiver's verdict on one injection (accepted: a robot acted on it)."""
        self.counts.sent[inj.kind] += 1
        if accepted:
            self.counts.accepted_forged += 1
        else:
            self.counts.rejected[inj.kind] += 1

    def summary(self) -> dict[str, int]:
        """summary.json's ``security`` keys over both directions, what was sent by kind (to the
        robots), and the uplink side's own figures (``uplink_*``)."""
        down, up = self.counts, self.uplink_counts
        out = {"forged_rejected": down.forged_rejected + up.forged_rejected,
               "replayed_rejected": down.replayed_rejected + up.replayed_rejected,
               "accepted_forged": down.accepted_forged + up.accepted_forged}
        out.update({f"sent_{k}": v for k, v in down.sent.items()})
        out.update({f"uplink_sent_{k}": v for k, v in up.sent.items()})
        out.update({"uplink_forged_rejected": up.forged_rejected,
                    "uplink_replayed_rejected": up.replayed_rejected,
                    "uplink_accepted_forged": up.accepted_forged})
        return out
