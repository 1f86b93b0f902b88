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

    def accept_rows(self, arrived: list[bool], stamp: float, now: float, tick: int) -> None:
        """:meth:`accept` for every robot at once, in row order: row k's measurement has this stamp
        when arrived[k], else nothing arrived (the same bookkeeping, one call per tick)."""
        last_stamp, gap_ticks, gap_count = self.last_stamp, self.gap_ticks, self.gap_count
        old = now - self.cfg.max_age
        for k, ok in enumerate(arrived):
            if ok:
                last = last_stamp[k]
                if (last is not None and stamp <= last) or stamp < old:
                    ok = False
                    self.stale_count[k] += 1
            if ok:
                last_stamp[k] = stamp
            else:
                gap_ticks[k].append(tick)
                gap_count[k] += 1
