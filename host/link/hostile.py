"""``hostile:KEY=VALUE,...:INNER_URL``: a seeded damaging line in front of any other transport.

    hostile:flip=1e-4,drop=1e-3,dup=1e-3,seed=7:sim://partial_fault
    hostile:garbage=0.02,seed=3:/dev/pts/5

The wrapper cuts each direction's byte stream into frames at the 0x00 delimiters (the
serial leg's framing, protocol/README.md) and damages every frame's body on its own, with a
random generator seeded from ``seed``, the direction, the frame's bytes and how often that
exact frame went by before.  So the damage a frame gets does not depend on how the OS chunks
reads, nor on frames sent before it: a lockstep host that resends a tick (say under load)
does not shift the damage of everything that follows, and a run is reproducible.

Keys (rates lie in 0..1; all default to 0):

=============  =================================================================
``flip``       per bit: the bit is inverted (a bit error rate)
``drop``       per byte: the byte is lost
``dup``        per byte: the byte arrives twice
``dropframe``  per frame: the whole frame, delimiter included, is lost
``dupframe``   per frame: the frame (as damaged) arrives twice
``garbage``    per frame: a chunk of 1..``garbage_max`` random non-zero bytes, with
               its own delimiter, arrives just before the frame
``garbage_max`` the longest garbage chunk in bytes (default 16, 1..255)
``seed``       the generator's seed (an integer, default 0)
``dir``        ``both`` (default), ``tx`` (host -> peer writes only) or ``rx`` (reads)
=============  =================================================================

The delimiters themselves are never damaged, so every damaged frame stays a frame of its
own (a flip may still turn a body byte into 0x00 and split it).  :attr:`HostileTransport.tx`
and :attr:`HostileTransport.rx` count what was done (:class:`DamageCounts`); their
``visible_errors`` is the number of bad frames the receiver's
:class:`protocol.FrameDecoder` must count for it (each non-empty piece of a damaged body,
each garbage chunk), up to the 2^-16 chance of a damaged piece passing the CRC.

Only whole frames pass: bytes after the last 0x00 of a write or read wait for their
delimiter (a frame receiver cannot use them before it anyway).  With every rate 0 the
wrapper is transparent and passes bytes as they come.  When the inner transport is the
in-process emulator (``sim://``), its ``advance``/``advance_to`` are passed through, so the
mission still runs it in lockstep.
"""

from __future__ import annotations

import hashlib
import math
import random
from collections import OrderedDict
from dataclasses import dataclass, fields
from typing import Any

from host.link.errors import TransportError
from host.link.transport import Transport

PREFIX = "hostile:"
_RATE_KEYS = ("flip", "drop", "dup", "dropframe", "dupframe", "garbage")
_OCCURRENCES_KEPT = 4096  # frames remembered to number repeats (resends are close in time)


@dataclass(frozen=True)
class Damage:
    """Rates of each kind of damage (see the module docstring) and the seed."""

    flip: float = 0.0
    drop: float = 0.0
    dup: float = 0.0
    dropframe: float = 0.0
    dupframe: float = 0.0
    garbage: float = 0.0
    garbage_max: int = 16
    seed: int = 0
    dir: str = "both"

    @property
    def harmless(self) -> bool:
        return not any(getattr(self, k) for k in _RATE_KEYS)

    def applies_to(self, direction: str) -> bool:
        return self.dir in ("both", direction)


@dataclass
class DamageCounts:
    """What the wrapper did to one direction."""

    frames: int = 0  # frames that went in (non-empty, delimited)
    frames_damaged: int = 0  # frames whose body arrived changed
    frames_dropped: int = 0  # frames that vanished whole (no error can show them)
    frames_duplicated: int = 0
    bits_flipped: int = 0
    bytes_dropped: int = 0
    bytes_duplicated: int = 0
    garbage_chunks: int = 0
    garbage_bytes: int = 0
    visible_errors: int = 0  # bad frames the receiver's decoder must count

    @property
    def frames_lost(self) -> int:
        """Frames the receiver does not get as sent: damaged or dropped."""
        return self.frames_damaged + self.frames_dropped

    def as_dict(self) -> dict[str, int]:
        out = {f.name: int(getattr(self, f.name)) for f in fields(self)}
        out["frames_lost"] = self.frames_lost
        return out


def parse_hostile_url(url: str) -> tuple[Damage, str]:
    """``hostile:KEY=VALUE,...:INNER`` -> (the damage, the inner URL); TransportError names the key."""
    if not url.startswith(PREFIX):
        raise TransportError(f"{url}: not a hostile: URL")
    params, sep, inner = url[len(PREFIX):].partition(":")
    if not sep or not inner:
        raise TransportError(f"{url}: expected hostile:KEY=VALUE,...:INNER_URL, "
                             f"e.g. hostile:flip=1e-4,seed=7:sim://partial_fault")
    values: dict[str, Any] = {}
    known = {f.name for f in fields(Damage)}
    for item in filter(None, params.split(",")):
        key, eq, text = item.partition("=")
        key = key.strip()
        if not eq or key not in known:
            raise TransportError(f"{url}: unknown hostile parameter {item!r}; "
                                 f"known: {', '.join(sorted(known))}")
        if key in values:
            raise TransportError(f"{url}: hostile parameter {key!r} given twice")
        if key == "dir":
            if text not in ("both", "tx", "rx"):
                raise TransportError(f"{url}: dir must be both, tx or rx, got {text!r}")
            values[key] = text
        elif key in ("seed", "garbage_max"):
            try:
                values[key] = int(text)
            except ValueError:
                raise TransportError(f"{url}: {key} must be an integer, got {text!r}") from None
            if key == "garbage_max" and not 1 <= values[key] <= 255:
                raise TransportError(f"{url}: garbage_max must lie in 1..255, got {text!r}")
        else:
            try:
                rate = float(text)
            except ValueError:
                raise TransportError(f"{url}: {key} must be a number, got {text!r}") from None
            if not 0.0 <= rate <= 1.0:  # also refuses nan
                raise TransportError(f"{url}: {key} is a probability and must lie in 0..1, got {text!r}")
            values[key] = rate
    return Damage(**values), inner


