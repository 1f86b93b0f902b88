"""Telemetry and POSE into measurements: unwrapping, dead reckoning, pose priority."""

import math

import pytest

import protocol
from host.config import OdometryConfig
from host.runtime.odometry import OdometryTracker
from host.team.controller import Measurement

R, L, TPR = 0.033, 0.07, 1440


def newest(got: Measurement | tuple[Measurement, ...] | None) -> Measurement | None:
    """take() gives one Measurement, or several (oldest first) when more TELEMETRY came."""
    return got[-1] if isinstance(got, tuple) else got


def _telemetry(seq: int, t_ms: int, enc_r: int, enc_l: int, gyro_z: int = 0,
               cmd: int = 0) -> protocol.Telemetry:
    wrap = lambda v: (v + 32768) % 65536 - 32768  # noqa: E731
    return protocol.Telemetry(robot=1, seq=seq % 256, timestamp_ms=t_ms % 65536, last_command_seq=cmd,
                              accel_x=0, accel_y=0, accel_z=16384, gyro_x=0, gyro_y=0, gyro_z=gyro_z,
                              encoder_left=wrap(enc_l), encoder_right=wrap(enc_r), battery=140, status=0)


def test_straight_line_through_counter_and_clock_wraps() -> None:
    odo = OdometryTracker([1], OdometryConfig(ticks_per_rev=TPR), R, L)
    ticks_per_step = 23  # 23 ticks / 10 ms
    start = 32768 * 2 - 100  # close to the int16 wrap; the clock close to its u16 wrap
    for k in range(400):
        count = start + ticks_per_step * k
        odo.on_telemetry(_telemetry(k, 65000 + 10 * k, count, count), host_time=0.012 + 0.01 * k)
    m = newest(odo.take()[1])
    assert m is not None
    dist = 399 * ticks_per_step * 2 * math.pi / TPR * R
    assert m.x == pytest.approx(dist, rel=1e-9) and m.y == pytest.approx(0.0, abs=1e-12)
    assert m.omega_r == pytest.approx(ticks_per_step * 2 * math.pi / TPR / 0.01)
    assert m.stamp == pytest.approx(0.012 + 3.99, abs=1e-9)
    assert odo.take() == {1: None}  # consumed


def test_turning_in_place_and_duplicates() -> None:
    odo = OdometryTracker([1], OdometryConfig(ticks_per_rev=TPR), R, L)
    for k in range(101):
        odo.on_telemetry(_telemetry(k, 10 * k, 10 * k, -10 * k), host_time=0.01 * k)
        odo.on_telemetry(_telemetry(k, 10 * k, 10 * k, -10 * k), host_time=0.01 * k)  # radio duplicate
    m = newest(odo.take()[1])
    assert m is not None
    dphi = 100 * 2 * (10 * 2 * math.pi / TPR) * R / (2 * L)
    assert m.phi == pytest.approx(math.atan2(math.sin(dphi), math.cos(dphi)))
    assert math.hypot(m.x, m.y) == pytest.approx(0.0, abs=1e-12)
    assert odo.state[1].duplicates == 101


def test_pose_messages_take_priority_while_fresh() -> None:
    odo = OdometryTracker([1], OdometryConfig(ticks_per_rev=TPR, max_pose_age_s=0.05), R, L)
    odo.on_telemetry(_telemetry(0, 0, 0, 0), host_time=0.0)
    odo.on_pose(protocol.Pose(robot=1, timestamp_ms=10, x=12345, y=-500, heading=7854), host_time=0.01)
    odo.on_telemetry(_telemetry(1, 10, 30, 30), host_time=0.02)
    m = newest(odo.take()[1])
    assert isinstance(m, Measurement) and (m.x, m.y, m.phi) == pytest.approx((1.2345, -0.05, 0.7854))
    assert m.pose_stamp == 0.01 and not m.pose_dead_reckoned  # the pose has its own sample time
    assert m.omega_r > 0 and odo.take()[1] is None  # the telemetry part rides along
    odo.on_telemetry(_telemetry(2, 20, 60, 60), host_time=0.2)  # pose is stale now: dead reckoning
    m2 = newest(odo.take()[1])
    assert isinstance(m2, Measurement) and m2.x > 1.2345 and m2.omega_r > 0 and m2.pose_dead_reckoned


