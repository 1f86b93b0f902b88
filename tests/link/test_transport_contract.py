"""One contract, every transport backend (python-can's back-to-back tests are the model).

Each backend is opened against a peer that the test drives itself, in this thread:
a pty master, a loopback TCP server socket, the other end of a virtual channel,
pyserial's loop:// (which is its own peer), the in-process emulator (``sim://``, whose
gateway is made to echo), and the hostile wrapper with every rate 0 (``hostile:``, in front
of a virtual channel), which must then be transparent.  The peer echoes what it receives.
"""

from __future__ import annotations

import os
import select
import socket
import tty
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import pytest

import protocol
from host.link import LinkLostError, Transport, TransportClosedError, TransportError, open_transport


@dataclass
class Peer:
    pump: Callable[[], None]  # echo everything the peer has received so far
    hang_up: Callable[[], None] | None  # make the peer go away (None: the backend has no peer)


def _pty() -> Iterator[tuple[Transport, Peer]]:
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    t = open_transport(path, baudrate=500_000)
    os.close(slave)
    state = {"open": True}

    def pump() -> None:
        while state["open"] and select.select([master], [], [], 0.05)[0]:
            data = os.read(master, 4096)
            os.write(master, data)

    def hang_up() -> None:
        state["open"] = False
        os.close(master)

    yield t, Peer(pump, hang_up)
    t.close()
    if state["open"]:
        os.close(master)


def _socket() -> Iterator[tuple[Transport, Peer]]:
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    port = server.getsockname()[1]
    t = open_transport(f"socket://127.0.0.1:{port}")
    conn, _ = server.accept()
    conn.settimeout(0.05)

    def pump() -> None:
        while select.select([conn], [], [], 0.05)[0]:
            data = conn.recv(4096)
            if not data:
                return
            conn.sendall(data)

    def hang_up() -> None:
        conn.close()

    yield t, Peer(pump, hang_up)
    t.close()
    conn.close()
    server.close()


def _virtual() -> Iterator[tuple[Transport, Peer]]:
    t = open_transport("virtual://contract")
    other = open_transport("virtual://contract")

    def pump() -> None:
        other.write(other.read(0.0))

    yield t, Peer(pump, other.close)
    t.close()
    other.close()


def _loop() -> Iterator[tuple[Transport, Peer]]:
    t = open_transport("loop://")
    yield t, Peer(lambda: None, None)
    t.close()


def _sim() -> Iterator[tuple[Transport, Peer]]:
    """sim://: the transport under test is the in-process one; its far end is made an echo through
    the two calls every emulator endpoint makes on its gateway (``receive`` and ``read``)."""
    t = open_transport("sim://fault_free")
    gateway = t.gateway  # type: ignore[attr-defined]
    gateway.read()  # its boot READY: from here on the gateway is only the echoing far end
    echo = bytearray()

    def read(size: int = -1) -> bytes:
        n = len(echo) if size < 0 else min(size, len(echo))
        out = bytes(echo[:n])
        del echo[:n]
        return out

    gateway.receive = lambda data: echo.extend(data)
    gateway.read = read
    yield t, Peer(lambda: None, None)
    t.close()


def _hostile() -> Iterator[tuple[Transport, Peer]]:
    t = open_transport("hostile:flip=0,drop=0,dup=0,garbage=0,seed=5:virtual://contract-hostile")
    other = open_transport("virtual://contract-hostile")

    def pump() -> None:
        other.write(other.read(0.0))

    yield t, Peer(pump, other.close)
    t.close()
    other.close()


BACKENDS = {"pty": _pty, "socket": _socket, "virtual": _virtual, "loop": _loop, "sim": _sim,
            "hostile": _hostile}
UNDYING = ("loop://", "sim://")  # their peer is this process: it cannot go away


@pytest.fixture(params=sorted(BACKENDS))
def pair(request: pytest.FixtureRequest) -> Iterator[tuple[Transport, Peer]]:
    yield from BACKENDS[request.param]()


def _read_all(t: Transport, peer: Peer, want: int) -> bytes:
    got = b""
    for _ in range(200):  # bounded: each round waits at most 50 ms for bytes already sent
        peer.pump()
        got += t.read(timeout=0.05)
        if len(got) >= want:
            break
    return got


def test_frames_come_back_intact_and_in_order(pair: tuple[Transport, Peer]) -> None:
    t, peer = pair
    commands = [protocol.Command(robot=i % 32, seq=i, duty_left=i % 255, duty_right=-(i % 255), flags=1,
                                 expiry_ms=100) for i in range(300)]
    frames = [protocol.encode_frame(c) for c in commands]
    stream = b"".join(frames)
    echoed = b""
    for i in range(0, len(stream), 777):
        t.write(stream[i : i + 777])
        peer.pump()
        echoed += t.read(timeout=0.0)
    echoed += _read_all(t, peer, len(stream) - len(echoed))
    decoder = protocol.FrameDecoder()
    assert decoder.feed(echoed) == commands
    assert t.bytes_written == len(stream) == t.bytes_read


def test_read_with_nothing_pending_returns_empty(pair: tuple[Transport, Peer]) -> None:
    t, _ = pair
    assert t.read(timeout=0.0) == b""
    assert t.read(timeout=0.01) == b""


def test_close_is_idempotent_and_use_after_close_is_refused(pair: tuple[Transport, Peer]) -> None:
    t, _ = pair
    t.close()
    t.close()
    assert t.closed
    with pytest.raises(TransportClosedError):
        t.write(b"\x00")
    with pytest.raises(TransportClosedError):
        t.read()


def test_peer_going_away_is_link_lost(pair: tuple[Transport, Peer]) -> None:
    t, peer = pair
    if peer.hang_up is None:
        assert t.url.startswith(UNDYING)  # a backend that is its own peer cannot lose it
        return
    peer.hang_up()
    with pytest.raises(LinkLostError):
        for _ in range(50):  # the first write may still be buffered by the OS
            t.write(b"\x01\x02\x00")
            t.read(timeout=0.01)


@pytest.mark.parametrize(
    ("url", "words"),
    [("", "empty port URL"), ("bogus://x", "unknown scheme 'bogus'"), ("/dev/does-not-exist", "cannot open"),
     ("virtual://", "needs a channel name"), ("sim://", "needs a scenario"),
     ("sim://fault_free?speed=2", "unknown parameter"), ("sim://fault_free?clock=wall", "clock must be"),
     ("sim://no_such_scenario", "no_such_scenario"), ("hostile:flip=1e-4", "expected hostile:"),
     ("hostile:flip=2:loop://", "flip is a probability"),
     ("hostile:flop=1:loop://", "unknown hostile parameter"),
     ("hostile:seed=x:loop://", "seed must be an integer"), ("hostile:flip=nan:loop://", "must lie in 0..1"),
     ("hostile:dir=up:loop://", "dir must be"), ("hostile:seed=1,seed=2:loop://", "given twice"),
     ("hostile:seed=1:bogus://x", "unknown scheme 'bogus'")],
)
def test_bad_urls_are_clear_errors(url: str, words: str) -> None:
    with pytest.raises(TransportError) as info:
        open_transport(url)
    assert words in str(info.value)
