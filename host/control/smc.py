"""Distributed sliding-mode control of one robot's wheel speeds (docs/model.md §7).

    e_i = η_out,i − η_υ,i                         wheel-speed tracking error, (2,)
    γ_i = Σ_j a_ij (e_i − e_j)                    neighbourhood error (neighbours' e_j from messages)
    s_i = C e_i + λ ∫ e_i dt,   S_i = s_i + β ∫ γ_i dt
    τ_i = V̄ η_out,i + M̄ [ η̇_υ,i − C⁻¹(λ e_i + β γ_i + K sat(S_i / Φ)) ],   |τ| ≤ tau_limit
    duty = inverse motor model(τ, ω, θ̂)            (host.control.motor_model.duty_for_torque)

The inverse motor model is the lab's nominal motor, or, for a calibrated robot (``wheels``, from
``daftc calibrate``), each wheel's own: duty_w = (τ_w + D_w ω_w + c_w sgn ω_w) / ((g_w V / v_ref) θ̂_w).

η̇_υ is the backward difference of the reference over the tick (zero on the first tick).  With
``compensate_effectiveness`` the inverse motor model divides the drive by θ̂ of the isolated wheel
(active fault compensation); with ``anti_windup`` a wheel's integrals are held while its duty is
saturated.  With ``bounds`` (the duty rate limit, :func:`duty_bounds`: a wheel's duty moves by at
most ``max_duty_step`` per tick, braking to 0 excepted) each duty is clamped to its wheel's
interval, and a clamped wheel's integrals are held as when saturated.  Scalars are Python floats:
this runs once per robot per tick.
"""

from __future__ import annotations

from dataclasses import dataclass

from host.control.config import MotorModelConfig, SmcConfig
from host.control.dynamics import WheelDynamics
from host.control.motor_model import WheelParams, duty_for_torque


def sat(x: float) -> float:
    return -1.0 if x < -1.0 else 1.0 if x > 1.0 else x


Bounds = tuple[tuple[float, float], tuple[float, float]]  # ((lo, hi) right, (lo, hi) left), duty fractions


def duty_bounds(last: tuple[int, int], max_step: int, steps: int) -> Bounds | None:
    """The duty interval each wheel may take this tick, as fractions: from the last COMMAND duty d
    (an integer in −steps..steps; (right, left)) at most ``max_step`` away, except that braking
    towards 0 is never limited (stopping must stay immediate, as the failsafe and E-STOP are):
    [min(0, d − max_step), max(0, d + max_step)].  None when the limit cannot bind
    (``max_step`` ≥ 2·steps)."""
    if max_step >= 2 * steps:
        return None

    def one(d: int) -> tuple[float, float]:
        return max(min(0, d - max_step), -steps) / steps, min(max(0, d + max_step), steps) / steps

    return one(last[0]), one(last[1])


@dataclass(slots=True)
class SmcOutput:
    duty: tuple[float, float]  # (right, left) in [−1, 1]
    torque: tuple[float, float]  # N·m, after the limit
    surface: tuple[float, float]  # S_i


class DistributedSmc:
    """One robot's SMC state (integrals and the previous reference)."""

    def __init__(self, cfg: SmcConfig, dyn: WheelDynamics, motor: MotorModelConfig,
                 wheels: WheelParams | None = None) -> None:
        self.cfg = cfg
        self.dyn = dyn
        self.motor = motor
        self.wheels = wheels  # the robot's calibrated wheels (None: the nominal motor for both)
        self.int_e = [0.0, 0.0]
        self.int_g = [0.0, 0.0]
        self.prev_ref: tuple[float, float] | None = None

    def reset(self) -> None:
        self.int_e = [0.0, 0.0]
        self.int_g = [0.0, 0.0]
        self.prev_ref = None

    def step(self, eta_out: tuple[float, float], eta_ref: tuple[float, float], e: tuple[float, float],
             gamma: tuple[float, float], theta: tuple[float, float], dt: float,
             supply: float | None = None, bounds: Bounds | None = None) -> SmcOutput:
        """One tick; theta (θ̂_R, θ̂_L) is used only with compensate_effectiveness; supply is the
        battery voltage for the inverse motor model (None: nominal); bounds the duty rate limit
        (None: none)."""
        c = self.cfg
        prev = self.prev_ref
        self.prev_ref = eta_ref
        rd0, rd1 = (0.0, 0.0) if prev is None else ((eta_ref[0] - prev[0]) / dt, (eta_ref[1] - prev[1]) / dt)
        e0, e1 = e
        g0, g1 = gamma
        ie, ig = self.int_e, self.int_g
        ie0, ie1, ig0, ig1 = ie[0] + e0 * dt, ie[1] + e1 * dt, ig[0] + g0 * dt, ig[1] + g1 * dt
        s0 = c.C * e0 + c.lam * ie0 + c.beta * ig0
        s1 = c.C * e1 + c.lam * ie1 + c.beta * ig1
        a0 = rd0 - (c.lam * e0 + c.beta * g0 + c.K * sat(s0 / c.phi)) / c.C
        a1 = rd1 - (c.lam * e1 + c.beta * g1 + c.K * sat(s1 / c.phi)) / c.C
        dyn = self.dyn
        w0, w1 = eta_out
        gv = dyn.cv * dyn.rho * (w0 - w1)  # V̄ η = gv (ω_L, −ω_R)
        lim = c.tau_limit
        t0 = gv * w1 + dyn.m11 * a0 + dyn.m12 * a1
        t1 = -gv * w0 + dyn.m12 * a0 + dyn.m11 * a1
        t0 = -lim if t0 < -lim else lim if t0 > lim else t0
        t1 = -lim if t1 < -lim else lim if t1 > lim else t1
        if c.compensate_effectiveness:
            th0 = min(max(theta[0], c.theta_min), 1.0)
            th1 = min(max(theta[1], c.theta_min), 1.0)
        else:
            th0 = th1 = 1.0
        wh = self.wheels
        d0 = duty_for_torque(t0, w0, self.motor, th0, eta_ref[0], supply, None if wh is None else wh.right)
        d1 = duty_for_torque(t1, w1, self.motor, th1, eta_ref[1], supply, None if wh is None else wh.left)
        held0, held1 = abs(d0) >= 1.0, abs(d1) >= 1.0
        if bounds is not None:  # the rate limit: clamp, and count a clamped wheel as saturated
            (lo0, hi0), (lo1, hi1) = bounds
            if d0 < lo0 or d0 > hi0:
                d0, held0 = (lo0 if d0 < lo0 else hi0), True
            if d1 < lo1 or d1 > hi1:
                d1, held1 = (lo1 if d1 < lo1 else hi1), True
        if c.anti_windup:  # hold a saturated wheel's integrals
            if held0:
                ie0, ig0 = ie[0], ig[0]
            if held1:
                ie1, ig1 = ie[1], ig[1]
        self.int_e = [ie0, ie1]
        self.int_g = [ig0, ig1]
        return SmcOutput((d0, d1), (t0, t1), (s0, s1))
