"""The fixed-rate loop: runs a tick function on a fixed grid of deadlines that never drifts.

Tick k is due at ``start + k * period``.  The loop records, per tick, its start
lateness (jitter) and its compute time.  A tick whose compute time exceeds the
period is an *overrun*; when a tick ends after the next deadline has fully passed,
the missed deadlines are counted as ``skipped_slots``.  Every overrun or tick that
skipped deadlines becomes a :class:`SlowTick`, kept in ``LoopStats.slow_ticks`` and
reported through ``on_slow_tick`` (the runtime logs it) — a slow tick is never silently
skipped, and the grid is kept, so the loop never drifts.  With a ``usage`` probe
(:class:`host.runtime.thread_usage.ThreadUsageProbe`) each slow tick also says what the
OS did to the thread meanwhile (CPU time, waiting for the CPU, page faults).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from host.runtime.clock import Clock
from host.runtime.thread_usage import ThreadUsage

MAX_SLOW_TICKS_KEPT = 1000


@dataclass(frozen=True)
class SlowTick:
    k: int  # the tick's index
    duration_s: float  # its compute time
    missed: int  # deadlines that passed without a tick because of it
    usage: ThreadUsage | None = None  # what the OS did to the thread during it, if probed

    @property
    def lost_s(self) -> float | None:
        """Time neither running nor waiting for a CPU: blocked, or the VM's CPU taken away (None
        without a usage probe)."""
        u = self.usage
        return None if u is None else self.duration_s - u.cpu_s - u.wait_s

    def describe(self) -> str:
        text = f"tick {self.k} took {self.duration_s * 1e3:.1f} ms"
        u, lost = self.usage, self.lost_s
        if u is not None and lost is not None:
            text += f" ({u.describe()}"
            if lost > 1e-3:
                text += (f"; {lost * 1e3:.1f} ms neither running nor waiting: "
                         + ("blocked" if u.voluntary_switches else "stolen by the machine (VM host)"))
            text += ")"
        return text + f"; {self.missed} deadline(s) passed without a tick"


@dataclass
class LoopStats:
    """What the loop measured.  Arrays are per tick, in seconds."""

    period: float
    ticks: int = 0
    overruns: int = 0
    skipped_slots: int = 0
    jitter: list[float] = field(default_factory=list)  # start - deadline, >= 0
    compute: list[float] = field(default_factory=list)  # tick function duration
    slow_ticks: list[SlowTick] = field(default_factory=list)  # the first MAX_SLOW_TICKS_KEPT

    def percentiles_ms(self, values: list[float], qs: tuple[float, ...] = (50, 99)) -> list[float]:
        if not values:
            return [0.0 for _ in qs]
        return [float(v) * 1e3 for v in np.percentile(np.asarray(values), qs)]

    def summary(self) -> dict[str, float | int]:
        j50, j99 = self.percentiles_ms(self.jitter)
        c50, c99 = self.percentiles_ms(self.compute)
        return {
            "ticks": self.ticks,
            "overruns": self.overruns,
            "skipped_slots": self.skipped_slots,
            "jitter_p50_ms": j50,
            "jitter_p99_ms": j99,
            "tick_compute_p50_ms": c50,
            "tick_compute_p99_ms": c99,
        }


TickFn = Callable[[int, float], bool]  # (tick index, scheduled time) -> keep going?


class FixedRateLoop:
    """Call ``tick(k, t_k)`` every ``period`` seconds of ``clock`` until it returns False."""

    def __init__(
        self,
        clock: Clock,
        period: float,
        on_slow_tick: Callable[[SlowTick], None] | None = None,
        compute_timer: Callable[[], float] | None = None,
        usage: Callable[[], ThreadUsage] | None = None,
    ) -> None:
        if not period > 0:
            raise ValueError("period must be > 0")
        self.clock = clock
        self.period = period
        self.stats = LoopStats(period=period)
        self.on_slow_tick = on_slow_tick
        #: measures each tick's compute time; the clock itself by default.  In lockstep the
        #: runtime passes time.perf_counter, so compute is real CPU-side time while the schedule
        #: stays simulated.
        self.compute_timer = compute_timer or clock.now
        #: samples the thread's OS-level usage around every tick (a few us), for slow-tick reports
        self.usage = usage
        self._stop = False

    def stop(self) -> None:
        """Ask the loop to return after the current tick (safe from a signal handler)."""
        self._stop = True

    def run(self, tick: TickFn, max_ticks: int | None = None) -> LoopStats:
        clock, period, stats, usage = self.clock, self.period, self.stats, self.usage
        start = clock.now()
        k = 0
        while not self._stop and (max_ticks is None or stats.ticks < max_ticks):
            deadline = start + k * period
            clock.sleep_until(deadline)
            u0 = usage() if usage is not None else None
            t0 = clock.now()
            c0 = self.compute_timer()
            keep_going = tick(k, deadline)
            compute = self.compute_timer() - c0
            t1 = clock.now()
            u1 = usage() if usage is not None else None
            stats.ticks += 1
            stats.jitter.append(max(0.0, t0 - deadline))
            stats.compute.append(compute)
            overrun = compute > period
            if overrun:
                stats.overruns += 1
            next_k = k + 1
            late_slots = max(0, int((t1 - start) / period) - next_k)  # whole deadlines already gone
            if overrun or late_slots:
                slow = SlowTick(k, compute, late_slots, None if u0 is None or u1 is None else u1 - u0)
                if len(stats.slow_ticks) < MAX_SLOW_TICKS_KEPT:
                    stats.slow_ticks.append(slow)
                if self.on_slow_tick is not None:
                    self.on_slow_tick(slow)
                stats.skipped_slots += late_slots
                next_k += late_slots
            k = next_k
            if not keep_going:
                break
        return stats
