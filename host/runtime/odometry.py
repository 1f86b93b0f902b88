"""From TELEMETRY (and POSE) to the estimator's Measurement, per robot.

docs/model.md §10: the pose the EKF measures is dead-reckoned on the host from the
wheel encoders (optionally blended with the gyro for the heading rate) and,
where a localisation source sends POSE messages, taken from the newest POSE
instead (stamped when it was received; it also resets the dead reckoning).
While POSE messages keep coming, they produce the measurements and TELEMETRY
only refreshes the wheel speeds; when they stop for ``max_pose_age_s``, dead
reckoning from TELEMETRY takes over.  Wheel speeds come from the encoder
deltas over the robot's own sample interval; the battery voltage (TELEMETRY.battery) rides along,
so the controller scales its motor model with it.

Time: the robot stamps each sample with ``millis() mod 2^16``.  The tracker
unwraps it and maps it onto host time with the smallest observed
``host_receive_time - robot_time`` (the least delayed sample bounds the
offset), so ``Measurement.stamp`` is when the sample was taken, on host time;
``age`` is how old it was when received.  Wrapping int16 encoder counts are
unwrapped the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import protocol
from host.config import OdometryConfig
from host.team.controller import Measurement

_GYRO_SCALE = 0.00013323124  # rad/s per LSB, TELEMETRY.gyro_z (definition.yaml)
_POSE_SCALE = 0.0001  # m and rad per LSB, POSE.x/y/heading
_BATTERY_SCALE = 0.05  # V per LSB, TELEMETRY.battery


def _unwrap(prev_raw: int, raw: int, bits: int) -> int:
    """Signed difference raw - prev_raw on a ``bits``-bit wrapping counter."""
    span = 1 << bits
    d = (raw - prev_raw) % span
    return d - span if d >= span // 2 else d


@dataclass
class _RobotOdometry:
    x: float = 0.0
    y: float = 0.0
    phi: float = 0.0
    enc_r: int | None = None  # last raw counts
    enc_l: int = 0
    ts_raw: int = 0
    robot_time: float = 0.0  # unwrapped robot clock, s
    offset: float | None = None  # host_time - robot_time, smallest seen
    telemetry_seq: int | None = None
    pose_time: float | None = None  # host receive time of the newest POSE
    battery: float | None = None  # V, newest TELEMETRY.battery
    omega_r: float = 0.0  # newest wheel speeds from the encoders, rad/s
    omega_l: float = 0.0
    pending: Measurement | None = None
    last_age: float = 0.0
    duplicates: int = 0


class OdometryTracker:
    """Keeps each robot's dead reckoning and turns received messages into measurements."""

    def __init__(self, robots: list[int], cfg: OdometryConfig, r: float, L: float,
                 initial_poses: dict[int, tuple[float, float, float]] | None = None) -> None:
        self.cfg = cfg
        self.r = r
        self.L = L
        self.state = {rid: _RobotOdometry() for rid in robots}
        for rid, (x, y, phi) in (initial_poses or {}).items():
            if rid in self.state:
                st = self.state[rid]
                st.x, st.y, st.phi = x, y, phi

    def on_pose(self, msg: protocol.Pose, host_time: float) -> None:
        st = self.state.get(msg.robot)
        if st is None or not self.cfg.use_pose:
            return
        st.x, st.y, st.phi = msg.x * _POSE_SCALE, msg.y * _POSE_SCALE, msg.heading * _POSE_SCALE
        st.pose_time = host_time
        st.last_age = 0.0
        st.pending = Measurement(st.x, st.y, st.phi, st.omega_r, st.omega_l, host_time, st.battery)

    def on_telemetry(self, msg: protocol.Telemetry, host_time: float) -> None:
        st = self.state.get(msg.robot)
        if st is None:
            return
        if st.telemetry_seq is not None and msg.seq == st.telemetry_seq:
            st.duplicates += 1
            return
        st.telemetry_seq = msg.seq
        if msg.battery:
            st.battery = msg.battery * _BATTERY_SCALE
        if st.enc_r is None:  # first sample: only the references
            st.enc_r, st.enc_l, st.ts_raw = msg.encoder_right, msg.encoder_left, msg.timestamp_ms
            st.robot_time = msg.timestamp_ms / 1000.0
            st.offset = host_time - st.robot_time
            return
        dt_ms = _unwrap(st.ts_raw, msg.timestamp_ms, 16)
        if dt_ms <= 0:  # a stale or reordered sample: nothing new in it
            st.duplicates += 1
            return
        d_r = _unwrap(st.enc_r, msg.encoder_right, 16)
        d_l = _unwrap(st.enc_l, msg.encoder_left, 16)
        st.enc_r, st.enc_l, st.ts_raw = msg.encoder_right, msg.encoder_left, msg.timestamp_ms
        st.robot_time += dt_ms / 1000.0
        offset = host_time - st.robot_time
        st.offset = offset if st.offset is None else min(st.offset, offset)
        dt = dt_ms / 1000.0
        rad_per_tick = 2.0 * math.pi / self.cfg.ticks_per_rev
        a_r, a_l = d_r * rad_per_tick, d_l * rad_per_tick
        st.omega_r, st.omega_l = a_r / dt, a_l / dt
        ds = self.r * (a_r + a_l) / 2.0
        dphi_enc = self.r * (a_r - a_l) / (2.0 * self.L)
        w = self.cfg.gyro_weight
        dphi = (1.0 - w) * dphi_enc + w * msg.gyro_z * _GYRO_SCALE * dt
        fresh_pose = (self.cfg.use_pose and st.pose_time is not None
                      and host_time - st.pose_time <= self.cfg.max_pose_age_s)
        if fresh_pose:
            return  # the pose source provides the measurement (on_pose); the speeds are kept
        mid = st.phi + dphi / 2.0
        st.x += ds * math.cos(mid)
        st.y += ds * math.sin(mid)
        st.phi = math.atan2(math.sin(st.phi + dphi), math.cos(st.phi + dphi))
        stamp = st.robot_time + st.offset
        st.last_age = host_time - stamp
        st.pending = Measurement(st.x, st.y, st.phi, st.omega_r, st.omega_l, stamp, st.battery)

    def take(self) -> dict[int, Measurement | None]:
        """The newest measurement per robot since the last call (None where nothing came)."""
        out: dict[int, Measurement | None] = {}
        for rid, st in self.state.items():
            out[rid] = st.pending
            st.pending = None
        return out

    def age(self, robot: int) -> float:
        """Age (s) of the robot's newest sample when it was received."""
        return self.state[robot].last_age
