"""loop.realtime: SCHED_FIFO, CPU pinning and locked memory, applied, refused and undone.

Scheduling policy and memory locking are faked here (the test process must not become a
real-time process); CPU pinning is real but pins to a CPU the process already may use.
"""

from __future__ import annotations

import os
from typing import Any

import pytest

from host.runtime import realtime
from host.runtime.realtime import RealtimeError, RealtimeRequest, apply_realtime


class FakeScheduler:
    """Stands in for os.sched_* (policy) and libc's mlockall/munlockall."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, allow: bool = True) -> None:
        self.policy = (os.SCHED_OTHER, 0)
        self.allow = allow
        self.libc: list[tuple[Any, ...]] = []
        monkeypatch.setattr(realtime.os, "sched_getscheduler", lambda pid: self.policy[0])
        monkeypatch.setattr(realtime.os, "sched_getparam", lambda pid: os.sched_param(self.policy[1]))
        monkeypatch.setattr(realtime.os, "sched_setscheduler", self._set)
        monkeypatch.setattr(realtime, "_libc_call", lambda name, *a: self.libc.append((name, *a)) or 0)

    def _set(self, pid: int, policy: int, param: os.sched_param) -> None:
        if not self.allow:
            raise PermissionError(1, "Operation not permitted")
        self.policy = (policy, param.sched_priority)


def test_nothing_requested_changes_nothing(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = FakeScheduler(monkeypatch)
    assert not RealtimeRequest().wanted
    state = apply_realtime(RealtimeRequest())
    assert state.summary() == {"priority": 0, "cpus": [], "memory_locked": False, "warnings": []}
    assert fake.policy == (os.SCHED_OTHER, 0) and fake.libc == []


def test_fifo_priority_and_locked_memory_are_applied_then_undone(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = FakeScheduler(monkeypatch)
    monkeypatch.setattr(realtime, "_memlock_unlimited", lambda: True)
    state = apply_realtime(RealtimeRequest(priority=50, lock_memory=True))
    assert fake.policy == (os.SCHED_FIFO, 50)
    assert fake.libc == [("mlockall", realtime.MCL_CURRENT | realtime.MCL_FUTURE)]
    assert state.summary() == {"priority": 50, "cpus": [], "memory_locked": True, "warnings": []}
    state.restore()
    assert fake.policy == (os.SCHED_OTHER, 0)
    assert fake.libc[-1] == ("munlockall",)
    assert state.priority == 50 and state.memory_locked  # the record of what the run had stays
    state.restore()  # twice is harmless
    assert fake.libc.count(("munlockall",)) == 1


def test_cpu_pinning_is_real_and_restored() -> None:
    before = os.sched_getaffinity(0)
    cpu = min(before)
    state = apply_realtime(RealtimeRequest(cpus=(cpu,)))
    try:
        assert os.sched_getaffinity(0) == {cpu}
        assert state.cpus == (cpu,)
    finally:
        state.restore()
    assert os.sched_getaffinity(0) == before


def test_a_refused_priority_is_a_warning_with_the_fix(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = FakeScheduler(monkeypatch, allow=False)
    state = apply_realtime(RealtimeRequest(priority=60))
    assert state.priority == 0 and fake.policy == (os.SCHED_OTHER, 0)
    (warning,) = state.warnings
    assert warning.startswith("loop.realtime.priority:")
    assert "CAP_SYS_NICE" in warning and "rtprio 60" in warning


def test_a_cpu_that_does_not_exist_is_named() -> None:
    state = apply_realtime(RealtimeRequest(cpus=(4096,)))
    assert state.cpus == ()
    assert state.warnings
    assert state.warnings[0].startswith("loop.realtime.cpus: cannot pin the loop to CPUs [4096]")


def test_memory_is_not_locked_under_a_finite_limit(monkeypatch: pytest.MonkeyPatch) -> None:
    fake = FakeScheduler(monkeypatch)
    monkeypatch.setattr(realtime.os, "geteuid", lambda: 1000)
    monkeypatch.setattr(realtime.resource, "getrlimit", lambda which: (8 << 20, 8 << 20))
    state = apply_realtime(RealtimeRequest(lock_memory=True))
    assert not state.memory_locked and fake.libc == []
    assert "memlock unlimited" in state.warnings[0]


def test_required_settings_raise_and_undo_what_was_done(monkeypatch: pytest.MonkeyPatch) -> None:
    FakeScheduler(monkeypatch, allow=False)
    before = os.sched_getaffinity(0)
    with pytest.raises(RealtimeError, match=r"loop\.realtime\.priority"):
        apply_realtime(RealtimeRequest(priority=50, cpus=(min(before),), required=True))
    assert os.sched_getaffinity(0) == before
