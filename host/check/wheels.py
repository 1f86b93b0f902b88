"""``wheels``: a short low-duty spin of each wheel moves its encoder and turns the gyro the right way.

The drive spins the right wheel alone (positive duty ``checks.spin_duty`` on COMMAND.duty_right
for ``checks.spin_s``), lets it stop, then the left wheel alone.  A healthy robot (x forward,
z up, docs/model.md's φ̇ = r/(2L)·(ω_R − ω_L)) answers:

* right spin: encoder_right counts up, encoder_left stays, the gyro's z turns positive (left turn);
* left spin: encoder_left counts up, encoder_right stays, the gyro's z turns negative.

Each spin is read as three signs: which encoder input moved (at least ``checks.min_spin_ticks``)
and which way, and the sign of the mean yaw rate (at least ``checks.min_spin_rate`` beyond the
rest bias).  The yaw rate is the gyro vector projected on "up" as the accelerometer measured it
at rest, so an IMU mounted rotated (named by ``imu.gravity``) does not also blame the wheels.
The diagnosis is the wiring with the fewest defects that predicts both spins:
motor connectors crossed, either motor's leads reversed, encoder inputs crossed, either encoder
counting backwards (64 candidates).  Each defect is named with its fix.  Two wirings that
predict the same six signs cannot be told apart by a spin on the floor (e.g. crossed motors
that are also both reversed, with crossed and reversed encoders, look healthy to encoders and
gyro alike); the fewest-defects rule then names the simpler one.

A spin that moves no encoder and no gyro names a motor that does not turn (not connected,
dead, or a duty below its dead zone); an encoder that moves with no yaw rate names the gyro
(or its axis); both encoders moving at once names neither wheel.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

from host.check.context import CheckContext, mean
from host.check.drive import Sample
from host.check.result import CheckResult

WHEELS = ("right", "left")
R, L = 0, 1


@dataclass(frozen=True)
class Wiring:
    swap_motors: bool
    motor_sign: tuple[int, int]  # physical (right, left) motor: +1 turns forward on a positive duty
    swap_encoders: bool
    encoder_sign: tuple[int, int]  # encoder on physical (right, left) wheel: +1 counts up forward

    @property
    def defects(self) -> list[tuple[str, str]]:
        """(what is wrong, the fix) for each defect."""
        out = []
        if self.swap_motors:
            out.append(("the right output drives the LEFT motor (motor connectors crossed)",
                        "swap the two motors' connectors at the driver"))
        for w in (R, L):
            if self.motor_sign[w] < 0:
                out.append((f"the {WHEELS[w]} motor turns backwards (its leads are swapped)",
                            f"swap the {WHEELS[w]} motor's two leads"))
        if self.swap_encoders:
            out.append(("the right encoder input reads the LEFT wheel (encoder connectors crossed)",
                        "swap the two encoders' connectors"))
        for w in (R, L):
            if self.encoder_sign[w] < 0:
                out.append((f"the {WHEELS[w]} encoder counts backwards",
                            f"swap the {WHEELS[w]} encoder's A and B wires"))
        return out

    def predict(self, command: int) -> tuple[int, int, int]:
        """(encoder_right sign, encoder_left sign, gyro z sign) for a positive duty on ``command``."""
        wheel = (1 - command) if self.swap_motors else command
        turn = self.motor_sign[wheel]
        gyro = turn if wheel == R else -turn
        channel = (1 - wheel) if self.swap_encoders else wheel
        enc = [0, 0]
        enc[channel] = turn * self.encoder_sign[wheel]
        return enc[R], enc[L], gyro


ALL_WIRINGS = [Wiring(sm, (a, b), se, (c, d))
               for sm, a, b, se, c, d in itertools.product((False, True), (1, -1), (1, -1),
                                                           (False, True), (1, -1), (1, -1))]


def diagnose(observed: tuple[tuple[int, int, int], tuple[int, int, int]]) -> list[Wiring]:
    """The wirings with the fewest defects that predict both spins' signs (empty: none does)."""
    fits = [w for w in ALL_WIRINGS if (w.predict(R), w.predict(L)) == observed]
    if not fits:
        return []
    least = min(len(w.defects) for w in fits)
    return [w for w in fits if len(w.defects) == least]


