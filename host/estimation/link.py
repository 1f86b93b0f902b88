"""Link awareness: which robots have a usable measurement this tick.

A measurement is usable when it exists, is newer than the last one used for that robot and is
not older than ``max_age`` at the tick's time.  Anything else is a gap: the estimator predicts
through it and leaves the probabilities alone, so lost radio packets can never look like a fault.
"""

from __future__ import annotations

from collections import deque

from host.estimation.config import LinkConfig


class LinkMonitor:
    """Per-robot record of the newest stamp used and of the ticks that had no usable measurement."""

    def __init__(self, n_robots: int, cfg: LinkConfig) -> None:
        self.cfg = cfg
        self.last_stamp: list[float | None] = [None] * n_robots
        self.gap_ticks: list[deque[int]] = [deque(maxlen=cfg.gap_history) for _ in range(n_robots)]
        self.gap_count = [0] * n_robots
        self.stale_count = [0] * n_robots

    def accept(self, robot: int, stamp: float | None, now: float, tick: int) -> bool:
        """True if a measurement with this stamp (None: nothing arrived) may be used at time now."""
        ok = stamp is not None
        if ok:
            last = self.last_stamp[robot]
            if (last is not None and stamp <= last) or stamp < now - self.cfg.max_age:
                ok = False
                self.stale_count[robot] += 1
        if ok:
            self.last_stamp[robot] = stamp
        else:
            self.gap_ticks[robot].append(tick)
            self.gap_count[robot] += 1
        return ok
