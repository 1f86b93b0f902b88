"""Configuration of the collision-avoidance safety filter (``controller.safety``; docs/safety.md).

Every value is a [guess] for the reference robot and lives here, never as a constant in code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from host.estimation.config_dict import ConfigBase, require

#: the QP solvers the filter can use (docs/safety.md §4 measures them)
SOLVERS = ("closed_form", "daqp")


@dataclass(frozen=True)
class SafetyConfig(ConfigBase):
    """The safety filter between the SMC's duties and the COMMANDs (host.control.safety_filter)."""

    # opt-in (docs/safety.md §5): a filter acting on healthy robots, with the all-sensor FDI on a
    # bursty lossy link, still gives false alarms on the product path (hard spins the healthy-motor
    # twin does not model; tests/controller/test_safety_mission_lossy.py); on until fixed: no
    enabled: bool = False  # false: the SMC's duties go out unchanged, nothing is computed
    d_min: float = 0.20  # m, the smallest centre-to-centre distance of two robots the filter allows
    robot_radius: float = 0.08  # m, the physical footprint radius: centres closer than 2x this touch
    projection: float = 0.02  # m, ℓ: the controlled point lies this far ahead of the axle middle
    gamma: float = 4.0  # 1/s, barrier gain: an approach may go on at γ·(distance left) m/s
    max_speed: float = 0.35  # m/s, no robot's centre moves faster (r · motor.omega_max)
    response_time: float = 0.05  # s, the wheels' lag to a new command: d_min grows by max_speed × it
    max_age: float = 0.25  # s, the age inflation is capped here: a robot with no fresh command stops
    # by its failsafe (firmware failsafe_ms, 100 ms) and then stays put
    swerve: float = 1.0  # rad/s, an active robot's QP target turns away from its most binding neighbour
    # by this much on each wheel (to the right when it is dead ahead): no deadlock head-on; 0: off
    sensing_radius: float = 1.0  # m, robots farther than this are not considered
    x_min: float = -math.inf  # m, arena bounds on the robots' centres (±inf: unbounded)
    x_max: float = math.inf
    y_min: float = -math.inf
    y_max: float = math.inf
    solver: str = "daqp"  # daqp | closed_form (docs/safety.md §4 measures both)

    def __post_init__(self) -> None:
        for name in ("d_min", "robot_radius", "projection", "gamma", "max_speed", "sensing_radius"):
            require(getattr(self, name) > 0, f"safety.{name}", "must be > 0")
        for name in ("response_time", "max_age", "swerve"):
            require(getattr(self, name) >= 0, f"safety.{name}", "must be >= 0")
        require(self.d_min >= 2 * self.robot_radius, "safety.d_min",
                f"must be at least the robots' radius sum 2 x robot_radius = {2 * self.robot_radius:g} m "
                "(a smaller d_min lets robots touch)")
        require(self.sensing_radius > self.d_min, "safety.sensing_radius", "must exceed d_min")
        require(self.x_min < self.x_max, "safety.x_min", "must be below safety.x_max")
        require(self.y_min < self.y_max, "safety.y_min", "must be below safety.y_max")
        require(self.solver in SOLVERS, "safety.solver", f"must be one of {', '.join(SOLVERS)}")

    @property
    def has_arena(self) -> bool:
        return any(math.isfinite(v) for v in (self.x_min, self.x_max, self.y_min, self.y_max))
