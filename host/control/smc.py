"""Distributed sliding-mode control of one robot's wheel speeds (MODEL.md §7).

    e_i = η_out,i − η_υ,i                         wheel-speed tracking error, (2,)
    γ_i = Σ_j a_ij (e_i − e_j)                    neighbourhood error (neighbours' e_j from messages)
    s_i = C e_i + λ ∫ e_i dt,   S_i = s_i + β ∫ γ_i dt
    τ_i = V̄ η_out,i + M̄ [ η̇_υ,i − C⁻¹(λ e_i + β γ_i + K sat(S_i / Φ)) ],   |τ| ≤ tau_limit
    duty = inverse motor model(τ, ω, θ̂)            (host.control.motor_model.duty_for_torque)

η̇_υ is the backward difference of the reference over the tick (zero on the first tick).  With
``compensate_effectiveness`` the inverse motor model divides the drive by θ̂ of the isolated wheel
(active fault compensation); with ``anti_windup`` a wheel's integrals are held while its duty is
saturated.  Scalars are Python floats: this runs once per robot per tick.
"""

from __future__ import annotations

from dataclasses import dataclass

from host.control.config import MotorModelConfig, SmcConfig
from host.control.dynamics import WheelDynamics
from host.control.motor_model import duty_for_torque


def sat(x: float) -> float:
    return -1.0 if x < -1.0 else 1.0 if x > 1.0 else x


@dataclass
class SmcOutput:
    duty: tuple[float, float]  # (right, left) in [−1, 1]
    torque: tuple[float, float]  # N·m, after the limit
    surface: tuple[float, float]  # S_i


class DistributedSmc:
    """One robot's SMC state (integrals and the previous reference)."""

    def __init__(self, cfg: SmcConfig, dyn: WheelDynamics, motor: MotorModelConfig) -> None:
        self.cfg = cfg
        self.dyn = dyn
        self.motor = motor
        self.int_e = [0.0, 0.0]
        self.int_g = [0.0, 0.0]
        self.prev_ref: tuple[float, float] | None = None

    def reset(self) -> None:
        self.int_e = [0.0, 0.0]
        self.int_g = [0.0, 0.0]
        self.prev_ref = None

    def step(self, eta_out: tuple[float, float], eta_ref: tuple[float, float], e: tuple[float, float],
             gamma: tuple[float, float], theta: tuple[float, float], dt: float) -> SmcOutput:
        """One tick; theta (θ̂_R, θ̂_L) is used only with compensate_effectiveness."""
        c = self.cfg
        if self.prev_ref is None:
            ref_dot = (0.0, 0.0)
        else:
            ref_dot = ((eta_ref[0] - self.prev_ref[0]) / dt, (eta_ref[1] - self.prev_ref[1]) / dt)
        self.prev_ref = eta_ref
        old_e, old_g = list(self.int_e), list(self.int_g)
        acc = [0.0, 0.0]
        surf = [0.0, 0.0]
        for m in range(2):
            self.int_e[m] += e[m] * dt
            self.int_g[m] += gamma[m] * dt
            surf[m] = c.C * e[m] + c.lam * self.int_e[m] + c.beta * self.int_g[m]
            acc[m] = ref_dot[m] - (c.lam * e[m] + c.beta * gamma[m] + c.K * sat(surf[m] / c.phi)) / c.C
        ma, mb = self.dyn.mass_times(acc[0], acc[1])
        va, vb = self.dyn.coriolis_times(eta_out[0], eta_out[1])
        lim = c.tau_limit
        tau = (min(max(va + ma, -lim), lim), min(max(vb + mb, -lim), lim))
        duty = [0.0, 0.0]
        for m in range(2):
            th = max(theta[m], c.theta_min) if c.compensate_effectiveness else 1.0
            duty[m] = duty_for_torque(tau[m], eta_out[m], self.motor, min(th, 1.0), eta_ref[m])
            if c.anti_windup and abs(duty[m]) >= 1.0:
                self.int_e[m], self.int_g[m] = old_e[m], old_g[m]
        return SmcOutput((duty[0], duty[1]), tau, (surf[0], surf[1]))
