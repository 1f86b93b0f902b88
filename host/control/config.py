"""Configuration of the reference, tracker and distributed SMC (docs/model.md §1-2, §7).

Defaults are docs/model.md's values; [guess] values live here so a real robot can override them
(``ControlConfig.from_dict(mapping)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from host.estimation.config_dict import ConfigBase, require


@dataclass(frozen=True)
class MotorModelConfig(ConfigBase):
    """The host's model of one DC gear motor referred to the wheel [guess; docs/model.md §2, §10]."""

    v_supply: float = 6.0  # V at duty 1
    k_e: float = 0.5614  # back-EMF constant, V·s/rad
    k_t: float = 0.5614  # torque constant, N·m/A
    r_a: float = 22.456  # winding resistance, Ω
    b_viscous: float = 1.0e-4  # N·m·s/rad
    tau_coulomb: float = 2.0e-3  # N·m
    tau_max: float = 0.15  # N·m
    omega_max: float = 10.47  # rad/s
    battery_filter_time: float = 0.5  # s, time constant of the low-pass on the reported battery voltage

    def __post_init__(self) -> None:
        for name in ("v_supply", "k_e", "k_t", "r_a", "tau_max", "omega_max", "battery_filter_time"):
            require(getattr(self, name) > 0, f"motor.{name}", "must be > 0")
        for name in ("b_viscous", "tau_coulomb"):
            require(getattr(self, name) >= 0, f"motor.{name}", "must be >= 0")

    @property
    def drive_gain(self) -> float:
        """Torque per unit duty at standstill before friction, k_t v_supply / r_a (N·m)."""
        return self.k_t * self.v_supply / self.r_a

    @property
    def damping(self) -> float:
        """k_t k_e / r_a + b (N·m·s/rad)."""
        return self.k_t * self.k_e / self.r_a + self.b_viscous


@dataclass(frozen=True)
class RobotModelConfig(ConfigBase):
    """Geometry and inertia of a robot [guess except r; docs/model.md §2]."""

    r: float = 0.033  # wheel radius, m
    L: float = 0.07  # half axle length, m
    d: float = 0.02  # centre of mass ahead of the axle, m
    m_c: float = 0.80
    m_w: float = 0.05
    I_c: float = 3.79e-3
    I_w: float = 2.72e-5
    I_m: float = 1.64e-5
    motor: MotorModelConfig = field(default_factory=MotorModelConfig)

    def __post_init__(self) -> None:
        for name in ("r", "L", "m_c", "m_w", "I_c", "I_w"):
            require(getattr(self, name) > 0, f"robot.{name}", "must be > 0")
        for name in ("d", "I_m"):
            require(getattr(self, name) >= 0, f"robot.{name}", "must be >= 0")


@dataclass(frozen=True)
class TrackerConfig(ConfigBase):
    """Kanayama tracker gains [guess] and wheel-speed limit for the inverse kinematics."""

    k_x: float = 3.0  # 1/s
    k_y: float = 40.0  # 1/m^2
    k_phi: float = 12.0  # 1/m
    v_max: float = 0.30  # m/s, forward speed limit of the tracker
    wheel_speed_limit: float = 9.5  # rad/s, |ω_R|, |ω_L| ≤ this (both scaled together to keep curvature)

    def __post_init__(self) -> None:
        for name in ("k_x", "k_y", "k_phi", "v_max", "wheel_speed_limit"):
            require(getattr(self, name) > 0, f"tracker.{name}", "must be > 0")


@dataclass(frozen=True)
class SmcConfig(ConfigBase):
    """Distributed sliding-mode control gains (docs/model.md §7) [guess]."""

    C: float = 1.0
    lam: float = 5.0  # λ
    beta: float = 2.0  # β
    K: float = 20.0
    phi: float = 0.5  # Φ, boundary layer
    tau_limit: float = 0.15  # |τ| ≤ this, N·m
    compensate_effectiveness: bool = True  # divide the drive by θ̂ of the isolated wheel (active FTC)
    theta_min: float = 0.2  # θ̂ used for compensation is at least this
    anti_windup: bool = True  # hold the integrals while a duty is saturated

    def __post_init__(self) -> None:
        for name in ("C", "lam", "K", "phi", "tau_limit", "theta_min"):
            require(getattr(self, name) > 0, f"smc.{name}", "must be > 0")
        require(self.beta >= 0, "smc.beta", "must be >= 0")
        require(self.theta_min <= 1, "smc.theta_min", "must be <= 1")
