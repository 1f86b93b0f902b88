"""OdometryTracker.on_telemetry (the fast path) against on_telemetry_reference (the plain one).

Both trackers are fed the same seeded streams of TELEMETRY and POSE (duplicates, reordered and
stale samples, counter and clock wraps, unknown send times, calibrated wheel scales, the gyro
blend, POSE fresh and stale): after every message their per-robot state and every pending
Measurement must be the same floats (NaN equal to NaN, -0.0 told from 0.0).
"""

from __future__ import annotations

import dataclasses
import math
import random
from typing import Any

import pytest

import protocol
from host.config import OdometryConfig
from host.runtime import odometry as odometry_module
from host.runtime.odometry import OdometryTracker, measurement
from host.team.controller import Measurement

R, L = 0.03, 0.08


def _same(a: Any, b: Any) -> bool:
    """Equal, float for float: NaN equals NaN, 0.0 and -0.0 differ (repr)."""
    if isinstance(a, float) and isinstance(b, float):
        return repr(a) == repr(b)
    if isinstance(a, (tuple, list)) and isinstance(b, (tuple, list)):
        return type(a) is type(b) and len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, Measurement) and isinstance(b, Measurement):
        return list(vars(a)) == list(vars(b)) and all(_same(vars(a)[k], vars(b)[k]) for k in vars(a))
    return type(a) is type(b) and a == b


def _state(odo: OdometryTracker) -> dict[int, dict[str, Any]]:
    out = {}
    for rid, st in odo.state.items():
        d = {f.name: getattr(st, f.name) for f in dataclasses.fields(st)
             if f.name not in ("recv_off", "sent_off", "pose_off")}
        for name in ("recv_off", "sent_off", "pose_off"):
            w = getattr(st, name)
            d[name] = (list(w._q), w._n)
        out[rid] = d
    return out


def _assert_same(fast: OdometryTracker, plain: OdometryTracker) -> None:
    a, b = _state(fast), _state(plain)
    for rid in a:
        for key in a[rid]:
            assert _same(a[rid][key], b[rid][key]), (rid, key, a[rid][key], b[rid][key])


def _stream(seed: int, n: int) -> list[tuple[str, Any, float, float | None, Any, Any]]:
    """(kind, message, host time, sent time, applied duty, applied span), seeded; hostile on purpose."""
    rng = random.Random(seed)
    out: list[tuple[str, Any, float, float | None, Any, Any]] = []
    enc = {1: [32700, -32700], 2: [0, 0]}
    ts = {1: 65400, 2: 100}
    seq = {1: 250, 2: 0}
    last: dict[int, protocol.Telemetry] = {}
    for k in range(n):
        t = 0.01 * k
        for robot in (1, 2):
            roll = rng.random()
            if roll < 0.05 and robot in last:  # the very same TELEMETRY again
                msg = last[robot]
            elif roll < 0.1 and robot in last:  # an older clock (reordered / stale), new seq
                seq[robot] = (seq[robot] + 1) % 256
                older = (last[robot].timestamp_ms - rng.randint(0, 20)) % 65536
                msg = dataclasses.replace(last[robot], seq=seq[robot], timestamp_ms=older)
            else:
                seq[robot] = (seq[robot] + 1) % 256
                ts[robot] = (ts[robot] + rng.choice((0, 10, 10, 10, 20, 9, 11))) % 65536
                for w in (0, 1):
                    v = enc[robot][w] + rng.randint(-40, 60)
                    enc[robot][w] = (v + 32768) % 65536 - 32768
                msg = protocol.Telemetry(robot=robot, seq=seq[robot], timestamp_ms=ts[robot],
                                         last_command_seq=k % 65536, accel_x=0, accel_y=0, accel_z=16384,
                                         gyro_x=0, gyro_y=0, gyro_z=rng.randint(-3000, 3000),
                                         encoder_left=enc[robot][1], encoder_right=enc[robot][0],
                                         battery=rng.choice((0, 140, 151)), status=0)
            last[robot] = msg
            sent = None if rng.random() < 0.15 else t - rng.choice((0.0, 0.01, 0.02, 0.013))
            duty = None if rng.random() < 0.3 else (rng.uniform(-1, 1), rng.uniform(-1, 1))
            span = None if duty is None or rng.random() < 0.5 else (t - 0.02, t - 0.01)
            out.append(("telemetry", msg, t + rng.uniform(0.0, 0.004), sent, duty, span))
            if rng.random() < 0.6:
                pose = protocol.Pose(robot=robot, timestamp_ms=(ts[robot] + rng.randint(-5, 5)) % 65536,
                                     x=rng.randint(-20000, 20000), y=rng.randint(-20000, 20000),
                                     heading=rng.randint(-31415, 31415))
                out.append(("pose", pose, t + rng.uniform(0.0, 0.08), None, None, None))
    out.append(("telemetry", dataclasses.replace(last[1], robot=9), 9.0, None, None, None))  # not ours
    return out


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("cfg", [
    OdometryConfig(ticks_per_rev=1440),
    OdometryConfig(ticks_per_rev=360, use_pose=False, gyro_weight=0.3),
    OdometryConfig(ticks_per_rev=1440, max_pose_age_s=0.02, gyro_weight=1.0),
])
@pytest.mark.parametrize("scale", [None, {1: (1.07, 0.93)}])
def test_fast_path_is_the_reference(seed: int, cfg: OdometryConfig,
                                    scale: dict[int, tuple[float, float]] | None) -> None:
    make = lambda: OdometryTracker([1, 2], cfg, R, L, initial_poses={2: (0.5, -0.2, 3.1)},  # noqa: E731
                                   clock_window=7, wheel_scale=scale)
    fast, plain = make(), make()
    measured = 0
    for kind, msg, t, sent, duty, span in _stream(seed, 300):
        if kind == "pose":
            fast.on_pose(msg, t)
            plain.on_pose(msg, t)
        else:
            fast.on_telemetry(msg, t, sent, duty, span)
            plain.on_telemetry_reference(msg, t, sent, duty, span)
        _assert_same(fast, plain)
        if kind == "telemetry" and msg.robot == 1 and msg.seq % 3 == 0:
            a, b = fast.take(), plain.take()
            assert a.keys() == b.keys()
            for rid in a:
                assert _same(a[rid], b[rid]) or (a[rid] is None and b[rid] is None), rid
                measured += a[rid] is not None
    assert measured > 100  # the streams did produce measurements (not only duplicates)


