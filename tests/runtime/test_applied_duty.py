"""AppliedDuty: which duty a robot applied, and since when, from TELEMETRY.last_command_seq, its sample
counter and its status bits."""

from __future__ import annotations

import pytest

import protocol
from host.runtime.input_gate import AppliedDuty


def _sent(a: AppliedDuty, seqs: range) -> None:
    """Seq s sent at host time s / 100 with duty (s / 1000, −s / 1000)."""
    for s in seqs:
        a.sent(1, s & 0xFFFF, (s / 1000.0, -s / 1000.0), s / 100.0)


def _duty(s: int) -> tuple[float, float]:
    return (s / 1000.0, -s / 1000.0)


def test_the_named_command_and_nothing_for_stale_repeated_or_unknown() -> None:
    a = AppliedDuty([1])
    _sent(a, range(1, 10))
    assert a.on_telemetry(1, 3, 0, 10) is None  # the first sample: no reference yet
    assert a.on_telemetry(1, 4, 0, 11) == (_duty(3), (0.03, 0.04))  # it applied 3 until 4 arrived
    # 5..7 lost on the way out (the sample counter moved by one): it held 4 from 4's arrival
    assert a.on_telemetry(1, 8, 0, 12) == (_duty(4), (0.04, 0.08))
    assert a.on_telemetry(1, 8, 0, 12) is None  # the same command again: nothing new
    assert a.on_telemetry(1, 6, 0, 9) is None  # an older one (reordered)
    assert a.on_telemetry(1, 9, 0, 13) == (_duty(8), (0.08, 0.09))
    assert a.on_telemetry(2, 9, 0, 13) is None  # not a robot of this mission


def test_samples_lost_on_the_way_back_mean_every_command_arrived() -> None:
    a = AppliedDuty([1])
    _sent(a, range(1, 20))
    a.on_telemetry(1, 3, 0, 100)
    # 4 and 5 reached the robot (its counter moved by 3 for 3 commands), their ACKs were lost: over
    # the last interval it applied 5, from 5's arrival; before that what was sent (no report needed)
    assert a.on_telemetry(1, 6, 0, 103) == (_duty(5), (0.05, 0.06))
    # 3 commands apart but 2 samples: one of 7, 8 arrived, which is unknown: no report
    assert a.on_telemetry(1, 9, 0, 105) is None
    assert a.ambiguous[1] == 1
    assert a.on_telemetry(1, 10, 0, 106) == (_duty(9), (0.09, 0.10))  # and it recovers at once


def test_a_held_command_expires_and_the_span_says_when() -> None:
    a = AppliedDuty([1], expiry_s=0.1)
    _sent(a, range(1, 40))
    a.on_telemetry(1, 5, 0, 0)
    # a burst: 6..29 lost on the way out; the robot held 5 for 100 ms (expiry), then stopped
    got = a.on_telemetry(1, 30, 0, 1)
    assert got is not None and got[0] == _duty(5) and got[1] == pytest.approx((0.05, 0.15))


def test_the_counter_wraps_and_without_it_every_gap_is_a_held_command() -> None:
    a = AppliedDuty([1])
    _sent(a, range(1, 20))
    a.on_telemetry(1, 3, 0, 255)
    assert a.on_telemetry(1, 5, 0, 1) == (_duty(4), (0.04, 0.05))  # 255 -> 1: two samples, two commands
    b = AppliedDuty([1])
    _sent(b, range(1, 20))
    b.on_telemetry(1, 3, 0)
    assert b.on_telemetry(1, 6, 0) == (_duty(3), (0.03, 0.06))  # no counter: held 3


def test_failsafe_expiry_and_estop_mean_the_motors_were_off() -> None:
    for bit in (protocol.TelemetryStatus.FAILSAFE, protocol.TelemetryStatus.COMMAND_EXPIRED,
                protocol.TelemetryStatus.ESTOP_LATCHED):
        a = AppliedDuty([1])
        _sent(a, range(1, 5))
        a.on_telemetry(1, 1, 0, 0)
        assert a.on_telemetry(1, 3, int(bit), 1) == ((0.0, 0.0), None)


def test_seq_wraps_and_old_duties_are_forgotten() -> None:
    a = AppliedDuty([1])
    _sent(a, range(0xFFF0, 0x10010))
    a.on_telemetry(1, 0xFFFE, 0, 7)
    got = a.on_telemetry(1, 0x0002, 0, 8)  # across the wrap
    assert got is not None and got[0] == _duty(0xFFFE)
    _sent(a, range(0x10010, 0x10400))
    assert a.on_telemetry(1, 0x0003, 0, 9) is None  # 2 was sent too long ago: no longer remembered
