"""One robot's agent: reference, tracker, distributed SMC and the team rules, talking only by messages.

Per tick the agent gets its own robot's diagnosis (from the estimator) and wheel speeds, reads its
bus inbox (what every agent published last tick), decides, publishes its own (e_i, ζ_i, NR) and
returns a wheel command.  It never looks at another agent's objects.

Team rules (docs/model.md §8, extended):

1. **Health.**  A robot answers NR = 1 until its estimator confirms a severe fault (ζ > 0.65 held for
   ``severity.severe_samples`` measured samples); then it stops its motors (duty 0, enable off) and
   answers 0 from then on.  Exclusion is latched: a robot whose motors are off gives no evidence of
   recovery, and re-forming back and forth is unsafe.  :meth:`RobotAgent.readmit` (an operator's
   decision) clears it; the robot's estimator restarts.
2. **Members.**  Every agent computes the member set from its health vector NR_i plus itself; since
   all agents receive the same broadcasts, all agree.  Members take the pre-planned slots of
   ``formation.plans[n−1]`` in id order; the excluded robot leaves the graph (a_ij = 0).
3. **Slowdown.**  A member broadcasts ζ_i = ζ̂ of its isolated wheel (0 when healthy or inside the
   dead band).  Every agent slows the team path by time scaling, ds/dt = 1 − max ζ_j over the members'
   latest broadcasts (its own included, read back from the bus so that all clocks stay identical).
   The slowed path already yields slowed η_υ, so (1 − ζ) is applied once, not twice.
4. **Several faults.**  Each robot diagnoses only itself.  Several partial faults, together or one
   after another: the slowest member sets the pace (max ζ).  Several severe faults: each excluded
   robot leaves; the formation re-plans for whoever remains, in any order.  A partial fault that
   grows past the threshold becomes an exclusion.  With no member left, nothing moves.
5. **Recovery.**  A partial fault that disappears clears itself: once the estimator's fault
   probability stays below the detection level for ``hypothesis.recover_samples`` samples, the
   isolation is dropped, the robot broadcasts ζ = 0 and the team speeds back up.
6. **Unreachable.**  A robot the runtime cannot reach (no TELEMETRY for
   ``loop.unreachable_after_ticks``, :meth:`RobotAgent.set_unreachable`) answers 0 and leaves the
   members like an excluded one, so its neighbours re-form; its motors are commanded off.  Unlike an
   exclusion this is not a fault and not latched: reachable again, it answers 1 and rejoins.
7. **Hold.**  While the runtime has lost the gateway link (:meth:`RobotAgent.set_hold`), the path
   clock stands still and the command is duty 0 with enable: the robots are stopped (by their
   failsafe while the link is down), and the first commands after a reconnect re-arm them without
   driving.  :meth:`RobotAgent.rebase` moves the path clock to where the robots are before release.
8. **Duty rate limit.**  A wheel's COMMAND duty moves by at most ``smc.max_duty_step`` per tick
   from the last command (0 after a stop); braking towards 0 is never limited.  A limited wheel's
   SMC integrals are held.
9. **Lost and late messages.**  The newest message per sender is kept; a neighbour error counts in
   γ_i with the weight of its age (host.team.neighbours: 1 up to ``team.neighbour_age_full``, 0 from
   ``team.neighbour_age_max``; without a sample time, 0 beyond ``team.message_max_age`` ticks); a
   missing status keeps the last one, every robot re-sends its status every ``team.status_period``
   ticks, and a robot the bus hears nothing from for ``team_bus.silence_after_s`` is answered 0
   for (host.team.bus), so the team re-forms without it until it speaks again.
"""

from __future__ import annotations

from dataclasses import dataclass

from host.control.dynamics import WheelDynamics
from host.control.formation import RobotReference, assign_offset, robot_reference
from host.control.motor_model import DUTY_STEPS, WheelParams, quantise_duty
from host.control.smc import DistributedSmc, duty_bounds
from host.control.tracker import kanayama, wheel_speeds
from host.control.trajectory import PathClock, TeamPath
from host.estimation.estimator import LEFT_WHEEL, RIGHT_WHEEL, Diagnosis
from host.estimation.severity import Severity
from host.team.bus import Bus
from host.team.config import TeamControllerConfig
from host.team.graph import TeamGraph
from host.team.health import TeamView
from host.team.messages import ErrorMessage, StatusMessage
from host.team.neighbours import NeighbourWeights, message_weight


@dataclass(slots=True)
class WheelCommand:
    """What goes into one COMMAND: integer duties in −255..255 and the enable flag."""

    duty_right: int
    duty_left: int
    enable: bool


