"""The undirected weighted communication graph a_ij (docs/model.md §7), from configuration.

Without configured edges the team uses a ring over the robot ids in increasing order, weight 1.
Excluded robots are dropped by restricting the neighbourhood to the current members (a_ij = 0).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from host.errors import TeamError
from host.estimation.config_dict import ConfigBase, require


@dataclass(frozen=True)
class GraphConfig(ConfigBase):
    edges: tuple[tuple[int, int, float], ...] = ()  # (i, j, a_ij), undirected; empty: ring, weight 1

    def __post_init__(self) -> None:
        for k, (i, j, w) in enumerate(self.edges):
            require(i != j, f"graph.edges[{k}]", "self loops are not allowed")
            require(w > 0, f"graph.edges[{k}]", "weight must be > 0")


class TeamGraph:
    def __init__(self, robots: Sequence[int], cfg: GraphConfig) -> None:
        ids = sorted(robots)
        self.weights: dict[int, dict[int, float]] = {r: {} for r in ids}
        edges: Iterable[tuple[int, int, float]] = cfg.edges
        if not cfg.edges:
            n = len(ids)
            edges = [(ids[k], ids[(k + 1) % n], 1.0) for k in range(n)] if n > 2 else (
                [(ids[0], ids[1], 1.0)] if n == 2 else [])
        for i, j, w in edges:
            if i not in self.weights or j not in self.weights:
                raise TeamError(f"graph edge ({i}, {j}) names a robot outside the team {ids}")
            self.weights[i][j] = w
            self.weights[j][i] = w

    def neighbours(self, robot: int, members: Iterable[int]) -> dict[int, float]:
        """a_ij of robot's neighbours j that are current members."""
        keep = set(members)
        return {j: w for j, w in self.weights[robot].items() if j in keep}

    def laplacian(self, members: Sequence[int]) -> list[list[float]]:
        """The Laplacian restricted to members (ordered as given), for analysis and tests."""
        idx = list(members)
        out = [[0.0] * len(idx) for _ in idx]
        for a, i in enumerate(idx):
            for j, w in self.neighbours(i, idx).items():
                out[a][idx.index(j)] -= w
                out[a][a] += w
        return out
