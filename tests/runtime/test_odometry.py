"""Telemetry and POSE into measurements: unwrapping, dead reckoning, pose priority."""

import math

import pytest

import protocol
from host.config import OdometryConfig
from host.runtime.odometry import OdometryTracker

R, L, TPR = 0.033, 0.07, 1440


def _telemetry(seq: int, t_ms: int, enc_r: int, enc_l: int, gyro_z: int = 0) -> protocol.Telemetry:
    wrap = lambda v: (v + 32768) % 65536 - 32768  # noqa: E731
    return protocol.Telemetry(robot=1, seq=seq % 256, timestamp_ms=t_ms % 65536, last_command_seq=0,
                              accel_x=0, accel_y=0, accel_z=16384, gyro_x=0, gyro_y=0, gyro_z=gyro_z,
                              encoder_left=wrap(enc_l), encoder_right=wrap(enc_r), battery=140, status=0)


def test_straight_line_through_counter_and_clock_wraps() -> None:
    odo = OdometryTracker([1], OdometryConfig(ticks_per_rev=TPR), R, L)
    ticks_per_step = 23  # 23 ticks / 10 ms
    start = 32768 * 2 - 100  # close to the int16 wrap; the clock close to its u16 wrap
    for k in range(400):
        count = start + ticks_per_step * k
        odo.on_telemetry(_telemetry(k, 65000 + 10 * k, count, count), host_time=0.012 + 0.01 * k)
    m = odo.take()[1]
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
    m = odo.take()[1]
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
    m = odo.take()[1]
    assert m is not None and (m.x, m.y, m.phi) == pytest.approx((1.2345, -0.05, 0.7854))
    assert m.stamp == 0.01 and odo.take()[1] is None  # telemetry only refreshed the speeds
    odo.on_telemetry(_telemetry(2, 20, 60, 60), host_time=0.2)  # pose is stale now: dead reckoning
    m2 = odo.take()[1]
    assert m2 is not None and m2.x > 1.2345 and m2.omega_r > 0
