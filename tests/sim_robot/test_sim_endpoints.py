"""sim_robot.endpoints and sim_robot.server: bytes really flow over a pty, a socket, in-process.

No sleeps: every wait is a select() with a bounded timeout on bytes already written.
"""

from __future__ import annotations

import select
import socket
import time
from collections.abc import Callable

import pytest
import serial
from sim_helpers import command, gateway, of_type

import protocol
from sim_robot.endpoints import (
    InProcessEndpoint,
    PtyEndpoint,
    SocketEndpoint,
    open_in_process,
    parse_port,
)
from sim_robot.errors import EndpointError
from sim_robot.server import Server

TIMEOUT = 2.0  # bound on any wait for bytes already written


def pump(
    server: Server,
    read_client: Callable[[], bytes],
    client_fd: int,
    dec: protocol.FrameDecoder,
    until: Callable[[list], bool],
) -> list:
    """Step the server and read the client until ``until(messages)``, within TIMEOUT."""
    got: list = []
    deadline = time.monotonic() + TIMEOUT
    while time.monotonic() < deadline:
        server.step()
        ready, _, _ = select.select([client_fd, server.endpoint.fileno()], [], [], 0.02)
        if client_fd in ready:
            got += dec.feed(read_client())
        if until(got):
            return got
    raise AssertionError(f"timed out; got {got}")


def commands(seq: int) -> bytes:
    return b"".join(command(a, seq) for a in (1, 2, 3, 4))


def has(cls: type) -> Callable[[list], bool]:
    return lambda msgs: any(isinstance(m, cls) for m in msgs)


def test_pty_carries_bytes_both_ways_with_pyserial() -> None:
    ep = PtyEndpoint()
    server = Server(gateway(policy="host"), ep, realtime=False)
    try:
        server.step()
        assert not ep.connected  # nobody has opened the slave yet
        port = serial.Serial(ep.path, baudrate=1_000_000, timeout=0)
        try:
            dec = protocol.FrameDecoder()

            def read() -> bytes:
                return port.read(4096)

            got = pump(server, read, port.fileno(), dec, has(protocol.Ready))  # announced on connect
            assert ep.connected and server.clients == 1
            port.write(
                protocol.encode_frame(protocol.Hello(protocol_version=1, schema_hash=protocol.SCHEMA_HASH))
            )
            got = pump(server, read, port.fileno(), dec, has(protocol.Ready))
            port.write(commands(1) + commands(2))  # two lockstep ticks
            got = pump(server, read, port.fileno(), dec, lambda m: len(of_type(m, protocol.LinkStats)) == 2)
            assert len(of_type(got, protocol.Telemetry)) == 4  # the second tick's ACKs
            assert len(of_type(got, protocol.Pose)) == 8
            assert server.gateway.now_us == 20_000
            assert dec.errors == 0
        finally:
            port.close()
        deadline = time.monotonic() + TIMEOUT
        while ep.connected and time.monotonic() < deadline:
            server.step()
            select.select([], [], [], 0.01)
        assert not ep.connected  # the client's close is seen
    finally:
        ep.close()


def test_socket_carries_bytes_both_ways() -> None:
    ep = SocketEndpoint("127.0.0.1", 0)
    assert ep.describe() == f"socket://127.0.0.1:{ep.port}" and ep.port > 0
    server = Server(gateway(policy="host"), ep, realtime=False)
    client = socket.create_connection(("127.0.0.1", ep.port), timeout=TIMEOUT)
    client.setblocking(False)
    try:
        dec = protocol.FrameDecoder()

        def read() -> bytes:
            try:
                return client.recv(65536)
            except BlockingIOError:
                return b""

        pump(server, read, client.fileno(), dec, has(protocol.Ready))
        client.sendall(commands(1) + commands(2) + commands(3))
        got = pump(server, read, client.fileno(), dec, lambda m: len(of_type(m, protocol.LinkStats)) == 3)
        assert len(of_type(got, protocol.Telemetry)) == 8
        client.close()
        deadline = time.monotonic() + TIMEOUT
        while ep.connected and time.monotonic() < deadline:
            server.step()
            select.select([ep.fileno()], [], [], 0.01)
        assert not ep.connected
        # a second client is accepted and greeted
        client = socket.create_connection(("127.0.0.1", ep.port), timeout=TIMEOUT)
        client.setblocking(False)
        pump(server, read, client.fileno(), protocol.FrameDecoder(), has(protocol.Ready))
        assert server.clients == 2
    finally:
        client.close()
        ep.close()


