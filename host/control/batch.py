"""The control law of B robots at once (struct of arrays): reference, tracker, SMC, duty limits.

The same arithmetic as the scalar modules (host.control.formation.robot_reference,
host.control.tracker, host.control.smc.DistributedSmc, host.control.motor_model.duty_for_torque
and quantise_duty), operation for operation and in the same order, on numpy arrays of shape (B,)
(one entry per robot): IEEE-754 gives the same floats, so the batched agents
(host.team.batch) reproduce the per-agent ones bit for bit (tests/controller/test_batch_equivalence.py).
Branches of the scalar code become ``np.where`` over both outcomes, and the transcendental functions
are numpy's, which agree with the C library's (``math``) on the platforms tested; the IEEE remainder,
which numpy lacks, is :func:`ieee_remainder`.  Each robot's row uses only that robot's inputs.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from host.control.config import MotorModelConfig, SmcConfig, TrackerConfig
from host.control.dynamics import WheelDynamics
from host.control.motor_model import DUTY_STEPS, WheelParams

TWO_PI = 2 * math.pi


def ieee_remainder(x: np.ndarray, y: float) -> np.ndarray:
    """``math.remainder(x, y)`` elementwise for x (B,) and a finite y > 0: x − n·y, n the integer
    nearest x / y (ties to even), computed exactly as CPython does (fmod, then the half-way rule)."""
    ax = np.abs(x)
    m = np.fmod(ax, y)  # exact
    c = y - m
    r = np.where(m < c, m, -c)
    tie = m == c
    if tie.any():  # the half-way case: the even multiple
        r = np.where(tie, m - 2.0 * np.fmod(0.5 * (ax - m), y), r)
    return np.copysign(1.0, x) * r


@dataclass(slots=True)
class References:
    """Each robot's reference (host.control.formation.RobotReference as arrays), each (B,)."""

    x: np.ndarray
    y: np.ndarray
    phi: np.ndarray
    v: np.ndarray  # m/s, time-scaled
    omega: np.ndarray  # rad/s, time-scaled


def references(p: PathArrays, rate: np.ndarray, fwd: np.ndarray, left: np.ndarray) -> References:
    """:func:`host.control.formation.robot_reference` for B robots: path samples ``p`` (each field a
    float shared by all rows, or (B,)), path rates ``rate`` (B,), offsets ``fwd``, ``left`` (B,)."""
    c, sn = p.cos_psi, p.sin_psi
    qx, qy = c * fwd - sn * left, sn * fwd + c * left
    x, y = p.x + qx, p.y + qy
    w1, w2 = p.psi_rate, p.psi_acc
    dx, dy = p.dx - w1 * qy, p.dy + w1 * qx
    n2 = dx * dx + dy * dy
    ddx = p.ddx - w2 * qy - w1 * w1 * qx
    ddy = p.ddy + w2 * qx - w1 * w1 * qy
    moving = ~(n2 < 1e-18)  # else the path has ended (or stands still): hold the path heading
    if moving.all():
        return References(x, y, np.arctan2(dy, dx), np.sqrt(n2) * rate, (dx * ddy - dy * ddx) / n2 * rate)
    safe = np.where(moving, n2, 1.0)
    return References(x, y, np.where(moving, np.arctan2(dy, dx), p.psi),
                      np.where(moving, np.sqrt(n2) * rate, 0.0),
                      np.where(moving, (dx * ddy - dy * ddx) / safe * rate, 0.0))


@dataclass(slots=True)
class PathArrays:
    """Path samples (host.control.trajectory.PathSample) for B robots: floats when every robot's
    path clock reads the same s (the normal case), else arrays of shape (B,)."""

    x: float | np.ndarray
    y: float | np.ndarray
    dx: float | np.ndarray
    dy: float | np.ndarray
    ddx: float | np.ndarray
    ddy: float | np.ndarray
    psi: float | np.ndarray
    psi_rate: float | np.ndarray
    psi_acc: float | np.ndarray
    cos_psi: float | np.ndarray
    sin_psi: float | np.ndarray


