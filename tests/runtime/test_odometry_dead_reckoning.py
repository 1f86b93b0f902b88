"""host/runtime/odometry.py dead reckoning on an arc, with and without the gyro (issue 20).

The full mutation run of the module left the pose integration itself unpinned (the midpoint
heading, the signs of the x/y steps, the gyro blend, a calibrated wheel's scale, the battery
scale, what the Measurement carries): the older tests drive straight lines or only look at the
clock.  Here a robot drives a circular arc in 10 ms samples; the tracked pose must follow the
arc's geometry (the midpoint rule is exact to O(dphi^2) per step: micrometres here).
"""

from __future__ import annotations

import math

import pytest

from host.config import OdometryConfig
from host.runtime.odometry import OdometryTracker
from tests.runtime.test_odometry import TPR, L, R, _telemetry, newest

GYRO_LSB = 0.00013323124  # rad/s per LSB (protocol/definition.yaml TELEMETRY.gyro_z)


def _arc(odo: OdometryTracker, n: int, per_r: int, per_l: int, gyro: int = 0,
         start: tuple[int, int] = (0, 0)) -> None:
    for k in range(n + 1):
        t = 0.01 * k
        msg = _telemetry(k, 10 * k, start[0] + per_r * k, start[1] + per_l * k, gyro_z=gyro)
        odo.on_telemetry(msg, host_time=t + 0.002, sent_time=t, applied_duty=(0.5, 0.25),
                         applied_span=(t, t + 0.01))


def _expected_arc(n: int, a_r: float, a_l: float, phi0: float = 0.0) -> tuple[float, float, float]:
    ds, dphi = R * (a_r + a_l) / 2.0, R * (a_r - a_l) / (2.0 * L)
    radius = ds / dphi
    phi = phi0 + n * dphi
    return radius * (math.sin(phi) - math.sin(phi0)), -radius * (math.cos(phi) - math.cos(phi0)), phi


def test_an_arc_is_tracked_by_the_midpoint_rule() -> None:
    odo = OdometryTracker([1], OdometryConfig(ticks_per_rev=TPR, use_pose=False), R, L)
    _arc(odo, 100, 12, 4)  # right wheel faster: a left turn
    m = newest(odo.take()[1])
    assert m is not None
    rad = 2 * math.pi / TPR
    x, y, phi = _expected_arc(100, 12 * rad, 4 * rad)
    assert m.x == pytest.approx(x, abs=1e-5) and m.y == pytest.approx(y, abs=1e-5)
    assert m.phi == pytest.approx(phi, abs=1e-9) and m.y > 0.0
    assert m.pose_dead_reckoned
    assert m.omega_r == pytest.approx(12 * rad / 0.01) and m.omega_l == pytest.approx(4 * rad / 0.01)
    assert m.battery_voltage == pytest.approx(140 * 0.05)
    assert m.applied_duty == (0.5, 0.25) and m.applied_span == pytest.approx((1.0, 1.01))


def test_an_arc_from_another_initial_heading() -> None:
    odo = OdometryTracker([1], OdometryConfig(ticks_per_rev=TPR, use_pose=False), R, L,
                          initial_poses={1: (1.0, -2.0, 2.0), 9: (5.0, 5.0, 5.0)})  # 9 is not ours
    _arc(odo, 50, 4, 12)  # a right turn
    m = newest(odo.take()[1])
    assert m is not None
    rad = 2 * math.pi / TPR
    x, y, phi = _expected_arc(50, 4 * rad, 12 * rad, phi0=2.0)
    assert m.x == pytest.approx(1.0 + x, abs=1e-5) and m.y == pytest.approx(-2.0 + y, abs=1e-5)
    assert m.phi == pytest.approx(phi, abs=1e-9)


def test_the_gyro_weight_blends_the_heading_rate() -> None:
    # the encoders and the gyro disagree on the turn rate: the heading turns at 0.6 x the one plus
    # 0.4 x the other
    gyro = round(0.5 / GYRO_LSB)
    odo = OdometryTracker([1], OdometryConfig(ticks_per_rev=TPR, use_pose=False, gyro_weight=0.4), R, L)
    _arc(odo, 100, 10, 6, gyro=gyro)
    m = newest(odo.take()[1])
    assert m is not None
    dphi_enc = R * (10 - 6) * (2 * math.pi / TPR) / (2 * L)
    assert m.phi == pytest.approx(100 * (0.6 * dphi_enc + 0.4 * gyro * GYRO_LSB * 0.01), rel=1e-9)
    assert m.gyro_z == pytest.approx(gyro * GYRO_LSB)


def test_a_calibrated_wheel_scales_its_own_encoder() -> None:
    odo = OdometryTracker([1, 2], OdometryConfig(ticks_per_rev=TPR, use_pose=False), R, L,
                          wheel_scale={1: (1.1, 0.9)})
    _arc(odo, 1, 10, 10)
    m = newest(odo.take()[1])
    assert m is not None
    rad = 2 * math.pi / TPR
    assert m.omega_r == pytest.approx(1.1 * 10 * rad / 0.01)
    assert m.omega_l == pytest.approx(0.9 * 10 * rad / 0.01)
