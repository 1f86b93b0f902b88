"""The reduced wheel-speed dynamics M̄ η̇ + V̄ η = τ (docs/model.md §2), host side.

Order (right, left).  Scalars are returned as Python floats for the per-tick SMC.
"""

from __future__ import annotations

from dataclasses import dataclass

from host.control.config import RobotModelConfig


@dataclass(frozen=True)
class WheelDynamics:
    """M̄ = [[m11, m12], [m12, m11]]; V̄ η = cv φ̇ (ω_L, −ω_R) with φ̇ = r(ω_R − ω_L)/(2L)."""

    m11: float
    m12: float
    cv: float  # r² m_c d / (2L)
    rho: float  # r / (2L)

    @classmethod
    def from_config(cls, robot: RobotModelConfig) -> WheelDynamics:
        m = 2.0 * robot.m_w + robot.m_c
        inertia = robot.I_c + robot.m_c * robot.d**2 + 2.0 * robot.m_w * robot.L**2 + 2.0 * robot.I_m
        k = robot.r**2 / (4.0 * robot.L**2)
        ml2 = m * robot.L**2
        return cls(m11=k * (ml2 + inertia) + robot.I_w, m12=k * (ml2 - inertia),
                   cv=robot.r**2 * robot.m_c * robot.d / (2.0 * robot.L), rho=robot.r / (2.0 * robot.L))

    def mass_times(self, a_r: float, a_l: float) -> tuple[float, float]:
        """M̄ (a_r, a_l)."""
        return self.m11 * a_r + self.m12 * a_l, self.m12 * a_r + self.m11 * a_l

    def coriolis_times(self, w_r: float, w_l: float) -> tuple[float, float]:
        """V̄(φ̇) η at η = (w_r, w_l)."""
        g = self.cv * self.rho * (w_r - w_l)
        return g * w_l, -g * w_r