def _sign(x: float, threshold: float) -> int:
    return 0 if abs(x) < threshold else (1 if x > 0 else -1)


def _spin(ctx: CheckContext, robot: int, wheel: str,
          up: tuple[float, float, float]) -> tuple[int, int, float] | None:
    """(Δ encoder_right, Δ encoder_left, mean gyro z) of one spin, from the last sample before it
    to the last of its settling; None when a part had no sample."""
    log = ctx.log(robot)
    before = log.in_phase("rest" if wheel == "right" else "settle.right")
    spin: list[Sample] = log.in_phase(f"spin.{wheel}")
    after = log.in_phase(f"settle.{wheel}")
    if not before or not spin or not after:
        return None
    b, a = before[-1], after[-1]
    return a.enc_right - b.enc_right, a.enc_left - b.enc_left, mean([yaw(s.gyro, up) for s in spin])


def up_axis(rest: list[Sample]) -> tuple[float, float, float]:
    """The unit vector, in board axes, that points up: the mean acceleration at rest."""
    acc = [mean([s.accel[k] for s in rest]) for k in range(3)]
    n = math.sqrt(sum(a * a for a in acc))
    return (0.0, 0.0, 1.0) if not n > 0 else (acc[0] / n, acc[1] / n, acc[2] / n)


def yaw(gyro: tuple[float, float, float], up: tuple[float, float, float]) -> float:
    """The yaw rate (about the vertical, positive counter-clockwise seen from above)."""
    return gyro[0] * up[0] + gyro[1] * up[1] + gyro[2] * up[2]


def check(ctx: CheckContext) -> list[CheckResult]:
    out: list[CheckResult] = []
    cfg = ctx.cfg
    for r in ctx.robots:
        rest = ctx.rest(r)
        up = up_axis(rest) if rest else (0.0, 0.0, 1.0)
        spins = {w: _spin(ctx, r, w, up) for w in WHEELS}
        if not rest or any(v is None for v in spins.values()):
            out.append(CheckResult(r, "wheels", False, "no TELEMETRY during a spin", "see the answers check"))
            continue
        bias = mean([yaw(s.gyro, up) for s in rest])
        observed: list[tuple[int, int, int]] = []
        texts = []
        trouble: list[tuple[str, str]] = []
        for w in WHEELS:
            d_r, d_l, rate = spins[w]  # type: ignore[misc]
            rate -= bias
            signs = (_sign(d_r, cfg.min_spin_ticks), _sign(d_l, cfg.min_spin_ticks),
                     _sign(rate, cfg.min_spin_rate))
            observed.append(signs)
            texts.append(f"{w} spin: encoder R {d_r:+d} L {d_l:+d}, yaw {rate:+.2f} rad/s")
            if signs == (0, 0, 0):
                trouble.append((f"the {w} wheel did not turn at duty {cfg.spin_duty:g}",
                                f"check the {w} motor's connection and the battery; raise checks.spin_duty "
                                "if the motor's dead zone is above it"))
            elif signs[2] == 0:
                trouble.append((f"the {w} spin moved an encoder but the gyro saw no yaw",
                                "check the IMU (mounting: z up; the imu checks)"))
            elif signs[0] == 0 and signs[1] == 0:
                trouble.append((f"the {w} spin turned the robot but no encoder counted",
                                "check the encoder of the wheel that turned (connector, supply)"))
            elif signs[0] != 0 and signs[1] != 0:
                trouble.append((f"the {w} spin moved both encoders",
                                "both wheels turned on one output: check the motor driver's wiring"))
        why = "; ".join(texts)
        if trouble:
            out.append(CheckResult(r, "wheels", False, f"{why}: " + "; ".join(t for t, _ in trouble),
                                   "; ".join(f for _, f in trouble)))
            continue
        fits = diagnose((observed[0], observed[1]))
        if not fits:
            out.append(CheckResult(r, "wheels", False, f"{why}: no wiring explains it",
                                   "check every motor and encoder connection"))
        elif not fits[0].defects:
            out.append(CheckResult(r, "wheels", True, why))
        else:
            named = " OR ".join("; ".join(d for d, _ in w.defects) for w in fits)
            fixes = " OR ".join("; ".join(f for _, f in w.defects) for w in fits)
            out.append(CheckResult(r, "wheels", False, f"{why}: {named}", fixes))
    return out
