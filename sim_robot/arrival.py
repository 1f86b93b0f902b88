"""Arrival jitter on the gateway -> host leg: a frame reaches the host later than it was sent.

In a wall-clock run the host reads the serial line once per tick, so which tick a sample lands
in depends on when its bytes arrive (USB latency, a loaded host, a busy FTDI chip), not on when
the robot measured it.  The emulator in lockstep delivers every frame of a gateway tick at that
tick's end, exactly when the host reads: this module adds the missing variation, seeded.

Model (:class:`ArrivalJitter`): each frame the gateway writes during one of its ticks is, with
probability ``fraction``, held for a delay drawn uniformly from (0, ``max_ms``] ms after the
tick's end; otherwise it is due at once.  The line stays FIFO, as a serial line is: a frame is
never released before the frame written ahead of it, so one held frame holds the ones behind it.
A frame is released to :meth:`JitteredGateway.read` once the gateway's simulated time reaches its
due time; time moves in gateway ticks, so a delay d lands the frame ⌈d / tick⌉ host ticks late.
Frames written outside a tick (READY, ERROR replies to the host's frames) are due at once (still
behind any held frame).  Delays come from their own stream,
``SeedSequence(seed, spawn_key=(ARRIVAL_SPAWN_KEY,))``, so switching jitter on leaves every other
random number of the run unchanged.

Off by default: a scenario without ``arrival_jitter`` gets the plain :class:`~sim_robot.gateway.Gateway`,
byte-identical to a run before this module existed.  With jitter, :class:`JitteredGateway` wraps the
gateway and forwards everything else to it unchanged.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim_robot.errors import ParameterError
from sim_robot.radio import UniformStream

#: spawn key of the arrival-jitter stream (robot streams use their address, 0..31)
ARRIVAL_SPAWN_KEY = 1000
_DELIMITER = 0x00  # every frame on the serial leg ends with the COBS delimiter


@dataclass(frozen=True)
class ArrivalJitter:
    """How late frames reach the host: ``fraction`` of them by U(0, max_ms] ms (FIFO kept)."""

    max_ms: float  # ms, the largest extra delay of one frame (> 0)
    fraction: float = 1.0  # probability that a frame is delayed at all, [0, 1]

    def __post_init__(self) -> None:
        if not (isinstance(self.max_ms, (int, float)) and math.isfinite(self.max_ms) and self.max_ms > 0):
            raise ParameterError(f"arrival_jitter.max_ms must be a number > 0, got {self.max_ms!r}")
        if not (isinstance(self.fraction, (int, float)) and 0.0 <= self.fraction <= 1.0):
            raise ParameterError(f"arrival_jitter.fraction must lie in [0, 1], got {self.fraction!r}")


def arrival_rng(seed: int) -> np.random.Generator:
    """The Generator of a run's arrival delays (independent of the robots' streams)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(ARRIVAL_SPAWN_KEY,)))


class JitteredGateway:
    """A :class:`~sim_robot.gateway.Gateway` whose output frames reach :meth:`read` late.

    Same interface as the gateway (``receive``, ``read``, ``pending_output``, ``advance``,
    ``advance_to``, ``tick``; any other attribute is the gateway's own).  ``delayed`` counts the
    frames that were held, ``frames`` all frames written.
    """

    def __init__(self, gateway: Any, jitter: ArrivalJitter, rng: np.random.Generator) -> None:
        self.gateway = gateway
        self.jitter = jitter
        self._u = UniformStream(rng)
        self._queue: deque[tuple[int, bytes]] = deque()  # (due µs, one whole frame)
        self._last_due = 0
        self._partial = b""  # bytes of a frame not yet terminated (never expected; kept whole)
        self._target_us = 0
        self.frames = 0
        self.delayed = 0
        self._drain(in_tick=False)  # the READY written at construction

    def __getattr__(self, name: str) -> Any:  # everything not wrapped is the gateway's
        return getattr(self.gateway, name)

    def _drain(self, in_tick: bool) -> None:
        """Move what the gateway wrote into the queue, each frame with its due time."""
        data = self._partial + self.gateway.read()
        if not data:
            return
        now = self.gateway.now_us
        max_us = self.jitter.max_ms * 1000.0
        frac = self.jitter.fraction
        start = 0
        while True:
            end = data.find(_DELIMITER, start)
            if end < 0:
                break
            frame = data[start : end + 1]
            start = end + 1
            due = now
            if in_tick and frac > 0.0 and self._u.next() < frac:
                # U(0, max] : 1 - u with u in [0, 1) lies in (0, 1]
                due = now + math.ceil((1.0 - self._u.next()) * max_us)
                self.delayed += 1
            due = max(due, self._last_due)  # FIFO: never ahead of the frame before it
            self._last_due = due
            self._queue.append((due, frame))
            self.frames += 1
        self._partial = data[start:]

    # -- host -> gateway ------------------------------------------------------------------------
    def receive(self, data: bytes | bytearray | memoryview) -> None:
        ticks = self.gateway.counters["ticks"]
        self.gateway.receive(data)
        self._drain(in_tick=self.gateway.counters["ticks"] != ticks)  # the "host" policy ticks here

    # -- gateway -> host ------------------------------------------------------------------------
    def read(self, size: int = -1) -> bytes:
        """The frames due by now, whole, up to ``size`` bytes (all when negative)."""
        self._drain(in_tick=False)
        now = self.gateway.now_us
        out = bytearray()
        q = self._queue
        while q and q[0][0] <= now:
            if size >= 0 and len(out) + len(q[0][1]) > size and out:
                break
            out += q.popleft()[1]
        return bytes(out)

    @property
    def pending_output(self) -> int:
        now = self.gateway.now_us
        return sum(len(f) for due, f in self._queue if due <= now) + self.gateway.pending_output

    # -- time -------------------------------------------------------------------------------------
    def tick(self) -> None:
        self._drain(in_tick=False)
        self.gateway.tick()
        self._drain(in_tick=True)

    def advance(self, dt: float) -> int:
        if not dt >= 0:
            raise ParameterError(f"advance: dt must be >= 0, got {dt!r}")
        return self.advance_to(self._target_us + round(dt * 1e6))

    def advance_to(self, t_us: int) -> int:
        """Run the gateway's ticks that complete by t_us one by one, stamping each one's frames."""
        self._target_us = max(self._target_us, t_us)
        ran = 0
        while self.gateway.now_us + self.gateway.settings.tick_us <= self._target_us:
            self.tick()
            ran += 1
        return ran
