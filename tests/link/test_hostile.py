"""The hostile line (host/link/hostile.py): seeded, chunking-independent damage, counted exactly."""

from __future__ import annotations

import itertools
import math
from collections import Counter

import pytest

import protocol
from host.link import open_transport
from host.link.hostile import HostileTransport, parse_hostile_url

_names = itertools.count()


def _frames(n: int) -> list[bytes]:
    out = []
    for i in range(n):
        if i % 3:
            msg: protocol.Message = protocol.Command(robot=i % 32, seq=i & 0xFFFF, duty_left=i % 255,
                                                     duty_right=-(i % 200), flags=1, expiry_ms=100)
        else:
            msg = protocol.Telemetry(robot=i % 32, seq=i & 0xFF, timestamp_ms=i & 0xFFFF,
                                     last_command_seq=i & 0xFFFF, accel_x=i % 999, accel_y=-3, accel_z=16000,
                                     gyro_x=1, gyro_y=-1, gyro_z=i % 77, encoder_left=i, encoder_right=-i,
                                     battery=150, status=16)
        out.append(protocol.encode_frame(msg))
    return out


def _through(params: str, stream: bytes, chunk: int) -> tuple[bytes, HostileTransport]:
    """``stream`` written through a hostile tx direction in ``chunk``-byte writes; what the far end got."""
    name = f"virtual://hostile-{next(_names)}"
    t = open_transport(f"hostile:{params},dir=tx:{name}")
    far = open_transport(name)
    assert isinstance(t, HostileTransport)
    got = b""
    for i in range(0, len(stream), chunk):
        t.write(stream[i:i + chunk])
        got += far.read(0.0)
    t.close()
    far.close()
    return got, t


RATES = "flip=1e-3,drop=1e-3,dup=1e-3,dropframe=1e-3,dupframe=1e-3,garbage=0.02,seed=11"


def test_every_damaged_frame_is_one_counted_error_per_piece_and_nothing_else_is_lost() -> None:
    frames = _frames(6000)
    got, t = _through(RATES, b"".join(frames), 4096)
    c = t.tx
    assert c.frames == 6000 and c.bits_flipped > 100 and c.garbage_chunks > 60
    assert c.frames_damaged > 100 and c.frames_dropped > 0 and c.frames_duplicated > 0
    decoder = protocol.FrameDecoder()
    decoded = decoder.feed(got)
    assert decoder.errors == c.visible_errors  # every bit of damage the framing can see is counted
    sent = Counter(protocol.FrameDecoder().feed(b"".join(frames)))
    received = Counter(decoded)
    assert set(received) <= set(sent)  # damage never forges a message
    # only the damaged and the dropped ones are missing; a doubled good frame comes twice
    extra = len(decoded) - (c.frames - c.frames_lost)
    assert 0 < extra <= c.frames_duplicated
    assert sum((sent - received).values()) == c.frames_lost
    assert t.bytes_written == len(b"".join(frames))


def test_the_damage_does_not_depend_on_chunking() -> None:
    stream = b"".join(_frames(2000))
    outputs = {_through(RATES, stream, chunk)[0] for chunk in (1, 7, 64, 777, len(stream))}
    assert len(outputs) == 1


def test_a_resent_frame_does_not_shift_the_damage_of_what_follows() -> None:
    frames = _frames(3000)
    plain, _ = _through(RATES, b"".join(frames), 512)
    resent, _ = _through(RATES, b"".join(frames[:1500] + frames[1400:1500] + frames[1500:]), 512)
    # the same frames after the resend are damaged the same way: the tails agree
    tail = len(plain) // 3
    assert plain[-tail:] == resent[-tail:]


def test_the_rates_are_what_was_asked() -> None:
    frames = _frames(20000)
    bits = 8 * sum(len(f) - 1 for f in frames)
    _, t = _through("flip=1e-4,garbage=0.02,seed=3", b"".join(frames), 4096)
    expected = 1e-4 * bits
    assert abs(t.tx.bits_flipped - expected) < 5 * math.sqrt(expected)
    assert abs(t.tx.garbage_chunks - 400) < 5 * math.sqrt(400)
    assert t.tx.bytes_dropped == t.tx.bytes_duplicated == t.tx.frames_dropped == 0


def test_another_seed_is_other_damage_and_the_same_seed_the_same() -> None:
    stream = b"".join(_frames(1000))
    a = _through(RATES, stream, 100)[0]
    assert a == _through(RATES, stream, 3)[0]
    assert a != _through(RATES.replace("seed=11", "seed=12"), stream, 100)[0]


def test_one_direction_only() -> None:
    t = open_transport("hostile:flip=0.5,dir=rx,seed=1:loop://")
    frame = protocol.encode_frame(protocol.Estop(reason=1))
    t.write(frame)
    assert isinstance(t, HostileTransport) and t.tx.frames == 0  # writes pass untouched
    got = b""
    for _ in range(20):
        got += t.read(0.01)
        if got:
            break
    assert t.rx.frames == 1 and t.rx.bits_flipped > 0 and got != frame
    t.close()


def test_in_front_of_the_in_process_emulator_the_lockstep_hooks_pass_through() -> None:
    t = open_transport("hostile:flip=1e-4,seed=2:sim://fault_free")
    assert hasattr(t, "advance_to") and hasattr(t, "advance")
    t.advance_to(0.05)  # type: ignore[attr-defined]
    assert t.inner.gateway.now_us == 50_000  # type: ignore[attr-defined]
    t.close()


def test_the_url_is_parsed_into_the_damage() -> None:
    damage, inner = parse_hostile_url("hostile:flip=1e-4,drop=1e-3,garbage_max=40,seed=7:hostile::loop://")
    assert (damage.flip, damage.drop, damage.dup, damage.garbage_max, damage.seed) == (1e-4, 1e-3, 0.0, 40, 7)
    assert inner == "hostile::loop://"  # nests


@pytest.mark.parametrize("garbage_max", ["0", "256", "x"])
def test_bad_garbage_max_is_refused(garbage_max: str) -> None:
    from host.link import TransportError

    with pytest.raises(TransportError, match="garbage_max"):
        parse_hostile_url(f"hostile:garbage_max={garbage_max}:loop://")