def test_realtime_server_follows_its_clock() -> None:
    now = [100.0]
    ep = SocketEndpoint("127.0.0.1", 0)
    try:
        server = Server(gateway(), ep, realtime=True, clock=lambda: now[0])
        server.step()
        assert server.gateway.now_us == 0
        now[0] += 0.055
        server.step()
        assert server.gateway.now_us == 50_000  # five whole 10 ms ticks
        now[0] += 0.005
        server.step()
        assert server.gateway.now_us == 60_000
    finally:
        ep.close()


def test_in_process_endpoint_is_file_like_and_lockstep() -> None:
    ep = InProcessEndpoint(gateway())
    dec = protocol.FrameDecoder()
    assert isinstance(dec.feed(ep.read())[0], protocol.Ready)
    assert ep.in_waiting == 0
    assert ep.write(commands(1)) == len(commands(1))
    assert ep.advance(0.025) == 2 and ep.time == pytest.approx(0.02)
    assert ep.advance(0.005) == 1  # the carried 5 ms complete the third tick
    assert ep.advance_to(0.1) == 7
    assert ep.in_waiting > 0
    msgs = dec.feed(ep.read(10) + ep.read())
    assert len(of_type(msgs, protocol.LinkStats)) == 10
    ep.close()
    with pytest.raises(EndpointError):
        ep.write(b"\x00")


def test_open_in_process_runs_a_shipped_scenario() -> None:
    ep = open_in_process("partial_fault", seed=3)
    assert ep.gateway.seed == 3
    assert sorted(ep.gateway.robots) == [1, 2, 3, 4]


@pytest.mark.parametrize(
    ("spec", "kind", "host", "port"),
    [
        ("pty", "pty", "127.0.0.1", 0),
        ("socket://127.0.0.1:5760", "socket", "127.0.0.1", 5760),
        ("socket://:0", "socket", "127.0.0.1", 0),
        ("socket://[::1]:9", "socket", "::1", 9),
    ],
)
def test_parse_port(spec: str, kind: str, host: str, port: int) -> None:
    p = parse_port(spec)
    assert (p.kind, p.host, p.port) == (kind, host, port)


@pytest.mark.parametrize("spec", ["tty", "socket://localhost", "socket://h:x", "socket://h:70000"])
def test_bad_ports_are_refused(spec: str) -> None:
    with pytest.raises(EndpointError, match="--port"):
        parse_port(spec)


def test_serve_runs_until_the_scenario_end_on_its_clock() -> None:
    from sim_robot.server import serve

    now = [0.0]

    def clock() -> float:
        now[0] += 0.004  # every read of the clock moves it 4 ms: a fake, deterministic wall clock
        return now[0]

    ep = SocketEndpoint("127.0.0.1", 0)
    lines: list[str] = []
    try:
        server = serve(
            gateway(),
            ep,
            realtime=True,
            until_s=0.1,
            on_status=lines.append,
            status_interval=0.02,
            poll_interval=0.0,
            clock=clock,
        )
    finally:
        ep.close()
    assert server.gateway.now_us == 100_000
    assert lines and lines[-1].startswith("t=")


def test_a_slow_client_loses_whole_frames_never_torn_ones(monkeypatch: pytest.MonkeyPatch) -> None:
    import sim_robot.endpoints as endpoints

    monkeypatch.setattr(endpoints, "MAX_PENDING", 4096)
    ep = PtyEndpoint()
    port = serial.Serial(ep.path, timeout=0)
    try:
        assert ep.accept()
        chunk = b"".join(
            protocol.encode_frame(protocol.Pose(robot=1, timestamp_ms=k, x=k, y=-k, heading=0))
            for k in range(10)
        )
        for _ in range(400):  # far more than the kernel buffer and the queue hold
            ep.send(chunk)
        assert ep.dropped > 0 and ep.dropped % len(chunk) == 0
        dec = protocol.FrameDecoder()
        got = 0
        deadline = time.monotonic() + TIMEOUT
        while time.monotonic() < deadline and got < 400 * 10 - ep.dropped // len(chunk) * 10:
            ep.flush()
            if select.select([port.fileno()], [], [], 0.02)[0]:
                got += len(dec.feed(port.read(65536)))
        assert dec.errors == 0
        assert got == 400 * 10 - ep.dropped // len(chunk) * 10
    finally:
        port.close()
        ep.close()
