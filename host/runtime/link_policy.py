"""Losing and regaining the gateway link.

A lost link (USB unplugged, ``daftc sim`` gone) is reopened by URL every ``interval_s`` of the
mission's clock; meanwhile the robots stop by their own failsafe (their last command expires) and
the estimators predict through the gap.  A reopened link gets a new session: HELLO/READY and CONFIG
again (an Arduino resets when its port opens, and a restarted gateway has no configuration).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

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
    next_try: float = 0.0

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
            session = GatewaySession(transport, clock, self.robots, self.radio)
            session.handshake(timeout_s=self.handshake_timeout_s)
        except BaseException:
            transport.close()
            raise
        return transport, session
