"""Clocks the runtime reads instead of the system time (docs/architecture.md principle 3).

``WallClock`` is the lab's monotonic clock.  ``SimClock`` is simulated lockstep time:
``sleep_until`` jumps straight to the deadline and calls the registered advance
hooks first, so an in-process emulator steps exactly to that instant.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Seconds, monotonic; the origin is arbitrary."""
        ...

    def sleep_until(self, t: float) -> None:
        """Return at (or just after) time ``t``; return at once if ``t`` has passed."""
        ...


class WallClock:
    """``time.monotonic``; sleeps, then spins the last ``spin_s`` for a sub-millisecond wake-up."""

    def __init__(self, spin_s: float = 0.0015) -> None:
        self.spin_s = spin_s

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        remaining = t - time.monotonic()
        if remaining > self.spin_s:
            time.sleep(remaining - self.spin_s)
        while time.monotonic() < t:
            pass


class SimClock:
    """Simulated time.  ``advance_hooks`` are called with the new time before it takes effect."""

    def __init__(self, start: float = 0.0) -> None:
        self._t = start
        self.advance_hooks: list[Callable[[float], None]] = []

    def now(self) -> float:
        return self._t

    def sleep_until(self, t: float) -> None:
        if t > self._t:
            for hook in self.advance_hooks:
                hook(t)
            self._t = t

    def spend(self, seconds: float) -> None:
        """Let simulated compute time pass (tests of overrun accounting)."""
        self.sleep_until(self._t + seconds)
