"""What one robot's agent tells the others (docs/architecture.md principle 5; docs/model.md §7-8).

Exactly the paper's exchanged quantities, on two topics:

* :class:`ErrorMessage` - the wheel-speed tracking error e_i, every tick, to the robot's graph
  neighbours (the only robots whose γ_j uses it);
* :class:`StatusMessage` - the broadcast LOCE factor ζ_i and the health answer NR (1 member,
  0 excluded after a severe fault), to everyone, sent when either changes (ζ by at least
  ``team.zeta_quantum``) and refreshed every ``team.status_period`` ticks; the bus keeps the newest
  one per sender (a retained state topic), so a robot that missed one still converges.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from host.errors import BusError


@dataclass(frozen=True)
class ErrorMessage:
    sender: int  # robot id
    tick: int  # the sender's tick number when it was published
    error: tuple[float, float]  # e_i = η_out − η_υ, rad/s, (right, left)

    def __post_init__(self) -> None:
        e = self.error
        if len(e) != 2 or not (math.isfinite(e[0]) and math.isfinite(e[1])):
            raise BusError(f"message from {self.sender}: error must be two finite numbers, "
                           f"got {self.error!r}")


@dataclass(frozen=True)
class StatusMessage:
    sender: int
    tick: int
    zeta: float  # broadcast LOCE factor in [0, 1]; 0 while healthy
    health: int  # NR bit: 1 healthy member, 0 excluded (severe fault, motors off)

    def __post_init__(self) -> None:
        if self.health not in (0, 1):
            raise BusError(f"message from {self.sender}: health must be 0 or 1, got {self.health!r}")
        if not (0.0 <= self.zeta <= 1.0):
            raise BusError(f"message from {self.sender}: zeta must lie in [0, 1], got {self.zeta!r}")


@dataclass(frozen=True)
class ErrorBatch:
    """The ErrorMessages of several agents that share a process, published at once (one tick):
    ``ErrorMessage(senders[i], tick, errors[i])`` for each i.  A bus routes and delivers each of
    them exactly as if it had been published on its own; it only saves building the objects."""

    senders: tuple[int, ...]  # robot ids, distinct
    tick: int  # the senders' tick number when it was published
    errors: np.ndarray  # (N, 2) e_i = η_out − η_υ, rad/s, (right, left), row i from senders[i]

    def __post_init__(self) -> None:
        e = self.errors
        if e.shape != (len(self.senders), 2):
            raise BusError(f"error batch: errors must have shape ({len(self.senders)}, 2), got {e.shape}")
        if len(set(self.senders)) != len(self.senders):
            raise BusError(f"error batch: senders must be distinct, got {self.senders}")
        if not np.isfinite(e).all():
            bad = self.senders[int(np.nonzero(~np.isfinite(e).all(axis=1))[0][0])]
            raise BusError(f"message from {bad}: error must be two finite numbers, got {e.tolist()!r}")

    def messages(self) -> list[ErrorMessage]:
        """The single messages this batch stands for."""
        return [ErrorMessage(s, self.tick, (v[0], v[1])) for s, v in zip(self.senders, self.errors.tolist(),
                                                                          strict=True)]


AgentMessage = ErrorMessage | StatusMessage | ErrorBatch
