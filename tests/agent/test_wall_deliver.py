"""Wall clock (host.agent.group.GroupRun): the bus delivers at the START of each tick, after the wait
for its due time, so a peer process's message that lands while this process sleeps is read in the
tick it was meant for: one period old, like a neighbour in the same process (not two, as when the
deliver ran at the end of the previous tick, before the peer's message had come).

The wall clock is a fake here (time.time advances only in time.sleep, by what was asked), so the
test is deterministic and takes no wall time; the "peer process" (robots 3, 4 of the ring 1-2-3-4)
publishes its tick-k messages during the sleep before this process's tick k + 1, as a peer ticking
in phase does when its put lands a few ms after the tick's start."""

from __future__ import annotations

import time
from typing import Any

import pytest

import host.agent.group as group
from host.agent.group import run_group
from host.cli_mission import DEMO_CONFIG
from host.config import parse_lab_config
from host.team.bus import InProcessBus
from host.team.messages import ErrorMessage, StatusMessage

DT = 0.01
START = 1000.0


class FakeTime:
    """time.time / time.sleep on a fake wall clock; the CPU timers are the real ones."""

    def __init__(self, bus: InProcessBus) -> None:
        self.now = START
        self.bus = bus
        self.peer_ticks: list[int] = []
        self.perf_counter, self.process_time = time.perf_counter, time.process_time
        self.thread_time = time.thread_time

    def time(self) -> float:
        return self.now

    def sleep(self, seconds: float) -> None:
        # the peer's tick k (its sample time k·dt) lands during our wait for tick k + 1
        k = round((self.now - START) / DT)
        if k >= 1:
            for r in (3, 4):
                self.bus.publish(ErrorMessage(r, k, (0.01 * r, 0.0), k * DT))
                if k == 1:
                    self.bus.publish(StatusMessage(r, k, 0.0, 1, k * DT))
            self.peer_ticks.append(k)
        self.now += seconds


@pytest.fixture
def split() -> tuple[Any, InProcessBus, FakeTime]:
    cfg = parse_lab_config(DEMO_CONFIG.read_text()).controller
    bus = InProcessBus([1, 2, 3, 4], silence_after=None)
    return cfg, bus, FakeTime(bus)


def test_a_peer_message_that_lands_during_the_wait_is_read_one_period_old(
        split: tuple[Any, InProcessBus, FakeTime], monkeypatch: pytest.MonkeyPatch) -> None:
    cfg, bus, fake = split
    monkeypatch.setattr(group, "time", fake)
    res = run_group(cfg, [1, 2, 3, 4], [1, 2], bus, duration=0.3, dt=DT, clock="wall", wall_start=START)
    assert res.ticks == 30  # (overruns: real CPU time, not asserted here)
    assert len(fake.peer_ticks) >= 28  # the peer published every tick
    # robot 1 reads 2 (this process) and 4 (the peer), robot 2 reads 1 and 3 (the peer): every
    # age one period, the peer's as the local neighbour's
    assert len(res.neighbour_age_ms) >= 4 * 28
    assert min(res.neighbour_age_ms) == pytest.approx(10.0)
    assert max(res.neighbour_age_ms) == pytest.approx(10.0)
    # what robot 2 last read of robot 3 is the peer's newest message, not the one before it
    assert bus.errors(2)[3].tick == fake.peer_ticks[-1]
    assert res.stages["tick_late_ms"] and max(res.stages["tick_late_ms"]) == pytest.approx(0.0, abs=1e-6)


def test_the_tick_s_own_deliver_does_nothing_in_wall_clock(
        split: tuple[Any, InProcessBus, FakeTime], monkeypatch: pytest.MonkeyPatch) -> None:
    cfg, bus, fake = split
    monkeypatch.setattr(group, "time", fake)
    res = run_group(cfg, [1, 2, 3, 4], [1, 2], bus, duration=0.1, dt=DT, clock="wall", wall_start=START)
    assert bus.deliveries == res.ticks  # one per tick, at its start (the controller's own: none)
    assert bus.deliver.__func__ is InProcessBus.deliver  # type: ignore[attr-defined]  # restored after the run
