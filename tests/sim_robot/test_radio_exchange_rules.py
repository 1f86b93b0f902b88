"""sim_robot/radio.py's exchange, attempt by attempt, with scripted random numbers (issue 20).

The radio model (the module docstring) is deterministic given its uniform numbers: an attempt's
packet gets through when its number is >= p_dir = 1 - sqrt(1 - p), then its ACK on the next
number; a failed attempt waits ARD = (retry_delay + 1) * 250 us (or the ACK time if that is
longer); ``budget_us`` starts no attempt that could not finish.  These tests feed the link a
scripted stream (an ``rng`` whose ``random(n)`` returns chosen numbers), so every timing and
counter of an exchange is pinned, not only their statistics.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

from protocol import DataRate
from sim_robot import radio
from sim_robot.errors import ParameterError
from sim_robot.radio import (
    SETTLE_US,
    TURNAROUND_US,
    BurstParams,
    LinkParams,
    RadioLink,
    UniformStream,
    air_time_us,
)

R2M = int(DataRate.RATE_2MBPS)
BODY, ACK = 12, 32
PKT, ACKT = air_time_us(BODY, R2M), air_time_us(ACK, R2M)
OK, FAIL = 0.99, 0.0  # a number that lets a direction through, and one that loses it (p > 0)


@pytest.fixture(autouse=True)
def _no_warm_cache() -> Iterator[None]:
    """The perfect link's exchanges are memoised per key: start every test without them."""
    radio._CLEAN.clear()
    yield
    radio._CLEAN.clear()


class Scripted:
    """Stands in for a numpy Generator: ``random(n)`` hands out the script, then OK forever."""

    def __init__(self, numbers: list[float]) -> None:
        self.numbers = list(numbers)

    def random(self, n: int) -> np.ndarray:
        out = [self.numbers.pop(0) if self.numbers else OK for _ in range(n)]
        return np.array(out, dtype=float)


def _link(numbers: list[float], **params: object) -> RadioLink:
    return RadioLink(LinkParams(**{"loss": 0.5, "processing_us": 100, **params}),  # type: ignore[arg-type]
                     Scripted(numbers))  # type: ignore[arg-type]


def test_air_time_is_the_packet_bits_at_the_data_rate() -> None:
    # preamble 1 + address 5 + CRC 2 bytes and 9 control bits around the payload
    assert air_time_us(32, R2M) == math.ceil((8 * 8 + 9 + 8 * 32) / 2.0)
    assert air_time_us(0, int(DataRate.RATE_1MBPS)) == 73
    assert air_time_us(1, int(DataRate.RATE_250KBPS)) == math.ceil(81 * 4.0)
    with pytest.raises(ParameterError, match="unknown data rate 7"):
        air_time_us(3, 7)


def test_a_perfect_link_takes_one_attempt_and_counts_it() -> None:
    link = _link([], loss=0.0)
    ex = link.exchange(BODY, ACK, 3, 1, R2M)
    assert ex == (1, True, 100 + SETTLE_US + PKT, True, 100 + SETTLE_US + PKT + TURNAROUND_US + ACKT)
    assert (link.sent, link.acked, link.attempts_total, link.lost, link.retries_total) == (1, 1, 1, 0, 0)
    assert link.exchange(BODY, ACK, 3, 1, R2M) == ex  # the same again (now memoised)
    assert (link.sent, link.acked, link.attempts_total) == (2, 2, 2)
    # another processing time is another exchange
    assert _link([], loss=0.0, processing_us=0).exchange(BODY, ACK, 3, 1, R2M).arrival_us == SETTLE_US + PKT


def test_a_lost_packet_then_a_clean_attempt() -> None:
    link = _link([FAIL, OK, OK])
    ex = link.exchange(BODY, ACK, 3, 5, R2M)  # ARD (5 + 1) * 250 = 1500 us
    failed = SETTLE_US + PKT + 1500
    assert ex.attempts == 2 and ex.delivered and ex.acked
    assert ex.arrival_us == 100 + failed + SETTLE_US + PKT
    assert ex.duration_us == 100 + failed + SETTLE_US + PKT + TURNAROUND_US + ACKT
    assert (link.sent, link.acked, link.attempts_total, link.attempts_failed, link.retries_total,
            link.lost, link.delivered_unacked) == (1, 1, 2, 1, 1, 0, 0)