class _Direction:
    """The damage applied to one direction's stream, frame by frame."""

    def __init__(self, damage: Damage, name: str) -> None:
        self.damage = damage
        self.active = damage.applies_to(name) and not damage.harmless
        self.counts = DamageCounts()
        self._tag = f"{damage.seed}/{name}/".encode()
        self._pending = bytearray()
        self._seen: OrderedDict[bytes, int] = OrderedDict()

    def process(self, data: bytes) -> bytes:
        if not self.active:
            return data
        buf = self._pending
        buf += data
        end = buf.rfind(b"\x00")
        if end < 0:
            return b""
        whole = bytes(buf[: end + 1])
        del buf[: end + 1]
        out = bytearray()
        start = 0
        while start < len(whole):
            stop = whole.index(b"\x00", start)
            body = whole[start:stop]
            start = stop + 1
            if body:
                out += self._frame(body)
            else:
                out += b"\x00"  # idle fill passes
        return bytes(out)

    def _rng(self, body: bytes) -> random.Random:
        key = hashlib.blake2b(self._tag + body, digest_size=16).digest()
        seen = self._seen
        n = seen.pop(key, 0)
        seen[key] = n + 1
        if len(seen) > _OCCURRENCES_KEPT:
            seen.popitem(last=False)
        return random.Random(key + n.to_bytes(4, "little"))

    def _frame(self, body: bytes) -> bytes:
        d, c = self.damage, self.counts
        c.frames += 1
        rng = self._rng(body)
        out = bytearray()
        if d.garbage and rng.random() < d.garbage:
            size = rng.randint(1, d.garbage_max)
            out += bytes(rng.randint(1, 255) for _ in range(size)) + b"\x00"
            c.garbage_chunks += 1
            c.garbage_bytes += size
            c.visible_errors += 1
        if d.dropframe and rng.random() < d.dropframe:
            c.frames_dropped += 1
            return bytes(out)
        damaged = bytearray(body)
        if d.flip:
            for bit in _events(rng, d.flip, 8 * len(body)):
                damaged[bit >> 3] ^= 1 << (bit & 7)
                c.bits_flipped += 1
        if d.drop or d.dup:
            drops = set(_events(rng, d.drop, len(damaged))) if d.drop else set()
            dups = set(_events(rng, d.dup, len(damaged))) if d.dup else set()
            if drops or dups:
                c.bytes_dropped += len(drops)
                c.bytes_duplicated += len(dups - drops)
                rebuilt = bytearray()
                for i, b in enumerate(damaged):
                    if i in drops:
                        continue
                    rebuilt.append(b)
                    if i in dups:
                        rebuilt.append(b)
                damaged = rebuilt
        frame = bytes(damaged)
        copies = 2 if d.dupframe and rng.random() < d.dupframe else 1
        if copies == 2:
            c.frames_duplicated += 1
        if frame != body:
            c.frames_damaged += 1
            c.visible_errors += copies * sum(1 for piece in frame.split(b"\x00") if piece)
        out += (frame + b"\x00") * copies
        return bytes(out)


def _events(rng: random.Random, p: float, n: int) -> list[int]:
    """Positions in 0..n-1 hit by independent events of probability p (geometric skips)."""
    if p <= 0.0 or n <= 0:
        return []
    if p >= 1.0:
        return list(range(n))
    log_q = math.log1p(-p)
    out: list[int] = []
    i = -1
    while True:
        i += 1 + int(math.log(1.0 - rng.random()) / log_q)
        if i >= n:
            return out
        out.append(i)


class HostileTransport(Transport):
    """Wraps another transport (opened from the inner URL) and damages what passes."""

    def __init__(self, url: str, **kwargs: Any) -> None:
        super().__init__(url)
        from host.link.transport import open_transport

        self.damage, inner_url = parse_hostile_url(url)
        self.inner = open_transport(inner_url, **kwargs)
        self._tx = _Direction(self.damage, "tx")
        self._rx = _Direction(self.damage, "rx")
        self.warnings: list[str] = list(getattr(self.inner, "warnings", ()))
        if hasattr(self.inner, "advance_to"):  # the in-process emulator: keep it in lockstep
            self.advance = self.inner.advance  # type: ignore[attr-defined]
            self.advance_to = self.inner.advance_to  # type: ignore[attr-defined]

    @property
    def tx(self) -> DamageCounts:
        """What was done to the bytes written (host -> peer)."""
        return self._tx.counts

    @property
    def rx(self) -> DamageCounts:
        """What was done to the bytes read (peer -> host)."""
        return self._rx.counts

    def _write_internal(self, data: bytes) -> None:
        out = self._tx.process(data)
        if out:
            self.inner.write(out)

    def _read_internal(self, timeout: float) -> bytes:
        return self._rx.process(self.inner.read(timeout))

    def _close_internal(self) -> None:
        self.inner.close()

    def _reset_input_internal(self) -> None:
        self.inner.reset_input()
        self._rx._pending.clear()