def test_measurement_builder_equals_the_constructor(monkeypatch: pytest.MonkeyPatch) -> None:
    args = (1.0, -0.0, math.nan, 2.5, -3.5, 7.25, None, (0.5, -0.5), 0.125, None, math.inf, True, (1.0, 2.0))
    plain = Measurement(*args)
    fast = measurement(*args)
    assert type(fast) is Measurement and _same(fast, plain)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.x = 2.0  # type: ignore[misc]
    monkeypatch.setattr(odometry_module, "_FAST_NEW", False)  # e.g. a Measurement with __post_init__
    assert _same(measurement(*args), plain)


def test_half_span_jumps_unwrap_as_the_reference() -> None:
    """Counter and clock jumps of exactly half the 16-bit span (and one either side): the boundary of
    the unwrap, which random streams rarely hit."""
    cfg = OdometryConfig(ticks_per_rev=1440, use_pose=False)
    fast, plain = (OdometryTracker([1], cfg, R, L) for _ in range(2))
    enc_r = enc_l = 0
    ts = 0
    # the encoders jump by +-32768 (and one either side) over 10 ms; the clock by 32767 (a huge but
    # forward step), 32768 and 32769 (read as backwards: stale)
    for k, (jump_r, jump_l, jump_t) in enumerate([(0, 0, 0), (32768, 32767, 10), (32769, 32768, 10),
                                                  (-32768, 32768, 10), (32767, -32769, 10), (5, 5, 32767),
                                                  (5, 5, 32768), (5, 5, 32769), (-32768, -32768, 10)]):
        enc_r, enc_l, ts = enc_r + jump_r, enc_l + jump_l, (ts + jump_t) % 65536
        msg = protocol.Telemetry(robot=1, seq=k, timestamp_ms=ts, last_command_seq=k, accel_x=0, accel_y=0,
                                 accel_z=0, gyro_x=0, gyro_y=0, gyro_z=0, battery=140, status=0,
                                 encoder_right=(enc_r + 32768) % 65536 - 32768,
                                 encoder_left=(enc_l + 32768) % 65536 - 32768)
        fast.on_telemetry(msg, 0.01 * k + 0.003, 0.01 * k)
        plain.on_telemetry_reference(msg, 0.01 * k + 0.003, 0.01 * k)
        _assert_same(fast, plain)
    assert len(fast.state[1].pending) >= 5 and fast.state[1].duplicates >= 1
