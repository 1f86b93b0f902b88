"""Real-time settings for the wall-clock control loop: priority, CPU pinning, locked memory.

A 100 Hz loop on a general-purpose Linux machine misses deadlines when another process takes
its CPU (the scheduler preempts it) or when it touches memory the kernel has not mapped yet
(page faults).  The usual remedies, the ones ``ros2_control`` and JACK audio ask for too:

- ``priority`` 1..99 runs the loop under ``SCHED_FIFO``: no ordinary process preempts it.  It
  needs root, ``CAP_SYS_NICE``, or an ``rtprio`` limit (``/etc/security/limits.conf``:
  ``@daftc - rtprio 60``).  The loop sleeps most of every period, so it cannot starve the
  machine, and the kernel's RT throttling (95 % per second) stays a backstop.
- ``cpus`` pins the loop's thread to those CPUs (keep the emulator or other busy work off them).
- ``lock_memory`` calls ``mlockall(MCL_CURRENT | MCL_FUTURE)``: everything mapped now or later is
  resident, so no tick waits on a page fault.  Only done when locked memory is unlimited for
  this process (root, or ``memlock unlimited``): with a finite limit, ``MCL_FUTURE`` would make
  later allocations fail.  numpy's BLAS maps its 32 MiB work buffer on its first call; that
  call is made here, before locking, so it is not the first tick that pays for faulting it in
  (measured: 108 ms inside tick 3 otherwise).

:func:`apply_realtime` applies what it can and returns a :class:`RealtimeState`: what took
effect, a warning with the fix for each thing that did not, and :meth:`RealtimeState.restore`
to put the process back as it was (the mission calls it on exit).  With ``required: true`` a
setting that cannot be applied raises :class:`RealtimeError` instead.  Only the wall-clock loop
uses these; lockstep runs (tests, ``daftc demo``) never change the process's scheduling.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools
import os
import resource
from dataclasses import dataclass, field
from typing import Any

from host.errors import HostError
from host.estimation.config_dict import ConfigBase, require

MCL_CURRENT, MCL_FUTURE = 1, 2


class RealtimeError(HostError):
    """A real-time setting marked ``required`` could not be applied."""


@dataclass(frozen=True)
class RealtimeRequest(ConfigBase):
    """What to ask of the OS (``loop.realtime`` in the lab configuration)."""

    priority: int = 0  # 0: normal scheduling; 1..99: SCHED_FIFO at that priority
    cpus: tuple[int, ...] = ()  # pin the loop to these CPUs; () leaves the affinity alone
    lock_memory: bool = False
    required: bool = False  # raise instead of warning when something cannot be applied

    def __post_init__(self) -> None:
        require(0 <= self.priority <= 99, "loop.realtime.priority",
                "must lie in 0..99 (0: normal scheduling)")
        for c in self.cpus:
            require(c >= 0, "loop.realtime.cpus", f"CPU {c} is negative")

    @property
    def wanted(self) -> bool:
        return self.priority > 0 or bool(self.cpus) or self.lock_memory


@dataclass
class RealtimeState:
    """What :func:`apply_realtime` did (kept as a record after :meth:`restore` undoes it)."""

    priority: int = 0  # the SCHED_FIFO priority in effect, 0 if normal scheduling
    cpus: tuple[int, ...] = ()  # the affinity set by us, () if untouched
    memory_locked: bool = False
    warnings: list[str] = field(default_factory=list)
    _saved_policy: tuple[int, int] | None = None
    _saved_cpus: set[int] | None = None
    _unlock: bool = False

    def summary(self) -> dict[str, Any]:
        return {
            "priority": self.priority,
            "cpus": list(self.cpus),
            "memory_locked": self.memory_locked,
            "warnings": list(self.warnings),
        }

    def restore(self) -> None:
        """Put scheduling, affinity and memory locking back as they were before."""
        if self._saved_policy is not None:
            policy, prio = self._saved_policy
            with contextlib.suppress(OSError):
                os.sched_setscheduler(0, policy, os.sched_param(prio))
            self._saved_policy = None
        if self._saved_cpus is not None:
            with contextlib.suppress(OSError):
                os.sched_setaffinity(0, self._saved_cpus)
            self._saved_cpus = None
        if self._unlock:
            _libc_call("munlockall")
            self._unlock = False


@functools.cache
def _libc() -> ctypes.CDLL:
    return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)


def _libc_call(name: str, *args: int) -> int:
    """Call a libc function; returns 0 or the errno."""
    fn = getattr(_libc(), name)
    if fn(*args) != 0:
        return ctypes.get_errno() or -1
    return 0


def _touch_blas() -> None:
    """Make numpy's BLAS allocate its work buffer now (it does so on its first call)."""
    import numpy as np

    a = np.eye(3) + 0.5
    np.linalg.solve(a, np.ones(3))
    _ = a @ a


def _memlock_unlimited() -> bool:
    if os.geteuid() == 0:
        return True
    soft, _hard = resource.getrlimit(resource.RLIMIT_MEMLOCK)
    return soft == resource.RLIM_INFINITY


def apply_realtime(req: RealtimeRequest) -> RealtimeState:
    """Apply ``req`` to the calling process's thread; see the module docstring."""
    state = RealtimeState()
    problems: list[str] = []
    if req.cpus:
        try:
            state._saved_cpus = os.sched_getaffinity(0)
            os.sched_setaffinity(0, set(req.cpus))
            state.cpus = tuple(sorted(req.cpus))
        except OSError as exc:
            state._saved_cpus = None
            problems.append(
                f"loop.realtime.cpus: cannot pin the loop to CPUs {list(req.cpus)}: {exc.strerror} "
                f"(this machine has CPUs {sorted(os.sched_getaffinity(0))})"
            )
    if req.priority > 0:
        try:
            saved = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(req.priority))
            state._saved_policy = saved
            state.priority = req.priority
        except OSError as exc:
            problems.append(
                f"loop.realtime.priority: cannot run the loop under SCHED_FIFO {req.priority}: "
                f"{exc.strerror}; run as root, grant CAP_SYS_NICE (setcap cap_sys_nice+ep on the "
                f"python binary) or allow it in /etc/security/limits.conf (@daftc - rtprio "
                f"{req.priority}); the loop runs at normal priority"
            )
    if req.lock_memory:
        if not _memlock_unlimited():
            problems.append(
                "loop.realtime.lock_memory: locked memory is limited for this user, and locking "
                "all future allocations under a limit would make them fail; allow it in "
                "/etc/security/limits.conf (@daftc - memlock unlimited); memory is not locked"
            )
        else:
            _touch_blas()
            err = _libc_call("mlockall", MCL_CURRENT | MCL_FUTURE)
            if err == 0:
                state.memory_locked = state._unlock = True
            else:
                problems.append(f"loop.realtime.lock_memory: mlockall failed: {os.strerror(err)}")
    if problems and req.required:
        state.restore()
        raise RealtimeError("; ".join(problems))
    state.warnings.extend(problems)
    return state