@dataclass(slots=True)
class AgentStatus:
    """One robot's team-level state after a tick, for logging."""

    excluded: bool
    members: tuple[int, ...]
    health_vector: tuple[int, ...]  # NR_i in id order of the other robots
    zeta_broadcast: float
    zeta_team: float
    path_s: float
    reference: RobotReference | None
    wheel_reference: tuple[float, float]
    error: tuple[float, float]
    gamma: tuple[float, float]
    torque: tuple[float, float]
    unreachable: bool = False  # the runtime cannot reach the robot (not a fault)
    hold: bool = False  # the team is held: the gateway link is lost


class RobotAgent:
    def __init__(self, robot: int, team: list[int], cfg: TeamControllerConfig, bus: Bus, path: TeamPath,
                 graph: TeamGraph, wheel_params: WheelParams | None = None) -> None:
        self.robot = robot
        self.cfg = cfg
        self.bus = bus
        self._mailbox_row = getattr(bus, "mailbox_row", None)  # the fast read path, if the bus has it
        self._position: dict[int, int] = getattr(bus, "position", {})  # robot id -> mailbox column
        self._ages = NeighbourWeights(bus, cfg.team) if hasattr(bus, "mailbox_times") else None
        self.path = path
        self.graph = graph
        self.dyn = WheelDynamics.from_config(cfg.robot)
        # the SMC's inverse motor model: the robot's calibrated wheels (host.calibrate), else nominal
        self.smc = DistributedSmc(cfg.smc, self.dyn, cfg.robot.motor, wheel_params)
        self.view = TeamView(robot, team)
        self.clock = PathClock()
        self.tick_no = 0
        self.t = 0.0
        self.excluded = False
        self.unreachable = False
        self.hold = False
        self._last_duty = (0, 0)  # the last COMMAND's duties (right, left), 0 when disabled
        self.members: tuple[int, ...] = tuple(sorted(team))
        self._neighbours = graph.neighbours(robot, self.members)
        self._offset_from = assign_offset(cfg.formation, self.members, robot)
        self._offset_to = self._offset_from
        self._blend_start = 0.0
        self._sent: tuple[float, int] | None = None  # (ζ, health) of the last status sent
        self._sent_tick = 0
        bus.subscribe_errors(robot, graph.neighbours(robot, team))
        self.status: AgentStatus | None = None
        self._nr = tuple(self.view.health_vector())

    def readmit(self) -> None:
        """Operator decision: clear a latched exclusion (the caller also resets the estimator row)."""
        self.excluded = False
        self.smc.reset()
        self._update_members()

    def set_unreachable(self, unreachable: bool) -> None:
        """The runtime lost (True) or regained (False) the robot's radio; it leaves or rejoins the team."""
        if unreachable != self.unreachable:
            self.unreachable = unreachable
            self.smc.reset()
            self._update_members()

    def set_hold(self, hold: bool) -> None:
        """Hold the team (the gateway link is lost): the path clock stops, the motors are commanded 0."""
        if hold != self.hold:
            self.hold = hold
            self.smc.reset()

    def rebase(self, s: float) -> None:
        """Move the path clock to ``s`` (the runtime's re-base after a link loss: no catch-up)."""
        self.clock.s = s

    def commanded(self, cmd: WheelCommand) -> None:
        """The COMMAND actually sent for this tick (the duty rate limit starts from it next tick)."""
        self._last_duty = (cmd.duty_right, cmd.duty_left) if cmd.enable else (0, 0)

    def offset(self) -> tuple[float, float]:
        """The robot's current formation offset (forward, left), blended after a change."""
        T = self.cfg.formation.transition_time
        k = 1.0 if T <= 0 else min(max((self.t - self._blend_start) / T, 0.0), 1.0)
        a, b = self._offset_from, self._offset_to
        return a[0] + k * (b[0] - a[0]), a[1] + k * (b[1] - a[1])

    def _update_members(self) -> None:
        others = [r for r in self.view.healthy() if r != self.robot]
        out = self.excluded or self.unreachable
        members = tuple(sorted(others + ([] if out else [self.robot])))
        if members != self.members:
            if not out:
                self._offset_from = self.offset()
                self._offset_to = assign_offset(self.cfg.formation, members, self.robot)
                self._blend_start = self.t
            self.members = members
            self._neighbours = self.graph.neighbours(self.robot, members)

    def _publish_status(self, zeta: float, health: int) -> None:
        team = self.cfg.team
        due = self.tick_no - self._sent_tick >= team.status_period
        if (self._sent is None or due or health != self._sent[1]
                or abs(zeta - self._sent[0]) >= team.zeta_quantum or (zeta == 0.0) != (self._sent[0] == 0.0)):
            self.bus.publish(StatusMessage(self.robot, self.tick_no, zeta, health))
            self._sent = (zeta, health)
            self._sent_tick = self.tick_no

    def tick(self, diag: Diagnosis, eta_out: tuple[float, float], dt: float,
             pose: tuple[float, float, float] | list[float] | None = None,
             supply: float | None = None) -> WheelCommand:
        """One control tick: diag is this robot's diagnosis, eta_out its wheel speeds (measured or
        predicted), dt the tick length in seconds, pose the estimate carried to the present (None:
        the diagnosis's pose is current), supply the robot's battery voltage (None: nominal).
        :meth:`control`, its duties quantised as the COMMAND, and :meth:`commanded`."""
        d0, d1, enable = self.control(diag, eta_out, dt, pose, supply)
        cmd = WheelCommand(quantise_duty(d0), quantise_duty(d1), enable)
        self.commanded(cmd)
        return cmd

    def control(self, diag: Diagnosis, eta_out: tuple[float, float], dt: float,
                pose: tuple[float, float, float] | list[float] | None = None,
                supply: float | None = None) -> tuple[float, float, bool]:
        """The control tick (arguments as :meth:`tick`) up to the SMC's output: the (right, left) duty
        fractions in [−1, 1] and the enable flag.  The caller turns them into the COMMAND and reports
        it with :meth:`commanded` (host.team.controller.TeamController._motor_commands)."""
        self.tick_no += 1
        self.t += dt
        changed = self.view.apply(self.bus.status_events(self.robot))
        if not self.excluded and diag.severe_confirmed:
            self.excluded = True
            changed = True
        if changed:
            self._update_members()
            self._nr = tuple(self.view.health_vector())
        zeta_team = self.view.zeta_team
        s = self.clock.advance(0.0 if self.hold else dt, zeta_team)
        own_zeta = diag.zeta if diag.severity != Severity.HEALTHY else 0.0
        if self.excluded or self.unreachable or self.hold or not diag.initialised:
            e = (0.0, 0.0)
            self._publish_status(own_zeta, 0 if self.excluded or self.unreachable else 1)
            self.bus.publish(ErrorMessage(self.robot, self.tick_no, e))
            self.status = AgentStatus(self.excluded, self.members, self._nr, own_zeta,
                                      zeta_team, s, None, (0.0, 0.0), e, (0.0, 0.0), (0.0, 0.0),
                                      self.unreachable, self.hold)
            return 0.0, 0.0, not (self.excluded or self.unreachable)
        cfg = self.cfg
        ref = robot_reference(self.path, s, self.clock.rate, self.offset())
        x, y, phi = diag.pose_tuple if pose is None else pose
        v, w = kanayama(ref, x, y, phi, cfg.tracker)
        eta_ref = wheel_speeds(v, w, cfg.robot.r, cfg.robot.L, cfg.tracker.wheel_speed_limit)
        e = (eta_out[0] - eta_ref[0], eta_out[1] - eta_ref[1])
        g0 = g1 = 0.0
        row = self._mailbox_row
        if row is not None and self._ages is not None:  # the bus's mailbox as lists: the same values
            values = row(self.robot)[0]
            aw = self._ages.row(self._position[self.robot], self.tick_no, self.t)  # age weights, rule 9
            position = self._position
            for j, a in self._neighbours.items():
                c = position.get(j)
                if c is None or not aw[c]:
                    continue
                a *= aw[c]
                g0 += a * (e[0] - values[c][0])
                g1 += a * (e[1] - values[c][1])
        else:
            inbox = self.bus.errors(self.robot)
            for j, a in self._neighbours.items():
                msg = inbox.get(j)
                w = 0.0 if msg is None else message_weight(msg.sample_time, msg.tick, self.tick_no, self.t,
                                                           cfg.team)
                if not w:
                    continue
                a *= w
                g0 += a * (e[0] - msg.error[0])
                g1 += a * (e[1] - msg.error[1])
        theta = (1.0, 1.0)
        if diag.isolated == RIGHT_WHEEL:
            theta = (diag.theta_tuple[0], 1.0)
        elif diag.isolated == LEFT_WHEEL:
            theta = (1.0, diag.theta_tuple[1])
        bounds = duty_bounds(self._last_duty, cfg.smc.max_duty_step, DUTY_STEPS)
        out = self.smc.step(eta_out, eta_ref, e, (g0, g1), theta, dt, supply, bounds)
        self._publish_status(own_zeta, 1)
        self.bus.publish(ErrorMessage(self.robot, self.tick_no, e))
        self.status = AgentStatus(False, self.members, self._nr, own_zeta,
                                  zeta_team, s, ref, eta_ref, e, (g0, g1), out.torque)
        return out.duty[0], out.duty[1], True