def test_sample_time_is_bounded_by_the_command_it_answers_and_its_receipt() -> None:
    """Robot clock 3.2 s ahead of the host; each sample taken 1 ms after its command was sent and
    received 20 ms after that: stamp = the lower bound (send time), uncertainty = the round trip."""
    odo = OdometryTracker([1], OdometryConfig(ticks_per_rev=TPR), R, L)
    for k in range(50):
        sent = 0.01 * k
        taken = sent + 0.001
        odo.on_telemetry(_telemetry(k, round((taken + 3.2) * 1000), 10 * k, 10 * k, cmd=k),
                         host_time=taken + 0.019, sent_time=sent)
    m = newest(odo.take()[1])
    assert isinstance(m, Measurement)
    assert m.stamp == pytest.approx(0.49, abs=1e-9)  # within [taken - uncertainty, taken]
    assert m.stamp <= 0.491 <= m.stamp + m.stamp_uncertainty
    assert m.stamp_uncertainty == pytest.approx(0.02, abs=1e-9)


def test_without_send_times_the_mapping_is_unbounded() -> None:
    odo = OdometryTracker([1], OdometryConfig(ticks_per_rev=TPR), R, L)
    for k in range(5):
        odo.on_telemetry(_telemetry(k, 10 * k, 10 * k, 10 * k), host_time=0.01 * k + 0.02)
    m = newest(odo.take()[1])
    assert isinstance(m, Measurement) and m.stamp_uncertainty == math.inf


def test_a_drifting_robot_clock_keeps_a_bounded_mapping() -> None:
    """A ceramic resonator 0.5 % fast: over 60 s the robot clock gains 0.3 s; the windowed bounds
    follow it, off by at most the drift over the window (50 samples: 2.5 ms), where bounds over all
    samples would be off by the whole 0.3 s."""
    odo = OdometryTracker([1], OdometryConfig(ticks_per_rev=TPR), R, L, clock_window=50)
    worst = 0.0
    for k in range(6000):
        sent = 0.01 * k
        taken = sent + 0.001
        odo.on_telemetry(_telemetry(k, round(taken * 1005), 10 * k, 10 * k, cmd=k % 65536),
                         host_time=taken + 0.019, sent_time=sent)
        m = odo.take()[1]
        if k > 100 and isinstance(m, Measurement):
            worst = max(worst, abs(taken - m.stamp))
            assert m.stamp_uncertainty <= 0.03
    assert worst <= 0.005


def test_gyro_and_bunched_telemetry() -> None:
    """The gyro's yaw rate rides along (0.00013323124 rad/s per LSB); two TELEMETRY in one tick are
    both kept, oldest first."""
    odo = OdometryTracker([1], OdometryConfig(ticks_per_rev=TPR), R, L)
    odo.on_telemetry(_telemetry(0, 0, 0, 0), host_time=0.0, sent_time=0.0)
    odo.take()
    odo.on_telemetry(_telemetry(1, 10, 5, 5, gyro_z=1000, cmd=1), host_time=0.02, sent_time=0.01)
    odo.on_telemetry(_telemetry(2, 20, 10, 10, gyro_z=-1000, cmd=2), host_time=0.021, sent_time=0.011)
    got = odo.take()[1]
    assert isinstance(got, tuple) and len(got) == 2
    assert got[0].gyro_z == pytest.approx(0.13323124) and got[1].gyro_z == pytest.approx(-0.13323124)
    assert got[0].stamp < got[1].stamp


def test_a_coarse_robot_clock_does_not_corrupt_the_wheel_speeds() -> None:
    """Through the firmware in simavr the robot's millis() moves in ~10 ms steps: between samples
    10 ms apart it reads 10, 0, 20, 10, ... ms.  The wheel speed must follow the commands' spacing
    (one sample per command), not double on a 0 and halve on a 20."""
    odo = OdometryTracker([1], OdometryConfig(ticks_per_rev=TPR), R, L)
    clock = [0, 10, 10, 30, 40, 40, 60, 70, 70, 90, 100, 100, 120]  # ms, as the firmware reported
    speeds = []
    for k, ms in enumerate(clock):
        odo.on_telemetry(_telemetry(k, ms, 10 * k, 10 * k, cmd=k + 1), host_time=0.01 * k + 0.02,
                         sent_time=0.01 * k)
        m = newest(odo.take()[1])
        if m is not None:
            speeds.append(m.omega_r)
            assert m.stamp == pytest.approx(0.01 * k)
    assert len(speeds) == len(clock) - 1  # the 0 ms deltas are new samples, not duplicates
    assert speeds == pytest.approx([10 * 2 * math.pi / TPR / 0.01] * len(speeds))
