"""host/runtime/input_gate.py: counters that add up and AppliedDuty's sequence rules (issue 20).

Survivors of the full mutation run of the module: every counter of InputGate and AppliedDuty must
count each event (``+= 1``, not ``= 1``); a robot without a measurement must not stop the tick's
loop over the others; AppliedDuty's half-range boundary (0x8000 commands ahead is "older"), the
sample counter kept across a repeated command, the first counted sample after uncounted ones, and
a report whose commands the host no longer remembers.
"""

from __future__ import annotations

from test_input_gate import ROBOTS, _Controller, _tick  # the stand-in controller of the gate's rules

from host.runtime.input_gate import REINIT_AFTER_GAP_TICKS, AppliedDuty, InputGate


def test_every_withheld_measurement_is_counted() -> None:
    gate, ctl = InputGate(ROBOTS), _Controller(ROBOTS)
    for _ in range(3):
        _tick(gate, ctl, {1: False, 2: True})
    assert gate.gated == {1: 3, 2: 0}
    assert gate.restarted_now == [] and InputGate(ROBOTS).restarted_now == []


def test_every_restart_is_counted() -> None:
    gate, ctl = InputGate(ROBOTS), _Controller(ROBOTS)
    for _ in range(2):
        for _ in range(REINIT_AFTER_GAP_TICKS):
            _tick(gate, ctl, {1: False, 2: True})
        _tick(gate, ctl, {1: True, 2: True})
    assert gate.reinitialised == {1: 2, 2: 0} and ctl.restarts == [1, 1]


def test_a_robot_without_a_measurement_does_not_stop_the_others() -> None:
    gate, ctl = InputGate(ROBOTS), _Controller(ROBOTS)
    _tick(gate, ctl, {1: False, 2: False})
    assert gate.input_gap == {1: 1, 2: 1}
    # both inputs known again; robot 1 has no measurement this tick, robot 2 has one
    _tick(gate, ctl, {1: True, 2: True}, meas={1: None, 2: object()})
    assert gate.input_gap == {1: 1, 2: 0}


def _duty() -> AppliedDuty:
    d = AppliedDuty([1])
    for seq in range(0, 6):
        d.sent(1, seq, (0.1 * seq, -0.1 * seq), t=float(seq))
    return d


def test_half_the_sequence_range_ahead_is_an_older_command() -> None:
    d = _duty()
    d.sent(1, 0x8000, (0.9, 0.9), t=9.0)
    assert d.on_telemetry(1, 0, 0) is None  # the first sample
    assert d.on_telemetry(1, 0x8000, 0) is None  # 0x8000 ahead: treated as older, ignored
    # so the next report still continues from seq 0
    assert d.on_telemetry(1, 1, 0) == ((0.0, -0.0), (0.0, 1.0))


def test_a_repeated_command_keeps_the_newer_sample_counter() -> None:
    d = _duty()
    assert d.on_telemetry(1, 1, 0, telemetry_seq=10) is None  # first
    assert d.on_telemetry(1, 1, 0, telemetry_seq=11) is None  # the same command, a new sample
    # 2 samples and 2 commands later: every command arrived; the robot applied seq 2 last
    assert d.on_telemetry(1, 3, 0, telemetry_seq=13) == ((0.2, -0.2), (2.0, 3.0))
    assert d.ambiguous == {1: 0}


def test_the_first_counted_sample_after_uncounted_ones_is_one_gap() -> None:
    d = _duty()
    assert d.on_telemetry(1, 1, 0) is None
    assert d.on_telemetry(1, 2, 0, telemetry_seq=7) == ((0.1, -0.1), (1.0, 2.0))


def test_every_ambiguous_gap_is_counted() -> None:
    d = _duty()
    d.on_telemetry(1, 0, 0, telemetry_seq=0)
    assert d.on_telemetry(1, 3, 0, telemetry_seq=2) is None  # 2 samples for 3 commands: ambiguous
    assert d.on_telemetry(1, 5, 0, telemetry_seq=5) is None  # 3 samples for 2 commands: ambiguous
    assert d.ambiguous == {1: 2}


def test_a_report_whose_commands_are_forgotten_is_unknown() -> None:
    d = AppliedDuty([1])
    d.sent(1, 2, (0.5, 0.5), t=2.0)
    d.on_telemetry(1, 1, 0)
    assert d.on_telemetry(1, 2, 0) is None  # seq 1 (what it held) was never sent by this host
    d = AppliedDuty([1])
    d.sent(1, 1, (0.5, 0.5), t=1.0)
    d.on_telemetry(1, 1, 0)
    assert d.on_telemetry(1, 2, 0) is None  # seq 2 (the one it names) is unknown


def test_a_send_without_a_time_is_at_host_time_zero() -> None:
    d = AppliedDuty([1])
    d.sent(1, 1, (0.3, 0.3))
    d.sent(1, 2, (0.4, 0.4))
    d.on_telemetry(1, 1, 0)
    assert d.on_telemetry(1, 2, 0) == ((0.3, 0.3), (0.0, 0.0))
