"""Which measurements may the estimator weigh: the robot's input must be known.

docs/model.md §10 and issue 4's link awareness: a robot whose radio exchange failed did not get
this tick's COMMAND (it kept applying an older one, or stopped by its failsafe), so its
pose over the tick does not follow from the commands the controller integrated.  Weighing
that pose against the prediction would look exactly like a loss of effectiveness.  The gate
withholds such measurements (the estimator then predicts through the gap and records it),
and after a long gap restarts the robot's filters at the next good measurement.
"""

from __future__ import annotations

from typing import Any

import protocol
from host.team.controller import TeamController

#: TELEMETRY status bits meaning the robot is not applying our commands
INPUT_UNKNOWN_STATUS = int(
    protocol.TelemetryStatus.FAILSAFE
    | protocol.TelemetryStatus.COMMAND_EXPIRED
    | protocol.TelemetryStatus.ESTOP_LATCHED
)
#: the robot's last applied COMMAND may trail ours by this many (radio and ACK-payload latency)
MAX_COMMAND_LAG = 3
#: after this many ticks with unknown input, a robot's filters restart at the next measurement
REINIT_AFTER_GAP_TICKS = 5


class InputGate:
    """Per robot: was the input known this tick?  Counts what it withheld and restarted."""

    def __init__(self, robots: list[int]) -> None:
        self.robots = robots
        self._telemetry_now: dict[int, tuple[int, int]] = {}  # robot -> (last_command_seq, status)
        self.input_gap = dict.fromkeys(robots, 0)  # ticks in a row whose applied input is unknown
        self.gated = dict.fromkeys(robots, 0)  # measurements withheld from the estimator, total
        self.reinitialised = dict.fromkeys(robots, 0)  # filter restarts after a gap, total
        self.restarted_now: list[int] = []  # robots whose filters apply() restarted this tick

    def saw_telemetry(self, robot: int, last_command_seq: int, status: int) -> None:
        """A TELEMETRY of ``robot`` arrived this tick."""
        self._telemetry_now[robot] = (last_command_seq, status)

    def input_known(self, robot: int, our_seq: int) -> bool:
        """Did the robot apply the commands the controller thinks it applied?

        Yes only if this tick brought its TELEMETRY (the radio exchange worked), the robot
        reports no failsafe, expiry or E-STOP, and it has applied one of our last few commands.
        Otherwise its motion over the tick is unknown (docs/model.md §10: link awareness), and a pose
        measurement must not be weighed against a prediction from commands it never got.
        """
        seen = self._telemetry_now.get(robot)
        if seen is None:
            return False
        last_seq, status = seen
        if status & INPUT_UNKNOWN_STATUS:
            return False
        lag = (our_seq - last_seq) & 0xFFFF
        return lag <= MAX_COMMAND_LAG

    def apply(
        self, meas: dict[int, Any], our_seq: dict[int, int], controller: TeamController
    ) -> dict[int, Any]:
        """Withhold measurements whose input is unknown; restart a robot's filters after a long gap."""
        est = controller.estimator
        self.restarted_now = []
        for r in self.robots:
            if not self.input_known(r, our_seq[r]):
                if meas.get(r) is not None:
                    self.gated[r] += 1
                meas[r] = None
                self.input_gap[r] += 1
                continue
            m = meas.get(r)
            if m is None:
                continue
            if self.input_gap[r] >= REINIT_AFTER_GAP_TICKS:
                k = controller.index[r]
                if int(est.isolated[k]) == 0 and est.initialised[k]:
                    # the robot drifted from the prediction while its input was unknown: restart
                    # its three filters at this measurement (probabilities kept)
                    controller.restart_filters(r)
                    self.reinitialised[r] += 1
                    self.restarted_now.append(r)
            self.input_gap[r] = 0
        self._telemetry_now.clear()
        return meas


#: how many sent commands' duties are remembered per robot (as mission._sent_at)
_DUTY_MEMORY = 256


