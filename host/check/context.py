"""What every check family reads: the lab configuration, its ``checks:`` section and the drive's
records (host/check/drive.py)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from host.check.config import CheckConfig
from host.check.drive import CheckDrive, RobotLog, Sample
from host.config import LabConfig

#: rest samples taken in the first ticks are left out (the robot is being armed, its first
#: ACK payload is its READY, and a sample may still name no command of this session)
SETTLE_TICKS = 10


@dataclass
class CheckContext:
    lab: LabConfig
    cfg: CheckConfig
    drive: CheckDrive
    rest_ticks: int

    @property
    def robots(self) -> list[int]:
        """The team robots of the gateway checked (every team robot with the one ``gateway:``)."""
        return self.drive.robots

    def log(self, robot: int) -> RobotLog:
        return self.drive.logs[robot]

    def rest(self, robot: int) -> list[Sample]:
        """The robot's samples at rest, after the first SETTLE_TICKS ticks."""
        samples = self.log(robot).in_phase("rest")
        if not samples:
            return []
        start = samples[0].t + SETTLE_TICKS * self.lab.loop.period_s - 1e-9
        return [s for s in samples if s.t >= start] or samples[-1:]

    def heard(self, robot: int) -> bool:
        return bool(self.log(robot).samples)


def mean(values: list[float]) -> float:
    return math.fsum(values) / len(values) if values else math.nan
