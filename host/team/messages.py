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


AgentMessage = ErrorMessage | StatusMessage
