"""Actuator faults: when and how much each wheel of each robot loses.

A fault acts on one wheel of one robot from ``start`` (s, simulated time):

``loce``   loss of control effectiveness ζ in [0, 1]: the effectiveness θ = 1 − ζ
           multiplies the motor's drive voltage (docs/model.md §10), so in steady state the
           wheel turns at about θ × the healthy speed for the commanded duty.  With
           ``ramp`` = 0 it is abrupt (a step at ``start``); with ``ramp`` > 0 it is
           incipient: ζ grows linearly from 0 at ``start`` to its value at ``start + ramp``.
``dead``   θ = 0 from ``start``: the motor produces no torque (an open winding or a dead
           driver); the wheel still rolls against its gear friction.
``stuck``  the motor driver ignores the commands and holds ``duty`` (in [-1, 1], e.g. a
           latched H-bridge) from ``start``.

``end`` (s, optional) ends the fault (intermittent faults); by default it lasts to the end.
Several faults may hit the same wheel: their effectiveness multiply; the latest-started
active ``stuck`` fault sets the duty.  The schedule is pure: it maps (robot, t) to
(θ_R, θ_L) and the duty override, with no state of its own.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from sim_robot.errors import ParameterError

FaultKind = Literal["loce", "dead", "stuck"]
Wheel = Literal["right", "left"]
FAULT_KINDS: tuple[str, ...] = ("loce", "dead", "stuck")
WHEELS: tuple[str, ...] = ("right", "left")


@dataclass(frozen=True)
class Fault:
    """One actuator fault on one wheel of one robot (see the module docstring)."""

    robot: int  # robot address (1..31)
    wheel: Wheel
    kind: FaultKind = "loce"
    start: float = 0.0  # s
    loce: float = 0.0  # ζ for kind "loce", in [0, 1]
    ramp: float = 0.0  # s; 0 abrupt, > 0 incipient (linear ramp of ζ)
    duty: float = 0.0  # the held duty for kind "stuck", in [-1, 1]
    end: float | None = None  # s; None lasts forever

    def __post_init__(self) -> None:
        if self.wheel not in WHEELS:
            raise ParameterError(f"fault.wheel must be one of {WHEELS}, got {self.wheel!r}")
        if self.kind not in FAULT_KINDS:
            raise ParameterError(f"fault.kind must be one of {FAULT_KINDS}, got {self.kind!r}")
        if not (math.isfinite(self.start) and self.start >= 0):
            raise ParameterError(f"fault.start must be >= 0 s, got {self.start!r}")
        if not 0.0 <= self.loce <= 1.0:
            raise ParameterError(f"fault.loce must lie in [0, 1], got {self.loce!r}")
        if not (math.isfinite(self.ramp) and self.ramp >= 0):
            raise ParameterError(f"fault.ramp must be >= 0 s, got {self.ramp!r}")
        if not -1.0 <= self.duty <= 1.0:
            raise ParameterError(f"fault.duty must lie in [-1, 1], got {self.duty!r}")
        if self.end is not None and not self.end > self.start:
            raise ParameterError(f"fault.end must be later than start, got {self.end!r}")

    def active(self, t: float) -> bool:
        return t >= self.start and (self.end is None or t < self.end)

    def effectiveness(self, t: float) -> float:
        """θ this fault leaves on its wheel at time t (1 when inactive or for ``stuck``)."""
        if not self.active(t) or self.kind == "stuck":
            return 1.0
        if self.kind == "dead":
            return 0.0
        if self.ramp > 0.0 and t < self.start + self.ramp:
            return 1.0 - self.loce * (t - self.start) / self.ramp
        return 1.0 - self.loce


@dataclass(frozen=True)
class FaultSchedule:
    """All faults of a run, for all robots."""

    faults: tuple[Fault, ...] = ()

    def for_robot(self, robot: int) -> FaultSchedule:
        return FaultSchedule(tuple(f for f in self.faults if f.robot == robot))

    def effectiveness(self, robot: int, t: float) -> tuple[float, float]:
        """(θ_R, θ_L) of the robot at time t."""
        theta = {"right": 1.0, "left": 1.0}
        for f in self.faults:
            if f.robot == robot:
                theta[f.wheel] *= f.effectiveness(t)
        return theta["right"], theta["left"]

    def duties(self, robot: int, t: float, duty_r: float, duty_l: float) -> tuple[float, float]:
        """The duties the motors really get: commanded ones unless a ``stuck`` fault holds a wheel."""
        stuck: dict[str, tuple[float, float]] = {}
        for f in self.faults:
            if (
                f.robot == robot
                and f.kind == "stuck"
                and f.active(t)
                and (f.wheel not in stuck or f.start >= stuck[f.wheel][0])
            ):
                stuck[f.wheel] = (f.start, f.duty)
        if "right" in stuck:
            duty_r = stuck["right"][1]
        if "left" in stuck:
            duty_l = stuck["left"][1]
        return duty_r, duty_l

    def breakpoints(self, robot: int, t0: float, t1: float) -> list[float]:
        """Times in (t0, t1) where the robot's faults start, end or stop ramping.

        The world splits its physics step there so an abrupt fault acts at exactly its
        time; inside a ramp θ is evaluated per step (piecewise constant, ≤ one tick).
        """
        out: set[float] = set()
        for f in self.faults:
            if f.robot != robot:
                continue
            for t in (f.start, f.start + f.ramp, f.end):
                if t is not None and t0 < t < t1:
                    out.add(t)
        return sorted(out)
