"""How a mission ended: ``completed``, ``degraded`` or ``aborted``, with the reasons.

``completed``  every tick of the mission ran, on fresh data, within bounds:
               - no deadline of the 100 Hz grid passed without a tick (``loop.skipped_slots``);
               - the gateway link was never lost (no LINK LOST interval: no read or write failed
                 and the gateway was never silent for more than ``gateway.silence_ticks`` ticks);
               - no robot was ever unreachable (no TELEMETRY for ``loop.unreachable_after_ticks``);
               - *fresh*: no team member (a robot neither excluded for a fault nor unreachable)
                 went more than ``loop.stale_after_ticks`` ticks in a row without a measurement the
                 estimator could use (TELEMETRY of this tick, naming one of our last commands, with
                 no failsafe, expiry or E-STOP: host.runtime.input_gate);
               - no robot reported E-STOP latched after the start (the first
                 ``loop.stale_after_ticks`` ticks, in which robots latched by an earlier session
                 are re-armed);
               - at least one robot was still a member at the end.
``degraded``   every tick ran, but one of those did not hold (e.g. a link loss survived with
               ``gateway.on_link_loss: resume``, an unreachable robot, a stale robot).
``aborted``    the mission stopped before its end: the link was lost under the ``abort`` policy,
               the operator pressed Ctrl-C (or sent SIGTERM), or an error stopped the loop.

Exit codes of ``daftc run`` and ``daftc demo``: :data:`EXIT_CODES` (2 is a start that failed: bad
input, no gateway; nothing is written then).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

EXIT_CODES = {"completed": 0, "degraded": 1, "aborted": 3}


@dataclass(frozen=True)
class Reason:
    """Why a mission is not ``completed``: a short code, a sentence, the robot if one."""

    code: str  # link_lost | interrupted | error | deadlines_skipped | unreachable | stale |
    #            estop_latched | no_member
    text: str
    robot: int | None = None
    aborts: bool = False  # the mission stopped before its end

    def as_dict(self) -> dict[str, Any]:
        return {"code": self.code, "robot": self.robot, "text": self.text}


def decide(reasons: list[Reason]) -> str:
    """The outcome the reasons imply."""
    if any(r.aborts for r in reasons):
        return "aborted"
    return "degraded" if reasons else "completed"
