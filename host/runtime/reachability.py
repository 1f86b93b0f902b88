"""Which robots the host can reach: TELEMETRY arriving, tick by tick.

A robot without TELEMETRY for ``unreachable_after`` ticks in a row is *unreachable*: its radio
exchanges all fail (switched off, out of range, wrong address, not in this scenario).  It becomes
reachable again after TELEMETRY in ``reachable_after`` ticks in a row.  Unreachable is not a fault:
nothing is known about its motors, its estimator is not fed, and the team logic drops it from the
formation graph until it is back (:meth:`host.team.controller.TeamController.set_unreachable`).

While the gateway link itself is lost nothing is counted (the gateway, not the robots, is silent);
counting starts afresh after a reconnect.  With several gateways (``gateways:``) a lost gateway's
robots are unreachable at once (:meth:`Reachability.mark_unreachable`), the others' are counted as
always, and after that gateway's reconnect its robots become reachable by the usual count.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class RobotReach:
    """One robot's reachability and its history (mission times in seconds)."""

    reachable: bool = True
    silent_ticks: int = 0  # ticks in a row without TELEMETRY
    heard_ticks: int = 0  # ticks in a row with TELEMETRY
    intervals: list[list[float | None]] = field(default_factory=list)  # [start, end or None]


class Reachability:
    def __init__(self, robots: list[int], unreachable_after: int, reachable_after: int) -> None:
        self.unreachable_after = unreachable_after
        self.reachable_after = reachable_after
        self.robots = {r: RobotReach() for r in robots}

    def unreachable(self) -> list[int]:
        """The robots unreachable now, in id order."""
        return [r for r, s in self.robots.items() if not s.reachable]

    def restart(self, robots: list[int] | None = None) -> None:
        """The link (of ``robots``' gateway; None: every robot) was re-opened: count afresh (the
        states stay until the evidence changes them)."""
        for r, s in self.robots.items():
            if robots is None or r in robots:
                s.silent_ticks = s.heard_ticks = 0

    def mark_unreachable(self, t: float, robots: list[int]) -> list[int]:
        """``robots``' gateway was lost at ``t``: unreachable now, without waiting for the count
        (several gateways: the others keep running); returns those that were reachable."""
        changed = []
        for r in robots:
            s = self.robots[r]
            s.heard_ticks = 0
            if s.reachable:
                s.reachable = False
                s.intervals.append([t, None])
                changed.append(r)
        return changed

    def update(self, t: float, heard: set[int]) -> list[tuple[int, bool]]:
        """One tick at mission time ``t`` in which TELEMETRY came from ``heard``; returns the
        changes as (robot, reachable now)."""
        changes: list[tuple[int, bool]] = []
        for r, s in self.robots.items():
            if r in heard:
                s.heard_ticks += 1
                s.silent_ticks = 0
                if not s.reachable and s.heard_ticks >= self.reachable_after:
                    s.reachable = True
                    s.intervals[-1][1] = t
                    changes.append((r, True))
            else:
                s.silent_ticks += 1
                s.heard_ticks = 0
                if s.reachable and s.silent_ticks >= self.unreachable_after:
                    s.reachable = False
                    s.intervals.append([t, None])
                    changes.append((r, False))
        return changes

    def unreachable_s(self, r: int, end: float) -> float:
        """How long robot ``r`` was unreachable in all, up to mission time ``end``."""
        return sum((end if b is None else b) - a for a, b in self.robots[r].intervals if a is not None)
