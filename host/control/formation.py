"""Formation offsets and each robot's own reference from the team path.

A formation slot is an offset (forward, left) in the path frame.  Robot i's reference point is
p_i(s) = p(s) + R(ψ(s)) o_i; its reference heading is the direction of dp_i/ds (a differential-drive
robot must drive along its own path), its reference speed |dp_i/ds|·ṡ and its turn rate dφ_i/ds·ṡ,
all in closed form from the path's derivatives.

Pre-planned formations (docs/model.md §8): ``plans[n−1]`` holds the n slots used when n robots remain;
the remaining robots take the slots in increasing id order, so after robot 2 is excluded from
[1, 2, 3, 4] robot 3 moves to the second slot, and so on.  Without explicit plans, n robots sit on
a regular polygon of radius ``radius`` with slot 0 ahead of the team centre.  When the set of
members changes, every robot blends from its old to its new offset over ``transition_time``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from host.control.trajectory import TeamPath
from host.estimation.config_dict import ConfigBase, require


@dataclass(frozen=True)
class FormationConfig(ConfigBase):
    radius: float = 0.3  # m, default polygon radius
    plans: tuple[tuple[tuple[float, float], ...], ...] = ()  # plans[n-1]: n (forward, left) slots
    transition_time: float = 3.0  # s of blending between formations

    def __post_init__(self) -> None:
        require(self.radius >= 0, "formation.radius", "must be >= 0")
        require(self.transition_time >= 0, "formation.transition_time", "must be >= 0")
        for k, plan in enumerate(self.plans):
            require(len(plan) == k + 1, f"formation.plans[{k}]", f"must hold {k + 1} slots, has {len(plan)}")

    def slots(self, n: int) -> tuple[tuple[float, float], ...]:
        if 1 <= n <= len(self.plans):
            return self.plans[n - 1]
        if n == 1:
            return ((0.0, 0.0),)
        step = 2 * math.pi / n
        return tuple((self.radius * math.cos(step * k), self.radius * math.sin(step * k)) for k in range(n))


def assign_offset(cfg: FormationConfig, members: Sequence[int], robot: int) -> tuple[float, float]:
    """Offset of robot among members (ids, any order; robot must be one of them)."""
    order = sorted(members)
    return cfg.slots(len(order))[order.index(robot)]


@dataclass(slots=True)
class RobotReference:
    x: float
    y: float
    phi: float
    v: float  # m/s (already time-scaled)
    omega: float  # rad/s (already time-scaled)


def robot_reference(path: TeamPath, s: float, rate: float, offset: tuple[float, float]) -> RobotReference:
    """The reference of the robot with this offset at path parameter s moving at ds/dt = rate.

    With q = R(ψ) o:  p_i = p + q,  p_i' = p' + ψ' J q,  p_i'' = p'' + ψ'' J q − ψ'² q  (J = 90° turn),
    φ_i = atan2(p_i'),  dφ_i/ds = (p_i' × p_i'') / |p_i'|².
    """
    p = path.sample(s)
    fwd, left = offset
    c, sn = math.cos(p.psi), math.sin(p.psi)
    qx, qy = c * fwd - sn * left, sn * fwd + c * left
    x, y = p.x + qx, p.y + qy
    w1, w2 = p.psi_rate, p.psi_acc
    dx, dy = p.dx - w1 * qy, p.dy + w1 * qx
    n2 = dx * dx + dy * dy
    if n2 < 1e-18:  # the path has ended (or stands still): hold the path heading
        return RobotReference(x, y, p.psi, 0.0, 0.0)
    ddx = p.ddx - w2 * qy - w1 * w1 * qx
    ddy = p.ddy + w2 * qx - w1 * w1 * qy
    return RobotReference(x, y, math.atan2(dy, dx), math.sqrt(n2) * rate, (dx * ddy - dy * ddx) / n2 * rate)
