"""One gateway's robots of a team split across processes: the mission ``daftc agent --gateway K`` runs.

    m = GroupMission(MissionOptions(lab, "", robots=[3, 4], bus=zenoh_bus), ...)
    result = m.run()                # host.runtime.mission.Mission's run: handshake, ticks, summary
    m.command_digest                # {robot: sha256 hex of every COMMAND payload sent to it}

A :class:`GroupMission` is a :class:`host.runtime.mission.Mission` that drives only ``robots`` (whole
gateways of the lab's ``gateways:``, host.runtime.gateway_link.group_plan: one GatewayLink each,
their link loss, reconnects and reachability as in any mission), while its TeamController runs
those robots' agents in the whole team's graph; the other robots' agents run in other ``daftc
agent`` processes and reach these only through the team bus (host.team.bus_zenoh.ZenohBus).

Clocks.  Lockstep (every gateway in-process, ``sim://NAME?gateway=K``): the bus's clock marks
(``lockstep_peers``) make the processes tick together in simulated time, so the split team sends
every robot exactly the COMMANDs the one-process mission sends (tests/agent).  Wall (serial
ports): the controller's end-of-tick deliver does nothing and the bus delivers at the start of the
next tick instead, after the loop's wait, so a peer's message that lands meanwhile is read in the
tick it was meant for (docs/architecture.md, "Wall clock: where a neighbour's age comes from").

Start.  The one-process mission handshakes its gateways one after the other, and each gateway's
robots then idle, in simulated time, while the gateways after it handshake; a lockstep group does
the same after its own handshake (as many handshakes as the lab's later gateways that are not its
own, each as long as its own: equal on the emulator), so its robots start the first tick in the
state the one-process mission's do.  Wall clock: no such wait (the handshakes run side by side).

A wall-clock group starts its first tick at ``start_at`` (time.time(), the same for every process:
:class:`SharedStartClock`), so the processes' controller times, and so the sample times their
messages carry, are on one scale; without it a process's neighbours would look as old as the
difference of their start-ups (and be taken for silent).

Failures.  A peer process that ends (crash, Ctrl-C) takes its liveliness token with it: this
process stops waiting for it; its robots' messages stop, the bus's silence watch gives them health
0 after ``team_bus.silence_after_s`` and this process's agents re-form the formation without them
(the health logic); this mission drives on to its end, and its outcome is not ``completed``
(reasons ``peer_silent`` per silenced robot, ``peer_lost`` per peer that left before the end).
Its gateway's robots are not this process's business: their own process's failsafe (command
expiry) stops them.  ``exit_at`` ends this process abruptly (os._exit, no E-STOP, no goodbye) at
that mission time: how the tests crash an agent.
"""

from __future__ import annotations

import hashlib
import os
import time
from typing import Any

import protocol
from host.errors import TeamError
from host.runtime.mission import Mission, MissionOptions
from host.runtime.outcome import Reason
from protocol.codec import encode_payload

#: the exit status of a process ended by ``exit_at`` (a simulated crash)
CRASH_EXIT = 70


