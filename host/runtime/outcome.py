"""How a mission ended: ``completed``, ``degraded`` or ``aborted``, with the reasons.

``completed``  every tick of the mission ran, on fresh data, within bounds:
               - no deadline of the 100 Hz grid passed without a tick (``loop.skipped_slots``);
               - the gateway link was never lost (no LINK LOST interval: no read or write failed
                 and the gateway was never silent for more than ``gateway.silence_ticks`` ticks);
                 with several gateways (``gateways:``) this holds for each, and a reason names the
                 gateway that was lost, when, and whether it came back;
               - no robot was ever unreachable (no TELEMETRY for ``loop.unreachable_after_ticks``);
               - *fresh*: no team member (a robot neither excluded for a fault nor unreachable)
                 went more than ``loop.stale_after_ticks`` ticks in a row without a measurement the
                 estimator could use (TELEMETRY of this tick, naming one of our last commands, with
                 no failsafe, expiry or E-STOP: host.runtime.input_gate);
               - no robot reported E-STOP latched after the start (the first
                 ``loop.stale_after_ticks`` ticks, in which robots latched by an earlier session
                 are re-armed);
               - at least one robot was still a member at the end.
``degraded``   the mission ran to its end, but one of those did not hold (e.g. a link loss survived with
               ``gateway.on_link_loss: resume``, an unreachable robot, a stale robot).
``aborted``    the mission stopped before its end: the link was lost under the ``abort`` policy,
               the operator pressed Ctrl-C (or sent SIGTERM), or an error stopped the loop.

Exit codes of ``daftc run`` and ``daftc demo``: :data:`EXIT_CODES` (2 is a start that failed: bad
input, no gateway; nothing is written then).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from host.config import LoopConfig
    from host.runtime.link_policy import LinkWatch
    from host.runtime.loop import LoopStats
    from host.runtime.mission_record import RobotRecord
    from host.runtime.reachability import Reachability

EXIT_CODES = {"completed": 0, "degraded": 1, "aborted": 3}


@dataclass(frozen=True)
class Reason:
    """Why a mission is not ``completed``: a short code, a sentence, the robot if one."""

    code: str  # link_lost | interrupted | error | deadlines_skipped | unreachable | stale |
    #            estop_latched | no_member | wrong_key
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


def mission_reasons(
    aborts: list[Reason],
    stats: LoopStats | None,
    link: LinkWatch,
    reach: Reachability,
    records: Mapping[int, RobotRecord],
    loop: LoopConfig,
    end_s: float,
    started: bool,
    ticks_run: int,
) -> list[Reason]:
    """Every reason a mission that ran ``ticks_run`` ticks (to mission time ``end_s``) is not
    ``completed``: ``aborts`` (why it stopped early, if it did) first, then the rest."""
    reasons = list(aborts)
    if stats is not None and stats.skipped_slots:
        reasons.append(Reason(
            "deadlines_skipped", f"{stats.skipped_slots} deadline(s) passed without a tick "
                                 f"({stats.ticks} ticks ran): the loop fell behind"))
    if link.policy == "resume":  # under abort the loss is among ``aborts`` already
        for loss in link.losses:
            until = f"reconnected at {loss.end_s:.2f} s" if loss.end_s is not None else "never reconnected"
            reasons.append(Reason("link_lost", f"{loss.gateway or 'gateway'} link lost at t = "
                                               f"{loss.detected_s:.2f} s ({loss.reason}); {until}"))
    for r, rec in records.items():
        intervals = reach.robots[r].intervals
        if intervals:
            reasons.append(Reason(
                "unreachable",
                f"robot {r}: unreachable {reach.unreachable_s(r, end_s):.2f} s in all (no TELEMETRY for "
                f"{loop.unreachable_after_ticks} ticks), from t = {intervals[0][0]:.2f} s", r))
        bound = loop.stale_after_ticks
        if rec.max_gap_ticks > bound:
            reasons.append(Reason(
                "stale", f"robot {r}: no usable measurement for {rec.max_gap_ticks} ticks in a row "
                         f"(bound {bound}), ending t = {rec.max_gap_end_s:.2f} s", r))
        if rec.estop_latched_ticks:
            reasons.append(Reason(
                "estop_latched", f"robot {r}: reported E-STOP latched in {rec.estop_latched_ticks} "
                                 "TELEMETRY samples after the start", r))
    if ticks_run and all(rec.excluded for rec in records.values()):
        reasons.append(Reason("no_member", "every robot was excluded: no team left"))
    if started and not ticks_run and not any(r.aborts for r in reasons):
        reasons.append(Reason("error", "no tick ran", aborts=True))
    return reasons
