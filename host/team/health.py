"""Robot i's view of the team: the health vector NR_i and the broadcast LOCE factors (docs/model.md §8).

Health entries start at 1 and follow the newest health answer received from each robot; with
robot 2 excluded, robot 1 holds {2: 0, 3: 1, 4: 1} (the paper's [0 1 1]).  The team's pace,
max ζ_j over the healthy robots (own broadcast included), is kept incrementally: each status
event costs O(1) unless it lowers the current maximum.
"""

from __future__ import annotations

from collections.abc import Iterable

from host.team.messages import StatusMessage


class TeamView:
    def __init__(self, owner: int, team: Iterable[int]) -> None:
        self.owner = owner
        self.team = sorted(team)
        self.health: dict[int, int] = dict.fromkeys(self.team, 1)
        self.zeta: dict[int, float] = dict.fromkeys(self.team, 0.0)
        self.zeta_team = 0.0

    def apply(self, events: Iterable[StatusMessage]) -> bool:
        """Take status events; True if any health bit changed (the member set may have changed)."""
        health_changed = False
        recompute = False
        for msg in events:
            s = msg.sender
            if s not in self.health:
                continue
            if self.health[s] != msg.health:
                self.health[s] = msg.health
                health_changed = True
                recompute = True
            old = self.zeta[s]
            if old != msg.zeta:
                self.zeta[s] = msg.zeta
                if msg.zeta >= self.zeta_team and msg.health == 1:
                    self.zeta_team = msg.zeta
                elif old >= self.zeta_team:
                    recompute = True
        if recompute:
            self.zeta_team = max((z for r, z in self.zeta.items() if self.health[r] == 1), default=0.0)
        return health_changed

    def healthy(self) -> list[int]:
        return [r for r in self.team if self.health[r] == 1]

    def health_vector(self) -> list[int]:
        """NR_i in robot-id order of the other robots, e.g. [0, 1, 1]."""
        return [self.health[r] for r in self.team if r != self.owner]
