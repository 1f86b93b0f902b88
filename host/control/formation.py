"""Formation offsets and each robot's own reference from the team path.

A formation slot is an offset (forward, left) in the path frame.  Robot i's reference point is
p_i(s) = p(s) + R(ψ(s)) o_i; its reference heading is the direction of dp_i/ds (a differential-drive
robot must drive along its own path), its reference speed |dp_i/ds|·ṡ and its turn rate dφ_i/ds·ṡ,
dφ_i/ds from a central difference of φ_i over ±h nominal seconds.

Pre-planned formations (MODEL.md §8): ``plans[n−1]`` holds the n slots used when n robots remain;
the remaining robots take the slots in increasing id order, so after robot 2 is excluded from
[1, 2, 3, 4] robot 3 moves to the second slot, and so on.  Without explicit plans, n robots sit on
a regular polygon of radius ``radius`` with slot 0 ahead of the team centre.  When the set of
members changes, every robot blends from its old to its new offset over ``transition_time``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from host.control.trajectory import PathSample, TeamPath
from host.estimation.config_dict import ConfigBase, require


@dataclass(frozen=True)
class FormationConfig(ConfigBase):
    radius: float = 0.3  # m, default polygon radius
    plans: tuple[tuple[tuple[float, float], ...], ...] = ()  # plans[n-1]: n (forward, left) slots
    transition_time: float = 3.0  # s of blending between formations
    heading_step: float = 0.01  # h, nominal seconds, for dφ_i/ds

    def __post_init__(self) -> None:
        require(self.radius >= 0, "formation.radius", "must be >= 0")
        require(self.transition_time >= 0, "formation.transition_time", "must be >= 0")
        require(self.heading_step > 0, "formation.heading_step", "must be > 0")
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


@dataclass(frozen=True)
class RobotReference:
    x: float
    y: float
    phi: float
    v: float  # m/s (already time-scaled)
    omega: float  # rad/s (already time-scaled)


def _offset_point(p: PathSample, fwd: float, left: float) -> tuple[float, float, float, float]:
    c, s = math.cos(p.psi), math.sin(p.psi)
    ox, oy = c * fwd - s * left, s * fwd + c * left  # R(ψ) o
    x, y = p.x + ox, p.y + oy
    dx, dy = p.dx - p.psi_rate * oy, p.dy + p.psi_rate * ox  # dp + ψ' J R(ψ) o
    return x, y, dx, dy


def robot_reference(path: TeamPath, s: float, rate: float, offset: tuple[float, float],
                    h: float) -> RobotReference:
    """The reference of the robot with this offset at path parameter s moving at ds/dt = rate."""
    fwd, left = offset
    x, y, dx, dy = _offset_point(path.sample(s), fwd, left)
    speed = math.hypot(dx, dy)
    if speed < 1e-9:  # the path has ended (or stands still): hold the path heading
        return RobotReference(x, y, path.sample(s).psi, 0.0, 0.0)
    phi = math.atan2(dy, dx)
    _, _, dxa, dya = _offset_point(path.sample(s + h), fwd, left)
    _, _, dxb, dyb = _offset_point(path.sample(max(s - h, 0.0)), fwd, left)
    span = s + h - max(s - h, 0.0)
    if math.hypot(dxa, dya) < 1e-9 or math.hypot(dxb, dyb) < 1e-9:
        dphi = 0.0
    else:
        a, b = math.atan2(dya, dxa), math.atan2(dyb, dxb)
        dphi = math.remainder(a - b, 2 * math.pi) / span
    return RobotReference(x, y, phi, speed * rate, dphi * rate)