def kanayama(ref: References, x: np.ndarray, y: np.ndarray, phi: np.ndarray, cfg: TrackerConfig
             ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`host.control.tracker.kanayama` for B robots: (v, ω), each (B,), from poses (B,) each."""
    dx, dy = ref.x - x, ref.y - y
    c, s = np.cos(phi), np.sin(phi)
    ex = c * dx + s * dy
    ey = -s * dx + c * dy
    ephi = ieee_remainder(ref.phi - phi, TWO_PI)
    v = ref.v * np.cos(ephi) + cfg.k_x * ex
    w = ref.omega + ref.v * (cfg.k_y * ey + cfg.k_phi * np.sin(ephi))
    v = np.minimum(np.maximum(v, -cfg.v_max), cfg.v_max)
    return v, w


def wheel_speeds(v: np.ndarray, w: np.ndarray, r: float, L: float, limit: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`host.control.tracker.wheel_speeds` for B robots: (ω_R, ω_L), each (B,)."""
    wr, wl = (v + L * w) / r, (v - L * w) / r
    peak = np.maximum(np.abs(wr), np.abs(wl))
    over = peak > limit
    if over.any():
        k = limit / np.where(over, peak, 1.0)
        wr, wl = np.where(over, wr * k, wr), np.where(over, wl * k, wl)
    return wr, wl


def duty_for_torque(tau: np.ndarray, omega: np.ndarray, motor: MotorModelConfig, theta: np.ndarray,
                    direction_hint: np.ndarray, supply: np.ndarray, wheel: np.ndarray | None = None
                    ) -> np.ndarray:
    """:func:`host.control.motor_model.duty_for_torque` for B wheels, all arguments (B,) but
    ``motor``; supply is each wheel's battery voltage (V).  wheel (B, 4) is each wheel's inverse
    model (:func:`wheel_table`'s columns; None: the nominal ``motor`` for all)."""
    sgn = np.where(omega != 0.0, np.copysign(1.0, omega),
                   np.where(direction_hint != 0.0, np.copysign(1.0, direction_hint), 0.0))
    if wheel is None:
        needed = tau + motor.damping * omega + motor.tau_coulomb * sgn
        gain = motor.k_t * supply / motor.r_a
    else:
        needed = tau + wheel[..., 2] * omega + wheel[..., 3] * sgn
        gain = wheel[..., 0] * supply / wheel[..., 1]
    duty = needed / (gain * theta)
    return np.minimum(np.maximum(duty, -1.0), 1.0)


def duty_bounds(last: np.ndarray, max_step: int, steps: int = DUTY_STEPS
                ) -> tuple[np.ndarray, np.ndarray] | None:
    """:func:`host.control.smc.duty_bounds` for B robots: from the last COMMAND duties ``last``
    (B, 2) integers, the (lo, hi) duty fractions, each (B, 2); None when the limit cannot bind."""
    if max_step >= 2 * steps:
        return None
    lo = np.maximum(np.minimum(0, last - max_step), -steps) / steps
    hi = np.minimum(np.maximum(0, last + max_step), steps) / steps
    return lo, hi


def quantise_duty(duty: np.ndarray) -> np.ndarray:
    """:func:`host.control.motor_model.quantise_duty` elementwise: fractions → integers (int64)."""
    q = np.rint(duty * DUTY_STEPS)  # clipped by maximum/minimum: np.clip's value, at a third of its cost
    np.maximum(q, -DUTY_STEPS, out=q)
    np.minimum(q, DUTY_STEPS, out=q)
    return q.astype(np.int64)


def wheel_table(n: int, motor: MotorModelConfig, wheels: Sequence[WheelParams | None] | None = None
                ) -> np.ndarray:
    """The inverse motor model of B robots' wheels, (B, 2, 4) [robot, (right, left), column]: the
    columns (gain numerator, gain denominator, damping, Coulomb friction), the drive gain being
    numerator · V / denominator.  A nominal wheel is (k_t, r_a, damping, tau_coulomb), the floats
    the scalar model uses; a calibrated one (host.control.motor_model.WheelMotor) is (drive_gain,
    v_ref, damping, tau_coulomb).  wheels (B,) the robots' WheelParams, None for a nominal robot."""
    table = np.empty((n, 2, 4))
    table[...] = (motor.k_t, motor.r_a, motor.damping, motor.tau_coulomb)
    for k, wp in enumerate(wheels or ()):
        if wp is not None:
            for j, w in enumerate((wp.right, wp.left)):
                table[k, j] = (w.drive_gain, w.v_ref, w.damping, w.tau_coulomb)
    return table


@dataclass(slots=True)
class SmcBatchOutput:
    duty: np.ndarray  # (N, 2) (right, left) in [−1, 1]
    torque: np.ndarray  # (N, 2) N·m, after the limit


class SmcBank:
    """The SMC state of B robots (host.control.smc.DistributedSmc as arrays): the integrals of e
    and γ, (B, 2) each, and the previous wheel-speed reference (B, 2) with whether there is one (B,);
    the inverse motor model of every wheel, ``wheel`` (B, 2, 4) (:func:`wheel_table`), and
    ``calibrated`` whether any robot has its own (else the nominal arithmetic runs)."""

    def __init__(self, n: int, cfg: SmcConfig, dyn: WheelDynamics, motor: MotorModelConfig,
                 wheels: Sequence[WheelParams | None] | None = None) -> None:
        self.cfg = cfg
        self.dyn = dyn
        self.motor = motor
        self.wheel = wheel_table(n, motor, wheels)
        self.calibrated = any(w is not None for w in wheels or ())
        self.int_e = np.zeros((n, 2))
        self.int_g = np.zeros((n, 2))
        self.prev_ref = np.zeros((n, 2))
        self.has_prev = np.zeros(n, dtype=bool)

    def reset(self, row: int) -> None:
        self.int_e[row] = 0.0
        self.int_g[row] = 0.0
        self.prev_ref[row] = 0.0
        self.has_prev[row] = False

    def step(self, rows: np.ndarray | slice, eta_out: np.ndarray, eta_ref: np.ndarray, e: np.ndarray,
             gamma: np.ndarray, theta: np.ndarray, dt: float, supply: np.ndarray,
             bounds: tuple[np.ndarray, np.ndarray] | None) -> SmcBatchOutput:
        """:meth:`host.control.smc.DistributedSmc.step` for the robots ``rows`` (N of them); every
        array argument is (N, 2) but supply (N,) (V); bounds the rate limit's (lo, hi), each (N, 2)."""
        c = self.cfg
        rd = np.where(self.has_prev[rows][:, None], (eta_ref - self.prev_ref[rows]) / dt, 0.0)
        self.prev_ref[rows] = eta_ref
        self.has_prev[rows] = True
        ie_old, ig_old = self.int_e[rows], self.int_g[rows]
        ie = ie_old + e * dt
        ig = ig_old + gamma * dt
        s = c.C * e + c.lam * ie + c.beta * ig
        a = rd - (c.lam * e + c.beta * gamma + c.K * np.minimum(np.maximum(s / c.phi, -1.0), 1.0)) / c.C
        dyn = self.dyn
        w0, w1 = eta_out[:, 0], eta_out[:, 1]
        a0, a1 = a[:, 0], a[:, 1]
        gv = dyn.cv * dyn.rho * (w0 - w1)
        lim = c.tau_limit
        torque = np.empty_like(a)
        torque[:, 0] = gv * w1 + dyn.m11 * a0 + dyn.m12 * a1
        torque[:, 1] = -gv * w0 + dyn.m12 * a0 + dyn.m11 * a1
        torque = np.minimum(np.maximum(torque, -lim), lim)
        if c.compensate_effectiveness:
            th = np.minimum(np.maximum(theta, c.theta_min), 1.0)
        else:
            th = np.ones_like(theta)
        supply2 = supply[:, None]
        duty = duty_for_torque(torque, eta_out, self.motor, th, eta_ref, supply2,
                               self.wheel[rows] if self.calibrated else None)
        held = np.abs(duty) >= 1.0
        if bounds is not None:  # the rate limit: clamp, and count a clamped wheel as saturated
            lo, hi = bounds
            below, above = duty < lo, duty > hi
            duty = np.where(below, lo, np.where(above, hi, duty))
            held = held | below | above
        if c.anti_windup:  # hold a saturated wheel's integrals
            ie = np.where(held, ie_old, ie)
            ig = np.where(held, ig_old, ig)
        self.int_e[rows] = ie
        self.int_g[rows] = ig
        return SmcBatchOutput(duty, torque)