class GroupMission(Mission):
    """A mission for a group of a split team (module docstring); ``opts.robots`` None: the whole
    team (the one-process reference the tests compare with)."""

    def __init__(self, opts: MissionOptions, exit_at: float | None = None,
                 start_at: float | None = None) -> None:
        super().__init__(opts)
        self.exit_at = exit_at
        self.command_digest = {r: hashlib.sha256() for r in self.robots}
        self._bus_wait = 0.0  # wall seconds the bus's deliver spent (lockstep: waiting for the peers)
        bus, deliver = self.bus, self.bus.deliver
        self._deliver = deliver

        def timed() -> None:
            d0 = time.perf_counter()
            deliver()
            self._bus_wait += time.perf_counter() - d0

        # lockstep: the controller delivers at the end of its tick (the clock marks); wall: at the
        # start of the next one, the newest messages at the latest moment (module docstring)
        bus.deliver = timed if self.mode == "lockstep" else _no_deliver  # type: ignore[method-assign]
        self._timed_deliver = timed
        if self.mode == "lockstep" and opts.robots is not None:
            self._start_like_one_process()
        if self.mode == "wall" and start_at is not None:
            self.clock = shared = SharedStartClock(self.clock, start_at)
            last = self.links[-1].session
            handshake = last.handshake

            def then_arm(*args: Any, **kwargs: Any) -> Any:
                ready = handshake(*args, **kwargs)
                shared.arm()  # the loop's first reading of the clock waits for the shared start
                return ready

            last.handshake = then_arm  # type: ignore[method-assign]

    def _start_like_one_process(self) -> None:
        """Lockstep start (module docstring, "Start"): after each of its gateways' handshakes, spend
        the simulated time the one-process mission spends on the handshakes of the lab's gateways
        that come next and are not this group's (each as long as this one's)."""
        ports = [e.port for e in self.cfg.gateways]
        mine = [ports.index(gw.port) for gw in self.links]
        for j, gw in enumerate(self.links):
            nxt = mine[j + 1] if j + 1 < len(mine) else len(ports)
            others = nxt - mine[j] - 1  # the gateways handshaken between this one and the next of ours
            if others <= 0:
                continue
            session = gw.session
            handshake = session.handshake

            def wrapped(*args: Any, _handshake: Any = handshake, _n: int = others, **kwargs: Any) -> Any:
                t0 = self.clock.now()
                ready = _handshake(*args, **kwargs)
                self.clock.spend(_n * (self.clock.now() - t0))
                return ready

            session.handshake = wrapped  # type: ignore[method-assign]

    def _tick(self, k: int, t_sched: float) -> bool:
        if self.exit_at is not None and k * self.period >= self.exit_at - 1e-9:
            os._exit(CRASH_EXIT)  # a crash: nothing closed, nothing said (module docstring)
        if self.mode == "wall":
            self._timed_deliver()
        return super()._tick(k, t_sched)

    def _commands(self, wheel_cmds: dict[int, Any]) -> list[protocol.Message]:
        out = super()._commands(wheel_cmds)
        for gw in self.links:  # the payload each robot's COMMAND goes out with (radio ids)
            for msg in gw.outgoing(out):  # type: ignore[arg-type]
                self.command_digest[gw.team_of[msg.robot]].update(encode_payload(msg))
        return out

    def _compute_time(self) -> float:
        """Lockstep: the host's own time, without the gateway's and the peers' waits."""
        return super()._compute_time() - self._bus_wait

    def outcome_reasons(self, stats: Any = None) -> list[Reason]:
        reasons = super().outcome_reasons(stats)
        mine = set(self.robots)
        seen: set[int] = set()
        for robot, t in getattr(self.bus, "silenced_senders", ()):
            if robot in mine or robot in seen:
                continue
            seen.add(robot)
            reasons.append(Reason("peer_silent", f"robot {robot} (another agent process) went silent on "
                                                 f"the team bus (reported at t = {t:.2f} s); this "
                                                 "group's agents dropped it from the formation", robot))
        left = list(getattr(self.bus, "peers_left_at", ()))  # went without a goodbye: crashed
        if left:
            when = ", ".join("?" if t != t else f"{t:.2f}" for t in left)
            reasons.append(Reason("peer_lost", f"{len(left)} agent process(es) of this mission left the "
                                               f"team bus without closing it (crashed or killed; at "
                                               f"t = {when} s)"))
        return reasons

    def digests(self) -> dict[int, str]:
        return {r: h.hexdigest() for r, h in self.command_digest.items()}

    def members(self) -> dict[int, list[int]]:
        """Each robot's formation members at the end (its agent's view of the team)."""
        out = {}
        for r in self.robots:
            status = self.controller.diagnostics[r].status if r in self.controller.diagnostics else None
            out[r] = sorted(status.members) if status is not None else []
        return out


class SharedStartClock:
    """A mission's wall clock whose first reading after :meth:`arm` waits until ``start_at``
    (time.time(), shared by the processes of a split team), so that every process's first tick,
    and so its controller time 0, is the same instant: their sample times are on one scale."""

    def __init__(self, inner: Any, start_at: float) -> None:
        self.inner, self.start_at, self.armed = inner, float(start_at), False

    def arm(self) -> None:
        self.armed = True

    def now(self) -> float:
        if self.armed:
            self.armed = False
            delay = self.start_at - time.time()
            if delay < 0:
                raise TeamError(f"the shared start (--start-at) passed {-delay:.2f} s before this agent "
                                "process was ready: give every process a later one")
            self.inner.sleep_until(self.inner.now() + delay)
        return float(self.inner.now())

    def sleep_until(self, t: float) -> None:
        self.inner.sleep_until(t)


def _no_deliver() -> None:
    """The controller's end-of-tick deliver in wall clock (GroupMission delivers at the tick's start)."""