class AppliedDuty:
    """Per robot: the duty it really applied over the interval ending at each TELEMETRY sample.

    A robot samples its TELEMETRY when a radio body arrives (``last_command_seq`` names the newest
    command it accepted, ``seq`` counts its samples), then applies that command.  Between two
    samples the host receives, named p and n with sample counters s₀ and s₁ (g = s₁ − s₀ mod 256
    samples apart, c = n − p mod 2¹⁶ commands apart):

    * g = 1: no sample in between, so no body reached the robot in between: it applied p's duty
      from p's arrival up to this sample (commands p+1 … n−1, if any, were lost on the way out);
    * g = c > 1: one sample per command, so every command in between reached the robot (their
      samples were lost on the way back, in the ACK): it applied what was sent, n−1's duty over
      the last interval, from n−1's arrival;
    * anything else (some commands in between arrived, which ones is unknown): no report.

    A report is the duty and the span of host time (since, until) the robot applied it: since is
    the send time of the command that started it (the controller adds its own scale), until is
    since + ``expiry_s`` (the robot stops a command that old, rule 3 of the firmware) or the
    sample's own send time, whichever is first; after until the motors were off.  The status bits
    FAILSAFE, COMMAND_EXPIRED and ESTOP_LATCHED at the sample mean the motors were off: (0, 0)
    with no span (the controller then covers back to its previous report).  Without the sample
    counter (``telemetry_seq`` None) every gap counts as g = 1, the rule before the counter was
    used.  The host knows the duty and send time of every seq it sent (the last 256).
    """

    def __init__(self, robots: list[int], expiry_s: float = float("inf")) -> None:
        self.expiry_s = expiry_s  # COMMAND.expiry_ms of the commands the host sends, in s
        # seq -> (duty, send time)
        self._duty: dict[int, dict[int, tuple[tuple[float, float], float]]] = {r: {} for r in robots}
        self._last: dict[int, int | None] = dict.fromkeys(robots)  # seq the newest TELEMETRY named
        self._tseq: dict[int, int | None] = dict.fromkeys(robots)  # its sample counter
        self.ambiguous = dict.fromkeys(robots, 0)  # reports withheld: which commands arrived is unknown

    def sent(self, robot: int, seq: int, duty: tuple[float, float], t: float = 0.0) -> None:
        """The host sent COMMAND seq with (right, left) duty fractions (0, 0 when not enabled) at
        host time t."""
        d = self._duty[robot]
        d[seq] = (duty, t)
        d.pop((seq - _DUTY_MEMORY) & 0xFFFF, None)

    def on_telemetry(self, robot: int, last_command_seq: int, status: int,
                     telemetry_seq: int | None = None
                     ) -> tuple[tuple[float, float], tuple[float, float] | None] | None:
        """(duty, span) ``robot`` applied before this TELEMETRY's sample: from span's since to its
        until in host time, then nothing (None: since its previous report); None when unknown (first
        sample, a stale or repeated one, a seq the host no longer remembers, an ambiguous gap)."""
        if robot not in self._last:
            return None
        prev, prev_t = self._last[robot], self._tseq[robot]
        if prev is not None:
            ahead = (last_command_seq - prev) & 0xFFFF
            if ahead >= 0x8000:  # an older command (reordered): nothing new
                return None
            if ahead == 0:  # the same command (a body that was not a new command): nothing new
                if telemetry_seq is not None:
                    self._tseq[robot] = telemetry_seq
                return None
        self._last[robot] = last_command_seq
        self._tseq[robot] = telemetry_seq
        if prev is None:
            return None
        if status & INPUT_UNKNOWN_STATUS:
            return (0.0, 0.0), None
        gap = 1 if telemetry_seq is None or prev_t is None else (telemetry_seq - prev_t) & 0xFF
        if gap == 1:
            held = prev
        elif gap == ahead:
            held = (last_command_seq - 1) & 0xFFFF
        else:
            self.ambiguous[robot] += 1
            return None
        got = self._duty[robot].get(held)
        now = self._duty[robot].get(last_command_seq)
        if got is None or now is None:
            return None
        since = got[1]
        return got[0], (since, min(since + self.expiry_s, now[1]))
