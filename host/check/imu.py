"""``imu``: the IMU is alive, its gyro bias is within bounds at rest, gravity is on the expected axis.

Over the rest window (every robot enabled at duty 0, standing still):

* ``imu.alive``: no sample has the ``imu_error`` status bit, the accelerometer reads more than
  half of g, and the samples are not all identical (a frozen or disconnected sensor repeats
  one value);
* ``imu.gyro_bias``: the mean rate of every gyro axis is within ``checks.max_gyro_bias``;
* ``imu.gravity``: the mean acceleration is within ``checks.max_tilt_deg`` of
  ``checks.gravity_axis`` (+z: the board flat, component side up) and its size within 15 % of
  g (a wrong full-scale range reads 2 g or 0.5 g).

Not detected: a board rotated about the vertical only (yaw): gravity and the yaw rate read the
same, only the accelerometer's x/y during a drive would show it (not checked).
"""

from __future__ import annotations

import math

import protocol
from host.check.context import CheckContext, mean
from host.check.result import CheckResult

G = 9.80665
_AXIS = {"+x": (1, 0, 0), "-x": (-1, 0, 0), "+y": (0, 1, 0), "-y": (0, -1, 0),
         "+z": (0, 0, 1), "-z": (0, 0, -1)}


def _nearest_axis(v: tuple[float, float, float]) -> str:
    i = max(range(3), key=lambda k: abs(v[k]))
    return ("+" if v[i] >= 0 else "-") + "xyz"[i]


def check(ctx: CheckContext) -> list[CheckResult]:
    out: list[CheckResult] = []
    cfg = ctx.cfg
    for r in ctx.robots:
        rest = ctx.rest(r)
        if not rest:
            out.append(CheckResult(r, "imu", False, "not heard", "see the answers check"))
            continue
        acc = tuple(mean([s.accel[k] for s in rest]) for k in range(3))
        gyr = tuple(mean([s.gyro[k] for s in rest]) for k in range(3))
        norm = math.sqrt(sum(a * a for a in acc))
        errors = sum(1 for s in rest if s.status & protocol.TelemetryStatus.IMU_ERROR)
        frozen = len(rest) > 2 and len({(s.accel, s.gyro) for s in rest}) == 1
        if errors or frozen or norm < 0.5 * G:
            why = (f"{errors}/{len(rest)} samples flag imu_error" if errors else
                   f"every sample identical ({rest[0].accel}, {rest[0].gyro})" if frozen else
                   f"reads {norm:.2f} m/s² at rest, expected about {G:.2f}")
            out.append(CheckResult(r, "imu.alive", False, why,
                                   "check the IMU's I2C wiring (SDA/SCL, 3.3 V) and its address"))
            continue
        out.append(CheckResult(r, "imu.alive", True, f"{len(rest)} samples, |a| {norm:.2f} m/s²"))
        worst = max(range(3), key=lambda k: abs(gyr[k]))
        bias = f"gyro bias x {gyr[0]:+.4f} y {gyr[1]:+.4f} z {gyr[2]:+.4f} rad/s"
        if abs(gyr[worst]) > cfg.max_gyro_bias:
            out.append(CheckResult(r, "imu.gyro_bias", False,
                                   f"{bias}: |{'xyz'[worst]}| above {cfg.max_gyro_bias:g}",
                                   "keep the robot still and power-cycle it (the firmware calibrates "
                                   "the gyro at boot); if it persists, replace the IMU"))
        else:
            out.append(CheckResult(r, "imu.gyro_bias", True, f"{bias} (bound {cfg.max_gyro_bias:g})"))
        want = _AXIS[cfg.gravity_axis]
        cos = sum(a * w for a, w in zip(acc, want, strict=True)) / norm
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, cos))))
        seen = _nearest_axis(acc)  # type: ignore[arg-type]
        where = f"gravity {norm:.2f} m/s² along {seen}, {tilt:.1f} deg from {cfg.gravity_axis}"
        if tilt > cfg.max_tilt_deg:
            fix = ("the IMU board is mounted upside down or rotated: mount it flat, its z axis up"
                   if seen != cfg.gravity_axis else "stand the robot level, or mount the IMU flat")
            out.append(CheckResult(r, "imu.gravity", False, f"{where} (bound {cfg.max_tilt_deg:g} deg)",
                                   f"{fix} (or set checks.gravity_axis if it is meant to be {seen})"))
        elif abs(norm - G) > 0.15 * G:
            out.append(CheckResult(r, "imu.gravity", False, f"{where}: |g| off by more than 15 %",
                                   "the accelerometer's full-scale range is not ±2 g: check the firmware's "
                                   "IMU setup"))
        else:
            out.append(CheckResult(r, "imu.gravity", True, where))
    return out
