"""The fixed-rate loop on simulated time: grid kept, overruns counted, slow ticks reported."""

import pytest

from host.runtime.clock import SimClock
from host.runtime.loop import FixedRateLoop


def test_ticks_land_on_the_grid_without_drift() -> None:
    clock = SimClock(start=5.0)
    seen: list[float] = []
    loop = FixedRateLoop(clock, 0.01)

    def tick(k: int, t: float) -> bool:
        seen.append(clock.now())
        clock.spend(0.003)  # 3 ms of compute every tick
        return True

    stats = loop.run(tick, max_ticks=1000)
    assert stats.ticks == 1000 and stats.overruns == 0 and stats.skipped_slots == 0
    assert seen[-1] == pytest.approx(5.0 + 999 * 0.01, abs=1e-9)  # no accumulated drift
    assert max(stats.jitter) == pytest.approx(0.0, abs=1e-9)
    assert stats.summary()["tick_compute_p50_ms"] == pytest.approx(3.0)


def test_a_slow_tick_is_counted_and_reported_never_silently_skipped() -> None:
    clock = SimClock()
    slow: list[tuple[int, int]] = []
    loop = FixedRateLoop(clock, 0.01, on_slow_tick=lambda s: slow.append((s.k, s.missed)))
    starts: list[float] = []

    def tick(k: int, t: float) -> bool:
        starts.append(round(clock.now(), 9))
        clock.spend(0.035 if k == 3 else 0.001)
        return True

    stats = loop.run(tick, max_ticks=8)
    assert stats.overruns == 1
    # tick 3 ran from 0.030 to 0.065: the 0.04 and 0.05 deadlines are gone (reported), the
    # 0.06 one runs at once, 5 ms late, and then the loop is back on its grid
    assert slow == [(3, 2)]
    assert stats.skipped_slots == 2
    assert stats.slow_ticks[0].describe() == "tick 3 took 35.0 ms; 2 deadline(s) passed without a tick"
    assert starts[:5] == [0.0, 0.01, 0.02, 0.03, 0.065]
    assert starts[5] == 0.07
    assert stats.jitter[4] == pytest.approx(0.005)


def test_the_tick_can_end_the_loop_and_stop_is_honoured() -> None:
    clock = SimClock()
    loop = FixedRateLoop(clock, 0.01)
    assert loop.run(lambda k, t: k < 4).ticks == 5
    loop2 = FixedRateLoop(clock, 0.01)

    def tick(k: int, t: float) -> bool:
        if k == 2:
            loop2.stop()
        return True

    assert loop2.run(tick).ticks == 3


def test_advance_hooks_see_every_step_of_simulated_time() -> None:
    clock = SimClock()
    steps: list[float] = []
    clock.advance_hooks.append(steps.append)
    FixedRateLoop(clock, 0.01).run(lambda k, t: True, max_ticks=4)
    assert steps == pytest.approx([0.01, 0.02, 0.03])
    with pytest.raises(ValueError):
        FixedRateLoop(clock, 0.0)


def test_an_overrun_is_reported_with_what_the_os_did_meanwhile() -> None:
    from host.runtime.thread_usage import ThreadUsage

    clock = SimClock()
    samples = iter(range(1000))

    def usage() -> ThreadUsage:  # a fake probe: one more page fault and 1 ms of CPU per sample
        n = next(samples)
        return ThreadUsage(cpu_s=n * 1e-3, wait_s=0.0, minor_faults=n)

    reported: list[object] = []
    loop = FixedRateLoop(clock, 0.01, on_slow_tick=reported.append, usage=usage)

    def tick(k: int, t: float) -> bool:
        clock.spend(0.012 if k == 2 else 0.001)  # 12 ms: an overrun that skips no deadline
        return True

    stats = loop.run(tick, max_ticks=5)
    assert stats.overruns == 1 and stats.skipped_slots == 0
    assert reported == stats.slow_ticks
    (slow,) = stats.slow_ticks
    assert (slow.k, slow.missed) == (2, 0)
    assert slow.duration_s == pytest.approx(0.012)
    assert slow.usage == ThreadUsage(cpu_s=pytest.approx(1e-3), minor_faults=1)
    assert "(CPU 1.0 ms, waited 0.0 ms for the CPU, 0 preemptions, 1 page faults; 11.0 ms neither " \
        "running nor waiting: stolen by the machine (VM host))" in slow.describe()
