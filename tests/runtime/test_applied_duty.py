"""AppliedDuty: which duty a robot applied, from TELEMETRY.last_command_seq and its status bits."""

from __future__ import annotations

import protocol
from host.runtime.input_gate import AppliedDuty


def _sent(a: AppliedDuty, seqs: range) -> None:
    for s in seqs:
        a.sent(1, s & 0xFFFF, (s / 1000.0, -s / 1000.0))


def test_the_named_command_and_nothing_for_stale_repeated_or_unknown() -> None:
    a = AppliedDuty([1])
    _sent(a, range(1, 10))
    assert a.on_telemetry(1, 3, 0) is None  # the first sample: no reference yet
    assert a.on_telemetry(1, 4, 0) == (0.003, -0.003)  # it applied 3 until 4 arrived
    assert a.on_telemetry(1, 8, 0) == (0.004, -0.004)  # 5..7 lost: it held 4
    assert a.on_telemetry(1, 8, 0) is None  # the same command again: nothing new
    assert a.on_telemetry(1, 6, 0) is None  # an older one (reordered)
    assert a.on_telemetry(1, 9, 0) == (0.008, -0.008)
    assert a.on_telemetry(2, 9, 0) is None  # not a robot of this mission


def test_failsafe_expiry_and_estop_mean_the_motors_were_off() -> None:
    for bit in (protocol.TelemetryStatus.FAILSAFE, protocol.TelemetryStatus.COMMAND_EXPIRED,
                protocol.TelemetryStatus.ESTOP_LATCHED):
        a = AppliedDuty([1])
        _sent(a, range(1, 5))
        a.on_telemetry(1, 1, 0)
        assert a.on_telemetry(1, 3, int(bit)) == (0.0, 0.0)


def test_seq_wraps_and_old_duties_are_forgotten() -> None:
    a = AppliedDuty([1])
    _sent(a, range(0xFFF0, 0x10010))
    a.on_telemetry(1, 0xFFFE, 0)
    assert a.on_telemetry(1, 0x0002, 0) == (0xFFFE / 1000.0, -0xFFFE / 1000.0)  # across the wrap
    _sent(a, range(0x10010, 0x10400))
    assert a.on_telemetry(1, 0x0003, 0) is None  # 2 was sent too long ago: no longer remembered