def test_a_lost_ack_delivers_on_the_first_attempt_and_retries() -> None:
    link = _link([OK, FAIL, OK, OK])
    ex = link.exchange(BODY, ACK, 3, 5, R2M)
    assert ex.attempts == 2 and ex.acked
    assert ex.arrival_us == 100 + SETTLE_US + PKT  # the first copy is the one that counts
    assert ex.duration_us == 100 + (SETTLE_US + PKT + 1500) + SETTLE_US + PKT + TURNAROUND_US + ACKT


def test_every_ack_lost_is_lost_but_delivered() -> None:
    link = _link([OK, FAIL, OK, FAIL, OK, FAIL])
    ex = link.exchange(BODY, ACK, 2, 5, R2M)
    assert ex.attempts == 3 and ex.delivered and not ex.acked
    assert ex.duration_us == 100 + 3 * (SETTLE_US + PKT + 1500)
    assert (link.sent, link.acked, link.lost, link.delivered_unacked, link.attempts_failed,
            link.retries_total) == (1, 0, 1, 1, 3, 2)


def test_every_packet_lost_is_lost_and_not_delivered() -> None:
    link = _link([FAIL, FAIL])
    ex = link.exchange(BODY, ACK, 1, 5, R2M)
    assert (ex.attempts, ex.delivered, ex.acked) == (2, False, False)
    assert (link.lost, link.delivered_unacked) == (1, 0)


def test_no_retries_means_one_attempt() -> None:
    link = _link([FAIL])
    assert link.exchange(BODY, ACK, 0, 5, R2M).attempts == 1


def test_a_short_retry_delay_waits_for_the_ack_time_instead() -> None:
    # ARD (0 + 1) * 250 = 250 us is shorter than the turnaround and a 32-byte ACK (130 + 165 us)
    assert TURNAROUND_US + ACKT > 250
    link = _link([FAIL, OK, OK])
    ex = link.exchange(BODY, ACK, 3, 0, R2M)
    assert ex.arrival_us == 100 + (SETTLE_US + PKT + TURNAROUND_US + ACKT) + SETTLE_US + PKT
    # with an empty ACK payload the ARD is the longer one
    link = _link([FAIL, OK, OK])
    ex = link.exchange(BODY, 0, 3, 0, R2M)
    assert ex.arrival_us == 100 + (SETTLE_US + PKT + 250) + SETTLE_US + PKT


def test_the_budget_starts_no_attempt_that_could_not_finish() -> None:
    full = SETTLE_US + PKT + 1500  # an attempt's worst case at ARD 1500 us
    for budget, attempts in ((100 + 2 * full, 2), (100 + 2 * full - 1, 1), (100 + 3 * full, 3), (0, 1)):
        link = _link([FAIL] * 8)
        ex = link.exchange(BODY, ACK, 5, 5, R2M, budget_us=budget)
        assert ex.attempts == attempts, budget  # the first attempt always starts
        assert link.lost == 1 and link.attempts_total == attempts
    assert _link([FAIL] * 8).exchange(BODY, ACK, 5, 5, R2M).attempts == 6  # no budget: every retry


def test_the_loss_splits_evenly_over_the_two_directions() -> None:
    p = 0.36
    p_dir = 1.0 - math.sqrt(1.0 - p)  # 0.2
    just_under, just_over = p_dir - 1e-9, p_dir + 1e-9
    ex = _link([just_under, OK, OK], loss=p).exchange(BODY, ACK, 3, 5, R2M)
    assert ex.attempts == 2  # under p_dir: the packet is lost
    ex = _link([just_over, just_over], loss=p).exchange(BODY, ACK, 3, 5, R2M)
    assert ex.attempts == 1 and ex.acked  # at or over: through, both ways
    ex = _link([just_over, just_under, OK, OK], loss=p).exchange(BODY, ACK, 3, 5, R2M)
    assert ex.attempts == 2 and ex.arrival_us == 100 + SETTLE_US + PKT  # the ACK was lost


def test_a_burst_uses_its_own_loss() -> None:
    burst = BurstParams(fraction=0.5, mean_ms=20.0, loss=1.0)
    link = _link([FAIL] * 4, loss=0.0, burst=burst)
    link.bad = True
    ex = link.exchange(BODY, ACK, 3, 5, R2M)
    assert not ex.delivered and ex.attempts == 4  # burst.loss 1: every attempt fails, whatever the number
    link.bad = False
    assert link.exchange(BODY, ACK, 3, 5, R2M).attempts == 1  # good state, loss 0: the perfect link
    assert link.signal_ok == 1
    link.bad = True
    assert link.signal_ok == 0


