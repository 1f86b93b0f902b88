"""Losing and regaining the gateway link.

LINK LOST: a read or write fails, or the gateway sends no good frame for more than
``gateway.silence_ticks`` ticks (:class:`LinkWatch`).  The host then attempts an E-STOP at once;
whether or not it gets through, every robot stops by its own failsafe once its last command
expires (``loop.command_expiry_ms`` after it was sent: ``LinkLoss.robots_stopped_by_s``).

``gateway.on_link_loss`` decides what follows:

``abort`` (the default)  the mission ends, outcome ``aborted``.
``resume``               the team is held (path clocks stop, duties 0); the port is reopened by
                         URL every ``interval_s`` of the mission's clock (:class:`Reconnector`: a new
                         session, HELLO/READY and CONFIG again: an Arduino resets when its port
                         opens, a restarted gateway has no configuration); the held commands
                         (enable, duty 0) re-arm the robots; once every member has a fresh
                         measurement the reference is re-based at the robots' positions
                         (:mod:`host.team.rebase`) and the team drives on.  Outcome ``degraded``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from host.link import Transport, open_transport
from host.link.session import GatewaySession, RadioSettings
from host.runtime.clock import Clock


@dataclass
class Reconnector:
    """Reopens ``port`` at most once per ``interval_s`` and hands back a handshaken session."""

    port: str
    baudrate: int
    robots: list[int]
    radio: RadioSettings
    handshake_timeout_s: float
    interval_s: float
    read_timeout: float = 0.0  # the new session's handshake read timeout (a gateway in another process: > 0)
    next_try: float = 0.0
    #: GatewaySession keywords the new session gets too (the unit sealer/opener: host/link/secure.py)
    session_hooks: dict[str, Any] = field(default_factory=dict)

    def due(self, now: float) -> bool:
        """Is a new attempt due at clock time ``now``?  (Starts the next interval if so.)"""
        if now < self.next_try:
            return False
        self.next_try = now + self.interval_s
        return True

    def reopen(
        self, old: Transport, clock: Clock, attach: Callable[[Transport], None]
    ) -> tuple[Transport, GatewaySession]:
        """Close ``old``, open the port again, attach it to the clock and handshake (LinkError if not)."""
        old.close()
        transport = open_transport(self.port, baudrate=self.baudrate)
        try:
            attach(transport)
            session = GatewaySession(transport, clock, self.robots, self.radio, **self.session_hooks)
            session.read_timeout = self.read_timeout
            session.handshake(timeout_s=self.handshake_timeout_s)
        except BaseException:
            transport.close()
            raise
        return transport, session


@dataclass
class LinkLoss:
    """One interval without the gateway (mission times in seconds)."""

    detected_s: float  # when the host declared it lost
    last_heard_s: float  # the last tick the gateway was heard (or the link failed)
    reason: str
    robots_stopped_by_s: float  # the last command sent + its expiry: every robot's failsafe has acted
    end_s: float | None = None  # reconnected (None: not within the mission)
    gateway: str = ""  # which gateway, with several (host.runtime.gateway_link); "": the one

    def as_dict(self) -> dict[str, float | str | None]:
        out: dict[str, float | str | None] = {
            "detected_s": self.detected_s, "last_heard_s": self.last_heard_s, "end_s": self.end_s,
            "robots_stopped_by_s": self.robots_stopped_by_s, "reason": self.reason}
        if self.gateway:
            out["gateway"] = self.gateway
        return out


@dataclass
class LinkWatch:
    """Is the gateway there?  Silence for more than ``silence_ticks`` ticks, or a failed read or
    write, means LINK LOST.  ``policy`` says what follows: ``abort`` ends the mission, ``resume``
    reconnects, re-arms and re-bases the reference (the runtime acts; this only keeps the state)."""

    silence_ticks: int
    policy: str  # abort | resume
    up: bool = True
    rearming: bool = False  # reconnected: held until every member has a fresh measurement
    silent: int = 0  # ticks in a row without a good frame from the gateway
    last_heard_s: float = 0.0
    losses: list[LinkLoss] = field(default_factory=list)
    reconnected_at: list[float] = field(default_factory=list)
    estop_attempts: list[dict[str, float | bool | str]] = field(default_factory=list)
    name: str = ""  # the gateway's name with several gateways (LinkLoss.gateway); "": the one

    def silent_too_long(self, t: float, frames: int) -> bool:
        """``frames`` good frames arrived in the tick at ``t``; True once silence passes the bound."""
        if frames:
            self.silent = 0
            self.last_heard_s = t
            return False
        self.silent += 1
        return self.silent > self.silence_ticks

    def lost(self, t: float, reason: str, robots_stopped_by_s: float) -> LinkLoss:
        self.up = False
        self.rearming = False
        loss = LinkLoss(t, self.last_heard_s, reason, robots_stopped_by_s, gateway=self.name)
        self.losses.append(loss)
        return loss

    def restored(self, t: float) -> None:
        self.up = True
        self.rearming = self.policy == "resume"
        self.silent = 0
        self.last_heard_s = t
        self.reconnected_at.append(t)
        if self.losses and self.losses[-1].end_s is None:
            self.losses[-1].end_s = t
