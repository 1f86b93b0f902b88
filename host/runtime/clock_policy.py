"""Which clock a mission runs on, and how the gateway keeps in step with it.

``lockstep`` runs on a :class:`SimClock`.  With the in-process emulator (``sim://``) the clock
advances the emulator directly (its ``advance_to`` is a hook of the clock).  With a stream (a pty
or ``socket://`` to ``daftc sim``, whose lockstep gateway ticks when every robot's command has
arrived), the host waits each tick for the gateway's LINK_STATS, the last frame of a gateway tick
(``stream_lockstep``).  ``wall`` runs on the monotonic clock (real hardware, ``daftc sim --realtime``).
``auto`` is lockstep for the in-process emulator, wall otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass

from host.link import Transport
from host.link.errors import LinkError
from host.runtime.clock import Clock, SimClock, WallClock

CLOCKS = ("auto", "lockstep", "wall")


def is_inprocess(transport: Transport) -> bool:
    """Does ``transport`` run the emulator in this process (time moves only when advanced)?"""
    return hasattr(transport, "advance")


@dataclass(frozen=True)
class ClockPolicy:
    mode: str  # lockstep | wall
    clock: Clock
    inprocess: bool  # the emulator runs in this process, advanced by the clock
    stream_lockstep: bool  # lockstep against a gateway in another process: wait for its tick

    def attach(self, transport: Transport) -> None:
        """Let the clock drive ``transport``'s emulator (in-process only; replaces an older hook)."""
        if isinstance(self.clock, SimClock) and hasattr(transport, "advance_to"):
            self.clock.advance_hooks[:] = [transport.advance_to]


def choose_clock(requested: str, port: str, transport: Transport) -> ClockPolicy:
    """The clock for ``requested`` (auto | lockstep | wall) on ``transport``; LinkError if it cannot be."""
    inprocess = is_inprocess(transport)
    mode = requested
    if mode == "auto":
        mode = "lockstep" if inprocess else "wall"
    if mode not in ("lockstep", "wall"):
        raise LinkError(f"unknown clock {mode!r}: use lockstep or wall")
    if inprocess and mode != "lockstep":
        raise LinkError(f"{port}: the in-process emulator runs in lockstep only")
    clock: Clock = SimClock() if mode == "lockstep" else WallClock()
    policy = ClockPolicy(mode, clock, inprocess, mode == "lockstep" and not inprocess)
    if inprocess:
        policy.attach(transport)
    return policy