def test_the_channel_enters_and_leaves_bursts_with_the_documented_rates() -> None:
    burst = BurstParams(fraction=0.2, mean_ms=20.0)
    dt_us = 10_000
    leave = 1.0 - math.exp(-dt_us / (1000.0 * 20.0))
    enter = 1.0 - math.exp(-dt_us / (1000.0 * 20.0 * 0.8 / 0.2))
    # good -> bad with probability enter (a number under it), bad -> good with probability leave
    link = _link([enter - 1e-9, leave + 1e-9, leave - 1e-9, enter + 1e-9], loss=0.0, burst=burst)
    link.advance_channel(dt_us)
    assert link.bad  # under enter: into a burst
    link.advance_channel(dt_us)
    assert link.bad  # over leave: it stays
    link.advance_channel(dt_us)
    assert not link.bad  # under leave: out
    link.advance_channel(dt_us)
    assert not link.bad  # over enter: stays good
    # no burst model, or a zero fraction: always good, no number drawn
    for params in ({"burst": None}, {"burst": BurstParams(fraction=0.0, mean_ms=5.0)}):
        quiet = _link([FAIL], loss=0.0, **params)
        quiet.bad = True
        quiet.advance_channel(dt_us)
        assert not quiet.bad


def test_the_mean_attempt_loss() -> None:
    assert LinkParams(loss=0.1).mean_attempt_loss == 0.1
    b = BurstParams(fraction=0.25, mean_ms=10.0, loss=0.8)
    assert LinkParams(loss=0.1, burst=b).mean_attempt_loss == pytest.approx(0.75 * 0.1 + 0.25 * 0.8)


def test_setting_params_mid_run_reaches_the_channel_model() -> None:
    link = RadioLink(LinkParams(), np.random.default_rng(1))
    assert link.exchange(BODY, ACK, 3, 1, R2M).attempts == 1
    link.params = LinkParams(loss=1.0)
    assert link.params.loss == 1.0
    ex = link.exchange(BODY, ACK, 3, 1, R2M)
    assert not ex.delivered and ex.attempts == 4
    link.params = LinkParams(loss=0.0, burst=BurstParams(fraction=0.5, mean_ms=10.0, loss=1.0))
    link.bad = True
    assert not link.exchange(BODY, ACK, 3, 1, R2M).delivered


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"loss": 1.5}, r"link\.loss must be a probability in \[0, 1\]"),
    ({"loss": -0.1}, r"link\.loss must be a probability"),
    ({"retries": 16}, r"link\.retries must be an integer in 0\.\.15"),
    ({"retries": -1}, r"link\.retries"),
    ({"retries": 2.0}, r"link\.retries"),
    ({"retry_delay": 16}, r"link\.retry_delay must be an integer in 0\.\.15"),
    ({"retry_delay": -1}, r"link\.retry_delay"),
    ({"data_rate": 9}, r"link\.data_rate must be one of"),
    ({"processing_us": -1}, r"link\.processing_us must be an integer >= 0"),
    ({"processing_us": 1.5}, r"link\.processing_us"),
])
def test_bad_link_parameters_are_named(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        LinkParams(**kwargs)  # type: ignore[arg-type]


def test_the_extremes_of_the_link_parameters_are_accepted() -> None:
    p = LinkParams(loss=1.0, retries=15, retry_delay=15, processing_us=0)
    assert (p.loss, p.retries, p.retry_delay, p.processing_us) == (1.0, 15, 15, 0)
    assert LinkParams(loss=0.0, retries=0, retry_delay=0).retries == 0


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"fraction": 1.0, "mean_ms": 5.0}, r"link\.burst\.fraction must lie in \[0, 1\)"),
    ({"fraction": -0.1, "mean_ms": 5.0}, r"link\.burst\.fraction"),
    ({"fraction": 0.1, "mean_ms": 0.0}, r"link\.burst\.mean_ms must be > 0"),
    ({"fraction": 0.1, "mean_ms": 5.0, "loss": 1.1}, r"link\.burst\.loss must be a probability"),
])
def test_bad_burst_parameters_are_named(kwargs: dict[str, float], match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        BurstParams(**kwargs)


def test_the_uniform_stream_is_the_generators_numbers_in_order() -> None:
    direct = np.random.default_rng(5).random(600).tolist()
    stream = UniformStream(np.random.default_rng(5), block=7)
    assert [stream.next() for _ in range(600)] == direct


def test_a_burst_shorter_than_a_millisecond_is_accepted() -> None:
    assert BurstParams(fraction=0.1, mean_ms=0.5).mean_ms == 0.5
