"""Re-basing the team reference after the robots stood still (a link loss with ``resume``).

While the gateway link is lost the robots stop by their failsafe and the team's path clock is held
(:meth:`host.team.agent.RobotAgent.set_hold`).  Before the team drives again the path parameter is
moved to where the robots actually are, so nobody sprints to catch a reference that kept going:

    s* = argmin_s  Σ_i |p_i − r_i(s)|²,   s ∈ [s0 − behind, s0 + ahead], on a grid of ``step``

with p_i robot i's estimated position (2,) and r_i(s) its formation reference at path parameter s
(:func:`host.control.formation.robot_reference`).  A grid, not a local minimiser: a circle or a
waypoint path can have several local minima, and the grid keeps the one nearest in cost; ties go
to the s nearest s0.
"""

from __future__ import annotations

from collections.abc import Mapping

from host.control.formation import robot_reference
from host.control.trajectory import TeamPath


def nearest_path_parameter(
    path: TeamPath,
    s0: float,
    poses: Mapping[int, tuple[float, float]],
    offsets: Mapping[int, tuple[float, float]],
    behind: float = 5.0,
    ahead: float = 1.0,
    step: float = 0.005,
) -> float:
    """The path parameter whose formation references lie nearest ``poses`` (robot -> (x, y) in m;
    ``offsets`` robot -> its formation slot (forward, left) in m); ``s0`` if no pose is given."""
    if not poses:
        return s0
    lo = max(0.0, s0 - behind)
    n = round((s0 + ahead - lo) / step)
    best_s, best_cost = s0, float("inf")
    for i in range(n + 1):
        s = lo + i * step
        cost = 0.0
        for r, (x, y) in poses.items():
            ref = robot_reference(path, s, 1.0, offsets[r])
            cost += (x - ref.x) ** 2 + (y - ref.y) ** 2
        if cost < best_cost - 1e-12 or (abs(cost - best_cost) <= 1e-12 and abs(s - s0) < abs(best_s - s0)):
            best_s, best_cost = s, cost
    return best_s
