"""What the OS did to the loop's thread during a tick: CPU time, waiting for a CPU, faults, preemptions.

A tick that overruns has one of four causes, and each has its own remedy:

========================  =====================================  ================================
what the delta shows      cause                                  remedy
========================  =====================================  ================================
``wait_s`` large          another task had the CPU (preempted)   ``loop.realtime.priority``, cpus
``minor/major_faults``    memory touched for the first time      ``loop.realtime.lock_memory``
``cpu_s`` ≈ duration,     the tick's own work was slow, or the   look at the tick's work; on a VM,
neither of the above      machine ran slowly / stalled (a VM's   compare with ``bench/loop.py``'s
                          host, SMIs) without telling the guest  stall probe
========================  =====================================  ================================

:meth:`ThreadUsage.now` samples the calling thread (Linux): ``time.thread_time`` for CPU time,
``/proc/thread-self/schedstat`` for the time spent runnable but waiting for a CPU, and
``getrusage(RUSAGE_THREAD)`` for page faults and context switches.  One sample costs a few
microseconds.  Where ``/proc`` or ``RUSAGE_THREAD`` is missing, those fields stay 0.
"""

from __future__ import annotations

import os
import resource
import time
from dataclasses import dataclass

_RUSAGE_THREAD = getattr(resource, "RUSAGE_THREAD", None)


@dataclass(frozen=True)
class ThreadUsage:
    cpu_s: float = 0.0  # CPU time of this thread (user + system)
    wait_s: float = 0.0  # time runnable but not running (another task had the CPU)
    minor_faults: int = 0
    major_faults: int = 0
    involuntary_switches: int = 0  # preemptions
    voluntary_switches: int = 0  # blocking calls (sleep, I/O)

    def __sub__(self, other: ThreadUsage) -> ThreadUsage:
        return ThreadUsage(
            self.cpu_s - other.cpu_s,
            self.wait_s - other.wait_s,
            self.minor_faults - other.minor_faults,
            self.major_faults - other.major_faults,
            self.involuntary_switches - other.involuntary_switches,
            self.voluntary_switches - other.voluntary_switches,
        )

    def describe(self) -> str:
        """One phrase for a log line, e.g. ``CPU 9.9 ms, waited 4.4 ms for the CPU, 3 preemptions,
        0 page faults``."""
        return (
            f"CPU {self.cpu_s * 1e3:.1f} ms, waited {self.wait_s * 1e3:.1f} ms for the CPU, "
            f"{self.involuntary_switches} preemptions, {self.minor_faults + self.major_faults} page faults"
        )

    def as_dict(self) -> dict[str, float | int]:
        return {
            "cpu_ms": self.cpu_s * 1e3,
            "wait_ms": self.wait_s * 1e3,
            "minor_faults": self.minor_faults,
            "major_faults": self.major_faults,
            "involuntary_switches": self.involuntary_switches,
            "voluntary_switches": self.voluntary_switches,
        }


class ThreadUsageProbe:
    """Samples :class:`ThreadUsage` for the thread that created it (keep it on that thread)."""

    def __init__(self) -> None:
        try:
            self._schedstat: int | None = os.open("/proc/thread-self/schedstat", os.O_RDONLY)
        except OSError:
            self._schedstat = None

    def now(self) -> ThreadUsage:
        wait_ns = 0
        if self._schedstat is not None:
            try:
                fields = os.pread(self._schedstat, 128, 0).split()
                wait_ns = int(fields[1])
            except (OSError, IndexError, ValueError):
                wait_ns = 0
        cpu = time.thread_time()
        if _RUSAGE_THREAD is None:
            return ThreadUsage(cpu, wait_ns * 1e-9)
        ru = resource.getrusage(_RUSAGE_THREAD)
        return ThreadUsage(cpu, wait_ns * 1e-9, ru.ru_minflt, ru.ru_majflt, ru.ru_nivcsw, ru.ru_nvcsw)

    def close(self) -> None:
        if self._schedstat is not None:
            os.close(self._schedstat)
            self._schedstat = None
