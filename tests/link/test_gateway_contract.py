"""One gateway contract, every way of reaching an emulated gateway.

The byte-pipe contract (test_transport_contract.py) covers the transports themselves; this
suite checks that every transport that leads to a *gateway* gives the same conversation:
the handshake, CONFIG acknowledged, a COMMAND per robot answered with TELEMETRY and
LINK_STATS, garbage counted.  Backends: ``sim://`` (in-process), and a separate
``daftc sim`` process in lockstep over a pty and over ``socket://``.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

import protocol
from host.link import Transport, open_transport
from host.link.session import GatewaySession
from host.runtime.clock import SimClock
from sim_robot.spawn import SimProcess

ROBOTS = [1, 2, 3, 4]


def _sim_process(port: str) -> Iterator[tuple[Transport, SimClock, float]]:
    with SimProcess("fault_free", port) as sim:
        t = open_transport(sim.endpoint)
        yield t, SimClock(), 0.05
        t.close()


def _inprocess() -> Iterator[tuple[Transport, SimClock, float]]:
    t = open_transport("sim://fault_free")
    clock = SimClock()
    clock.advance_hooks.append(t.advance_to)  # type: ignore[attr-defined]
    yield t, clock, 0.0
    t.close()


BACKENDS = {
    "sim": _inprocess,
    "pty": lambda: _sim_process("pty"),
    "socket": lambda: _sim_process("socket://127.0.0.1:0"),
}


@pytest.fixture(params=sorted(BACKENDS), scope="module")
def gateway(request: pytest.FixtureRequest) -> Iterator[tuple[GatewaySession, SimClock]]:
    gen = BACKENDS[request.param]()
    transport, clock, read_timeout = next(gen)
    session = GatewaySession(transport, clock, ROBOTS)
    session.read_timeout = read_timeout
    yield session, clock
    next(gen, None)


def _exchange(session: GatewaySession, clock: SimClock, seq: int) -> list[protocol.Message]:
    session.send(
        protocol.Command(robot=r, seq=seq, duty_left=40, duty_right=40, flags=1, expiry_ms=100)
        for r in ROBOTS
    )
    got: list[protocol.Message] = []
    for _ in range(40):  # bounded: each round is one 10 ms step (and at most 50 ms of wall time)
        clock.spend(0.01)
        got += session.decoder.feed(session.transport.read(session.read_timeout))
        if any(isinstance(m, protocol.LinkStats) for m in got):
            break
    return got


def test_handshake_and_config(gateway: tuple[GatewaySession, SimClock]) -> None:
    session, _ = gateway
    ready = session.ready or session.handshake(timeout_s=2.0)
    assert ready.role == protocol.Role.GATEWAY and ready.schema_hash == protocol.SCHEMA_HASH
    assert ready.capabilities & protocol.Capabilities.EMULATED


def test_commands_bring_telemetry_and_link_stats(gateway: tuple[GatewaySession, SimClock]) -> None:
    session, clock = gateway
    if session.ready is None:
        session.handshake(timeout_s=2.0)
    seen: set[int] = set()
    stats = 0
    for seq in range(1, 8):
        for m in _exchange(session, clock, seq):
            if isinstance(m, protocol.Telemetry):
                seen.add(m.robot)
            stats += isinstance(m, protocol.LinkStats)
    assert seen == set(ROBOTS) and stats >= 5
    assert session.decoder.errors == 0


def test_garbage_is_counted_and_the_gateway_keeps_answering(gateway: tuple[GatewaySession, SimClock]) -> None:
    session, clock = gateway
    if session.ready is None:
        session.handshake(timeout_s=2.0)
    session.transport.write(b"\x42" * 40 + b"\x00" + b"\x07\x01\x99\x00")
    got = _exchange(session, clock, 100)
    got += _exchange(session, clock, 101)
    assert any(isinstance(m, protocol.Telemetry) for m in got)
    counted = [
        m.serial_crc_errors + m.serial_framing_errors + m.serial_unknown
        for m in got
        if isinstance(m, protocol.LinkStats)
    ]
    assert counted and counted[-1] >= 2  # the gateway counted both bad frames, and reports them
