"""sim_robot.radio: loss statistics, bursts, retries, latency."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_robot.errors import ParameterError
from sim_robot.radio import SETTLE_US, TURNAROUND_US, BurstParams, LinkParams, RadioLink, air_time_us

TICK_US = 10_000


def run(params: LinkParams, n: int, retries: int, seed: int = 11) -> tuple[RadioLink, list[bool]]:
    link = RadioLink(params, np.random.default_rng(seed))
    bad: list[bool] = []
    for _ in range(n):
        link.advance_channel(TICK_US)
        bad.append(link.bad)
        link.exchange(11, 24, retries, 1, 1)
    return link, bad


def within(measured: float, p: float, n: int, sigmas: float = 4.0) -> bool:
    return abs(measured - p) <= sigmas * math.sqrt(p * (1 - p) / n)


def test_random_loss_rate_without_retries_matches_the_configuration() -> None:
    n = 20_000
    link, _ = run(LinkParams(loss=0.2), n, retries=0)
    assert link.sent == n
    assert link.acked + link.lost == n
    assert within(link.lost / n, 0.2, n)


def test_retries_hide_random_loss() -> None:
    n = 20_000
    link, _ = run(LinkParams(loss=0.2), n, retries=3)
    assert within(link.lost / n, 0.2**4, n)
    assert within(link.attempts_failed / link.attempts_total, 0.2, link.attempts_total)
    assert link.retries_total == link.attempts_total - n


def test_burst_loss_statistics() -> None:
    n = 40_000  # 400 s of ticks
    params = LinkParams(loss=0.0, burst=BurstParams(fraction=0.2, mean_ms=50.0, loss=1.0))
    link, bad = run(params, n, retries=3)
    frac = sum(bad) / n
    assert frac == pytest.approx(0.2, abs=0.02)  # bursts are correlated: a looser bound than iid
    runs = [len(r) for r in "".join("1" if b else "0" for b in bad).split("0") if r]
    mean_ms = np.mean(runs) * TICK_US / 1000
    assert mean_ms == pytest.approx(1000 * TICK_US / 1e6 / (1 - math.exp(-TICK_US / 50_000)), rel=0.1)
    # inside a burst every attempt fails, so retries cannot help: lost ~ fraction of bad ticks
    assert link.lost / n == pytest.approx(frac, abs=0.005)
    assert params.mean_attempt_loss == pytest.approx(0.2)


def test_loss_is_reproducible_for_a_seed_and_differs_across_seeds() -> None:
    a, _ = run(LinkParams(loss=0.3), 500, retries=1, seed=5)
    b, _ = run(LinkParams(loss=0.3), 500, retries=1, seed=5)
    c, _ = run(LinkParams(loss=0.3), 500, retries=1, seed=6)
    assert (a.lost, a.retries_total) == (b.lost, b.retries_total)
    assert (a.lost, a.retries_total) != (c.lost, c.retries_total)


def test_latency_of_a_clean_exchange() -> None:
    link = RadioLink(LinkParams(processing_us=100), np.random.default_rng(0))
    ex = link.exchange(11, 24, 3, 1, 1)
    assert ex.attempts == 1 and ex.acked and ex.delivered
    assert ex.arrival_us == 100 + SETTLE_US + air_time_us(11, 1)
    assert ex.duration_us == 100 + SETTLE_US + air_time_us(11, 1) + TURNAROUND_US + air_time_us(24, 1)
    assert air_time_us(32, 2) == pytest.approx(8 * air_time_us(32, 1), abs=8)  # 250 kbps vs 2 Mbps
    assert air_time_us(32, 1) == math.ceil((8 * (1 + 5 + 2) + 9 + 8 * 32) / 2)  # bits at 2 bit/us


def test_a_total_outage_uses_every_retry() -> None:
    link = RadioLink(LinkParams(loss=1.0), np.random.default_rng(0))
    ex = link.exchange(11, 24, 5, 3, 1)
    assert (ex.attempts, ex.acked, ex.delivered) == (6, False, False)
    assert link.lost == 1 and link.retries_total == 5
    assert ex.duration_us == 100 + 6 * (SETTLE_US + air_time_us(11, 1) + 4 * 250)


def test_a_lost_ack_still_delivers_the_body() -> None:
    # loss applies to each direction: some exchanges reach the robot though the gateway sees them lost
    link, _ = run(LinkParams(loss=0.5), 5000, retries=0)
    assert link.delivered_unacked > 0
    assert within(link.delivered_unacked / 5000, (1 - math.sqrt(0.5)) * math.sqrt(0.5), 5000)


@pytest.mark.parametrize(
    "kwargs", [{"loss": 1.2}, {"retries": 16}, {"retry_delay": -1}, {"data_rate": 7}, {"processing_us": -5}]
)
def test_bad_link_parameters(kwargs: dict) -> None:
    with pytest.raises(ParameterError):
        LinkParams(**kwargs)
    with pytest.raises(ParameterError):
        BurstParams(fraction=1.0, mean_ms=10)
