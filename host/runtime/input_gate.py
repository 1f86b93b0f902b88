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

    A robot samples its TELEMETRY when a COMMAND arrives (``last_command_seq`` names it), then
    applies that command.  Over the interval ending at the sample it therefore applied the command
    it had received before, the one the previous TELEMETRY named (a command lost in between never
    reached it), or nothing (0, 0) when the sample's status reports failsafe, expiry or E-STOP.
    The host knows the duty of every seq it sent.  The controller puts the report on the sample's
    slot and on the slots back to the robot's previous report (it held that duty meanwhile) and
    re-integrates the healthy-motor twin.  Measured against the emulator's own duties (lossy_link,
    robot 1, first 4 s): the twin's interval duties agree on 362 of 400 intervals, 324 without
    the reports.
    """

    def __init__(self, robots: list[int]) -> None:
        self._duty: dict[int, dict[int, tuple[float, float]]] = {r: {} for r in robots}  # seq -> duty
        self._last: dict[int, int | None] = dict.fromkeys(robots)  # seq the newest TELEMETRY named

    def sent(self, robot: int, seq: int, duty: tuple[float, float]) -> None:
        """The host sent COMMAND seq with (right, left) duty fractions (0, 0 when not enabled)."""
        d = self._duty[robot]
        d[seq] = duty
        d.pop((seq - _DUTY_MEMORY) & 0xFFFF, None)

    def on_telemetry(self, robot: int, last_command_seq: int, status: int) -> tuple[float, float] | None:
        """The duty ``robot`` applied over the interval ending at this TELEMETRY's sample; None
        when unknown (first sample, a stale or repeated one, a seq the host no longer remembers)."""
        if robot not in self._last:
            return None
        prev = self._last[robot]
        if prev is not None:
            ahead = (last_command_seq - prev) & 0xFFFF
            if ahead == 0 or ahead >= 0x8000:  # the same or an older command: nothing new
                return None
        self._last[robot] = last_command_seq
        if status & INPUT_UNKNOWN_STATUS:
            return (0.0, 0.0)
        if prev is None:
            return None
        return self._duty[robot].get(prev)
