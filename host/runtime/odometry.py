"""From TELEMETRY and POSE to the estimator's Measurement, per robot and tick.

Each tick's Measurement has two parts with their own sample times (host.team.controller):

* the TELEMETRY part: wheel speeds from the encoder deltas over the robot's own sample interval,
  the gyro's yaw rate (TELEMETRY.gyro_z), the battery voltage, stamped when the robot took it;
* the pose: from the newest POSE (external localisation), stamped when it was measured; while no
  fresh POSE comes (``max_pose_age_s``), the pose dead-reckoned here from the encoders (optionally
  blended with the gyro for the heading rate), stamped like the TELEMETRY part.  The controller
  fuses a dead-reckoned pose only in the pose-only configuration (with the encoders fused directly
  it would count them twice).

Time (docs/estimator.md, "Sample times"): the robot stamps each sample with ``millis() mod 2^16``;
the tracker unwraps it to robot time τ and maps it onto host time t = τ + o.  Two bounds hold for
every sample i: it was received after it was taken, o ≤ t_recv,i − τ_i, and it was taken when the
command it answers (TELEMETRY.last_command_seq, sent at host time t_sent,i) had arrived, so
o ≥ t_sent,i − τ_i.  Over the last ``clock_window`` samples (a window, so the robot clock's drift
only widens the bound slowly) o_hi = min(t_recv − τ) and o_lo = max(t_sent − τ), and
``stamp_uncertainty`` = o_hi − o_lo is logged with the sample.  The stamp is t_sent,i itself, the
sample's own lower bound (tight: the robot samples as the command arrives; τ + o_lo equals it on a
fine robot clock, and the firmware's millis() moves in ~10 ms steps), and the wheel speeds use the
spacing of the send times as the sample interval.  Without a known send time there is no
lower bound: the uncertainty is infinite and the estimator does not fuse the sample.  POSE stamps
(the localisation's own clock) are mapped with their own o_hi (a constant capture latency cannot be
seen from arrival times: the controller subtracts ``fusion.pose_delay_s``, as PX4's EKF2_EV_DELAY).
Wrapping int16 encoder counts are unwrapped the same way.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, fields, replace

import protocol
from host.config import OdometryConfig
from host.team.controller import Measurement

_GYRO_SCALE = 0.00013323124  # rad/s per LSB, TELEMETRY.gyro_z (definition.yaml)
_POSE_SCALE = 0.0001  # m and rad per LSB, POSE.x/y/heading
_BATTERY_SCALE = 0.05  # V per LSB, TELEMETRY.battery


class WindowExtreme:
    """The smallest (``largest=False``) or largest value of the last ``size`` values pushed, in O(1)
    amortised per push: a monotonic deque of (index, value), the front the extreme.  Equal values are
    kept in arrival order, so the value is exactly what ``min(window)`` / ``max(window)`` of a plain
    deque of the last ``size`` values gives, the oldest of equal extremes included (+0.0 and -0.0);
    tests/runtime/test_odometry_window.py checks it against that plain window.  Values are finite."""

    __slots__ = ("_largest", "_n", "_q", "_size")

    def __init__(self, size: int, largest: bool = False) -> None:
        if size < 1:
            raise ValueError(f"the window needs at least one value, got size {size}")
        self._size = size
        self._largest = largest
        self._q: deque[tuple[int, float]] = deque()
        self._n = 0

    def push(self, value: float) -> None:
        q, n = self._q, self._n
        if self._largest:
            while q and q[-1][1] < value:
                q.pop()
        else:
            while q and q[-1][1] > value:
                q.pop()
        q.append((n, value))
        if q[0][0] <= n - self._size:
            q.popleft()
        self._n = n + 1

    @property
    def value(self) -> float:
        """The extreme of the window (IndexError before the first push)."""
        return self._q[0][1]

    def __bool__(self) -> bool:
        return bool(self._q)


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
    pending: list[Measurement] = field(default_factory=list)  # TELEMETRY parts (and dead-reckoned
    # poses) of this tick, oldest first
    pending_pose: tuple[float, float, float, float] | None = None  # (x, y, phi, stamp) from POSE
    last_age: float = 0.0
    duplicates: int = 0
    # min t_recv − τ and max t_sent − τ of the last clock_window samples (set by OdometryTracker)
    recv_off: WindowExtreme = field(default_factory=lambda: WindowExtreme(1))
    sent_off: WindowExtreme = field(default_factory=lambda: WindowExtreme(1, largest=True))
    uncertainty: float = math.inf  # s, the newest stamp's bound width
    pose_ts_raw: int | None = None  # POSE clock
    pose_clock: float = 0.0  # unwrapped POSE clock, s
    pose_off: WindowExtreme = field(default_factory=lambda: WindowExtreme(1))  # min t_recv − τ_pose
    gyro_z: float | None = None  # rad/s, newest gyro yaw rate
    prev_sent: float | None = None  # host send time of the command the previous sample answered


def with_pose_reference(m: Measurement, p: tuple[float, float, float, float]) -> Measurement:
    """``m`` with the pose ``p`` = (x, y, phi, stamp) of a POSE: the plain version of :func:`with_pose`."""
    return replace(m, x=p[0], y=p[1], phi=p[2], pose_stamp=p[3], pose_dead_reckoned=False)


# what with_pose's copy relies on: every field an instance attribute, set by a plain __init__
_COPYABLE = (not hasattr(Measurement, "__post_init__") and not hasattr(Measurement, "__slots__")
             and all(f.init for f in fields(Measurement)))


def with_pose(m: Measurement, p: tuple[float, float, float, float]) -> Measurement:
    """What :func:`with_pose_reference` (``dataclasses.replace``) gives, without building the keyword
    arguments and running the frozen dataclass's ``__init__`` (a copy of the instance's fields, every
    field included however many Measurement has)."""
    if not _COPYABLE or type(m) is not Measurement:
        return with_pose_reference(m, p)
    out = object.__new__(Measurement)
    d = out.__dict__
    d.update(m.__dict__)
    d["x"], d["y"], d["phi"], d["pose_stamp"], d["pose_dead_reckoned"] = p[0], p[1], p[2], p[3], False
    return out


_FIELDS = tuple(f.name for f in fields(Measurement))


def measurement(x: float, y: float, phi: float, omega_r: float, omega_l: float, stamp: float,
                battery_voltage: float | None, applied_duty: tuple[float, float] | None,
                gyro_z: float | None, pose_stamp: float | None, stamp_uncertainty: float,
                pose_dead_reckoned: bool, applied_span: tuple[float, float] | None) -> Measurement:
    """``Measurement(x, y, ..., applied_span)`` with every field given in declaration order,
    without the frozen dataclass's ``__init__`` (one ``object.__setattr__`` per field: 6 us of the
    odometry's 14 us per TELEMETRY): the instance's ``__dict__`` filled at once, the same fields in
    the same order (:data:`_FIELDS`; the plain constructor when Measurement is not a plain copyable
    dataclass of exactly these fields)."""
    if not _FAST_NEW:  # by keyword: a field added, moved or removed cannot shift the values
        return Measurement(x=x, y=y, phi=phi, omega_r=omega_r, omega_l=omega_l, stamp=stamp,
                           battery_voltage=battery_voltage, applied_duty=applied_duty, gyro_z=gyro_z,
                           pose_stamp=pose_stamp, stamp_uncertainty=stamp_uncertainty,
                           pose_dead_reckoned=pose_dead_reckoned, applied_span=applied_span)
    out = object.__new__(Measurement)
    out.__dict__.update(x=x, y=y, phi=phi, omega_r=omega_r, omega_l=omega_l, stamp=stamp,
                        battery_voltage=battery_voltage, applied_duty=applied_duty, gyro_z=gyro_z,
                        pose_stamp=pose_stamp, stamp_uncertainty=stamp_uncertainty,
                        pose_dead_reckoned=pose_dead_reckoned, applied_span=applied_span)
    return out


_FAST_NEW = _COPYABLE and _FIELDS == (
    "x", "y", "phi", "omega_r", "omega_l", "stamp", "battery_voltage", "applied_duty", "gyro_z",
    "pose_stamp", "stamp_uncertainty", "pose_dead_reckoned", "applied_span")


class OdometryTracker:
    """Keeps each robot's dead reckoning and turns received messages into measurements."""

    def __init__(self, robots: list[int], cfg: OdometryConfig, r: float, L: float,
                 initial_poses: dict[int, tuple[float, float, float]] | None = None,
                 clock_window: int = 100, wheel_scale: dict[int, tuple[float, float]] | None = None) -> None:
        self.cfg = cfg
        # per robot (right, left): a calibrated wheel's radius / r (host.calibrate), so encoder angles
        # become the nominal wheel's; absent robots: 1 (and none at all: the counts untouched)
        self.wheel_scale = wheel_scale or {}
        self.clock_window = clock_window
        self.r = r
        self.L = L
        self.state = {rid: _RobotOdometry(recv_off=WindowExtreme(clock_window),
                                          sent_off=WindowExtreme(clock_window, largest=True),
                                          pose_off=WindowExtreme(clock_window)) for rid in robots}
        for rid, (x, y, phi) in (initial_poses or {}).items():
            if rid in self.state:
                st = self.state[rid]
                st.x, st.y, st.phi = x, y, phi

    def on_pose(self, msg: protocol.Pose, host_time: float) -> None:
        st = self.state.get(msg.robot)
        if st is None or not self.cfg.use_pose:
            return
        if st.pose_ts_raw is None:
            st.pose_clock = msg.timestamp_ms / 1000.0
        else:
            d_ms = _unwrap(st.pose_ts_raw, msg.timestamp_ms, 16)
            if d_ms <= 0:  # a duplicate or an older POSE: nothing new in it
                st.duplicates += 1
                return
            st.pose_clock += d_ms / 1000.0
        st.pose_ts_raw = msg.timestamp_ms
        st.pose_off.push(host_time - st.pose_clock)
        stamp = st.pose_clock + st.pose_off.value
        st.x, st.y, st.phi = msg.x * _POSE_SCALE, msg.y * _POSE_SCALE, msg.heading * _POSE_SCALE
        st.pose_time = host_time
        st.pending_pose = (st.x, st.y, st.phi, stamp)

    def on_telemetry(self, msg: protocol.Telemetry, host_time: float, sent_time: float | None = None,
                     applied_duty: tuple[float, float] | None = None,
                     applied_span: tuple[float, float] | None = None) -> None:
        """A TELEMETRY received at host_time; sent_time is when the command it answers
        (msg.last_command_seq) was sent, on the same time scale (None: unknown); applied_duty the
        (right, left) duty fractions the robot applied over the interval ending at this sample
        (host.runtime.input_gate.AppliedDuty; None: unknown, the controller assumes what it sent),
        applied from applied_span[0] to applied_span[1] then nothing up to this sample (None: since
        the previous report).

        :meth:`on_telemetry_reference` step for step (the same floating-point operations in the same
        order), with the state read once into locals, the 16-bit unwraps inlined and the Measurement
        built by :func:`measurement` (every run of the demo's mission calls this 24 000 times);
        tests/runtime/test_odometry_fast.py checks both give the same state and Measurements."""
        st = self.state.get(msg.robot)
        if st is None:
            return
        if st.telemetry_seq is not None and msg.seq == st.telemetry_seq:
            st.duplicates += 1
            return
        st.telemetry_seq = msg.seq
        if msg.battery:
            st.battery = msg.battery * _BATTERY_SCALE
        ts = msg.timestamp_ms
        enc_r = st.enc_r
        if enc_r is None:  # first sample: only the references
            st.enc_r, st.enc_l, st.ts_raw = msg.encoder_right, msg.encoder_left, ts
            st.robot_time = ts / 1000.0
            st.offset = host_time - st.robot_time
            st.prev_sent = sent_time
            return
        dt_ms = (ts - st.ts_raw) % 65536
        if dt_ms >= 32768:
            dt_ms -= 65536
        prev_sent = st.prev_sent
        dt_host = None if sent_time is None or prev_sent is None else sent_time - prev_sent
        if dt_ms < 0 or (dt_ms == 0 and not (dt_host is not None and dt_host > 0)):
            st.duplicates += 1  # a stale or reordered sample: nothing new in it
            return
        st.prev_sent = sent_time
        raw_r, raw_l = msg.encoder_right, msg.encoder_left
        d_r = (raw_r - enc_r) % 65536
        if d_r >= 32768:
            d_r -= 65536
        d_l = (raw_l - st.enc_l) % 65536
        if d_l >= 32768:
            d_l -= 65536
        st.enc_r, st.enc_l, st.ts_raw = raw_r, raw_l, ts
        robot_time = st.robot_time = st.robot_time + dt_ms / 1000.0
        recv_off, sent_off = st.recv_off, st.sent_off
        recv_off.push(host_time - robot_time)
        if sent_time is not None:
            sent_off.push(sent_time - robot_time)
        hi = recv_off.value
        lo = min(sent_off.value, hi) if sent_off else None
        offset = st.offset = hi if lo is None else lo
        uncertainty = st.uncertainty = math.inf if lo is None else hi - lo
        gyro_raw = msg.gyro_z
        gyro_z = st.gyro_z = gyro_raw * _GYRO_SCALE
        dt = dt_host if dt_host is not None and dt_host > 0 else dt_ms / 1000.0
        cfg = self.cfg
        rad_per_tick = 2.0 * math.pi / cfg.ticks_per_rev
        a_r, a_l = d_r * rad_per_tick, d_l * rad_per_tick
        scale = self.wheel_scale.get(msg.robot)
        if scale is not None:
            a_r, a_l = a_r * scale[0], a_l * scale[1]
        omega_r = st.omega_r = a_r / dt
        omega_l = st.omega_l = a_l / dt
        r = self.r
        ds = r * (a_r + a_l) / 2.0
        dphi_enc = r * (a_r - a_l) / (2.0 * self.L)
        w = cfg.gyro_weight
        dphi = (1.0 - w) * dphi_enc + w * gyro_raw * _GYRO_SCALE * dt
        fresh_pose = (cfg.use_pose and st.pose_time is not None
                      and host_time - st.pose_time <= cfg.max_pose_age_s)
        stamp = sent_time if sent_time is not None else robot_time + offset
        st.last_age = host_time - stamp
        if fresh_pose:  # the pose source provides the pose (on_pose); no dead-reckoned one
            x = y = phi = math.nan
        else:
            phi0 = st.phi
            mid = phi0 + dphi / 2.0
            x = st.x = st.x + ds * math.cos(mid)
            y = st.y = st.y + ds * math.sin(mid)
            phi = st.phi = math.atan2(math.sin(phi0 + dphi), math.cos(phi0 + dphi))
        st.pending.append(measurement(x, y, phi, omega_r, omega_l, stamp, st.battery, applied_duty, gyro_z,
                                      None, uncertainty, not fresh_pose, applied_span))

    def on_telemetry_reference(self, msg: protocol.Telemetry, host_time: float,
                               sent_time: float | None = None,
                     applied_duty: tuple[float, float] | None = None,
                     applied_span: tuple[float, float] | None = None) -> None:
        """The plain version of :meth:`on_telemetry` (same state, same Measurement): a TELEMETRY
        received at host_time; sent_time is when the command it answers
        (msg.last_command_seq) was sent, on the same time scale (None: unknown); applied_duty the
        (right, left) duty fractions the robot applied over the interval ending at this sample
        (host.runtime.input_gate.AppliedDuty; None: unknown, the controller assumes what it sent),
        applied from applied_span[0] to applied_span[1] then nothing up to this sample (None: since
        the previous report)."""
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
            st.prev_sent = sent_time
            return
        dt_ms = _unwrap(st.ts_raw, msg.timestamp_ms, 16)
        # the sample interval: the host's spacing of the two commands the samples answer (the robot
        # samples as a command arrives), else the robot's clock.  Through the firmware in simavr the
        # robot's millis() moves in ~10 ms steps (deltas 0, 10, 20 ms between 10 ms samples), which
        # made every fourth wheel speed double or half its value
        dt_host = None if sent_time is None or st.prev_sent is None else sent_time - st.prev_sent
        if dt_ms < 0 or (dt_ms == 0 and not (dt_host is not None and dt_host > 0)):
            st.duplicates += 1  # a stale or reordered sample: nothing new in it
            return
        st.prev_sent = sent_time
        d_r = _unwrap(st.enc_r, msg.encoder_right, 16)
        d_l = _unwrap(st.enc_l, msg.encoder_left, 16)
        st.enc_r, st.enc_l, st.ts_raw = msg.encoder_right, msg.encoder_left, msg.timestamp_ms
        st.robot_time += dt_ms / 1000.0
        st.recv_off.push(host_time - st.robot_time)
        if sent_time is not None:
            st.sent_off.push(sent_time - st.robot_time)
        hi = st.recv_off.value
        lo = min(st.sent_off.value, hi) if st.sent_off else None
        st.offset = hi if lo is None else lo
        st.uncertainty = math.inf if lo is None else hi - lo
        st.gyro_z = msg.gyro_z * _GYRO_SCALE
        dt = dt_host if dt_host is not None and dt_host > 0 else dt_ms / 1000.0
        rad_per_tick = 2.0 * math.pi / self.cfg.ticks_per_rev
        a_r, a_l = d_r * rad_per_tick, d_l * rad_per_tick
        scale = self.wheel_scale.get(msg.robot)
        if scale is not None:
            a_r, a_l = a_r * scale[0], a_l * scale[1]
        st.omega_r, st.omega_l = a_r / dt, a_l / dt
        ds = self.r * (a_r + a_l) / 2.0
        dphi_enc = self.r * (a_r - a_l) / (2.0 * self.L)
        w = self.cfg.gyro_weight
        dphi = (1.0 - w) * dphi_enc + w * msg.gyro_z * _GYRO_SCALE * dt
        fresh_pose = (self.cfg.use_pose and st.pose_time is not None
                      and host_time - st.pose_time <= self.cfg.max_pose_age_s)
        # the sample time: when the command it answers was sent (its lower bound, tight since the robot
        # samples on the command's arrival; the robot clock's resolution can be coarse); without a
        # send time, the robot clock through the offset bound (then unbounded: not fused)
        stamp = sent_time if sent_time is not None else st.robot_time + st.offset
        st.last_age = host_time - stamp
        nan = math.nan
        if fresh_pose:  # the pose source provides the pose (on_pose); no dead-reckoned one
            pose = (nan, nan, nan)
        else:
            mid = st.phi + dphi / 2.0
            st.x += ds * math.cos(mid)
            st.y += ds * math.sin(mid)
            st.phi = math.atan2(math.sin(st.phi + dphi), math.cos(st.phi + dphi))
            pose = (st.x, st.y, st.phi)
        st.pending.append(Measurement(*pose, st.omega_r, st.omega_l, stamp, st.battery, gyro_z=st.gyro_z,
                                      stamp_uncertainty=st.uncertainty, pose_dead_reckoned=not fresh_pose,
                                      applied_duty=applied_duty, applied_span=applied_span))

    def take(self) -> dict[int, Measurement | tuple[Measurement, ...] | None]:
        """Per robot, what came since the last call: None, one Measurement, or several (oldest first)
        when more than one TELEMETRY arrived; the newest POSE rides in the newest one."""
        out: dict[int, Measurement | tuple[Measurement, ...] | None] = {}
        nan = math.nan
        for rid, st in self.state.items():
            ms, p = st.pending, st.pending_pose
            if p is not None:
                if not ms:  # a POSE alone: no TELEMETRY part
                    ms = [Measurement(p[0], p[1], p[2], nan, nan, p[3], pose_stamp=p[3])]
                else:
                    ms[-1] = with_pose(ms[-1], p)
            out[rid] = None if not ms else ms[0] if len(ms) == 1 else tuple(ms)
            st.pending = []
            st.pending_pose = None
        return out

    def age(self, robot: int) -> float:
        """Age (s) of the robot's newest sample when it was received."""
        return self.state[robot].last_age
