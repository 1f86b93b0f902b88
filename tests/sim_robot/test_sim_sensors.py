"""sim_robot.sensors: encoders, IMU, pose measurement."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sim_helpers import command, decode, gateway, of_type

import protocol
from sim_robot.physics import RobotState
from sim_robot.sensors import (
    ACCEL_SCALE,
    GYRO_SCALE,
    POSE_HEADING_SCALE,
    POSE_XY_SCALE,
    EncoderParams,
    ImuParams,
    PoseParams,
    RobotSensors,
    SensorParams,
    encoder_count,
    wrap_int16,
)

QUIET = SensorParams(
    imu=ImuParams(accel_noise=0.0, gyro_noise=0.0, accel_bias_std=0.0, gyro_bias_std=0.0),
    pose=PoseParams(noise_xy=0.0, noise_heading=0.0),
)


def sensors(params: SensorParams = QUIET, seed: int = 3) -> RobotSensors:
    return RobotSensors(params, np.random.default_rng(seed), np.random.default_rng(seed + 1))


def test_scales_come_from_the_protocol_definition() -> None:
    assert abs(ACCEL_SCALE - 9.80665 / 16384) < 1e-8
    assert abs(GYRO_SCALE - math.radians(1) / 131) < 1e-12
    assert POSE_XY_SCALE == 1e-4
    assert POSE_HEADING_SCALE == 1e-4


def test_encoder_quantisation_and_int16_wrap() -> None:
    assert encoder_count(2 * math.pi, 1440) == 1440
    assert encoder_count(2 * math.pi * 0.9999, 1440) == 1439  # floor: a tick only when the edge is crossed
    assert encoder_count(-0.001, 1440) == -1
    assert wrap_int16(32767) == 32767
    assert wrap_int16(32768) == -32768
    assert wrap_int16(-32769) == 32767
    s = sensors(SensorParams(encoders=EncoderParams(ticks_per_rev=360)))
    left, right = s.encoders_raw(
        RobotState(0, 0, 0, 0, 0, wheel_angle_r=2 * math.pi * 100, wheel_angle_l=-math.pi)
    )
    assert (left, right) == (-180, 36000 - 65536)


def test_imu_reads_turn_rate_gravity_and_centripetal_acceleration() -> None:
    ax, ay, az, gx, gy, gz = sensors().imu_raw(v=0.3, v_dot=0.5, phi_dot=1.2)
    assert ax * ACCEL_SCALE == pytest.approx(0.5, abs=ACCEL_SCALE)
    assert ay * ACCEL_SCALE == pytest.approx(0.3 * 1.2, abs=ACCEL_SCALE)
    assert az * ACCEL_SCALE == pytest.approx(9.80665, abs=ACCEL_SCALE)
    assert (gx, gy) == (0, 0)
    assert gz * GYRO_SCALE == pytest.approx(1.2, abs=GYRO_SCALE)


def test_imu_saturates_like_the_mpu6050() -> None:
    *_, gz = sensors().imu_raw(v=0.0, v_dot=0.0, phi_dot=10.0)  # 573 deg/s > the 250 deg/s range
    assert gz == 32767
    ax, *_ = sensors().imu_raw(v=0.0, v_dot=-50.0, phi_dot=0.0)
    assert ax == -32768


def test_imu_noise_and_bias_statistics() -> None:
    params = SensorParams(
        imu=ImuParams(accel_noise=0.05, gyro_noise=0.002, gyro_bias=(0, 0, 0.01), gyro_bias_std=0.0)
    )
    s = sensors(params)
    samples = np.array([s.imu_raw(0.0, 0.0, 0.0) for _ in range(4000)], dtype=float)  # shape (4000, 6)
    gz = samples[:, 5] * GYRO_SCALE
    assert gz.mean() == pytest.approx(0.01, abs=3 * 0.002 / math.sqrt(4000) + GYRO_SCALE)
    assert gz.std() == pytest.approx(0.002, rel=0.05)
    ax = samples[:, 0] * ACCEL_SCALE
    assert ax.std() == pytest.approx(0.05, rel=0.05)
    assert abs(ax.mean() - s.accel_bias[0]) < 4 * 0.05 / math.sqrt(4000)


def test_per_robot_bias_is_drawn_once_from_the_seed() -> None:
    a, b = sensors(SensorParams(), seed=1), sensors(SensorParams(), seed=1)
    c = sensors(SensorParams(), seed=2)
    assert a.gyro_bias == b.gyro_bias
    assert a.gyro_bias != c.gyro_bias


def test_pose_measurement_noise_and_quantisation() -> None:
    s = sensors(SensorParams(pose=PoseParams(noise_xy=0.01, noise_heading=0.02)))
    state = RobotState(1.2345, -0.5, 3.1, 0, 0)
    raw = np.array([s.pose_raw(state) for _ in range(3000)], dtype=float)  # shape (3000, 3)
    assert raw[:, 0].mean() * POSE_XY_SCALE == pytest.approx(1.2345, abs=0.001)
    assert (raw[:, 0] * POSE_XY_SCALE).std() == pytest.approx(0.01, rel=0.06)
    assert np.all(np.abs(raw[:, 2]) <= 31416)  # heading wrapped to [-pi, pi] around phi = 3.1
    exact = sensors().pose_raw(state)
    assert exact == (12345, -5000, 31000)


def test_encoder_counts_in_telemetry_match_the_distance_travelled() -> None:
    gw = gateway(addresses=(1,))
    out = []
    for seq in range(1, 201):  # 2 s straight
        gw.receive(command(1, seq, 180, 180))
        gw.advance(0.01)
        out += decode(gw.read())
    tel = of_type(out, protocol.Telemetry)[-1]
    tpr = gw.robots[1].spec.sensors.encoders.ticks_per_rev
    r = gw.robots[1].params.r
    assert tel.encoder_left == tel.encoder_right
    # the sample is one exchange old: it was taken at its timestamp, ~20 ms before the end
    st = gw.robots[1].state
    speed = r * st.omega_r  # steady by now
    age = gw.now_us / 1e6 - tel.timestamp_ms / 1000
    assert 0.015 < age < 0.021
    distance_then = math.hypot(st.x, st.y) - speed * age
    from_ticks = tel.encoder_left / tpr * 2 * math.pi * r
    quantum = 2 * math.pi * r / tpr
    assert from_ticks == pytest.approx(distance_then, abs=quantum + speed * 0.001)  # timestamp has ms steps
    assert from_ticks > 0.3
