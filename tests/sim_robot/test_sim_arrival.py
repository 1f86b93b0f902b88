"""sim_robot.arrival: gateway -> host frames arriving late (seeded, FIFO, default off)."""

from __future__ import annotations

import math

import pytest

import protocol
from sim_robot.arrival import ArrivalJitter, JitteredGateway, arrival_rng
from sim_robot.errors import ParameterError, ScenarioError
from sim_robot.gateway import Gateway
from sim_robot.scenario import parse_scenario

BASE = """
seed: 11
tick_ms: 10
defaults:
  link: {loss: 0.05}
robots:
  - {id: 1, pose: [0.0, 0.5, 0.0]}
  - {id: 2, pose: [0.0, -0.5, 0.0]}
"""
TICK_US = 10_000


def _drive(gw: object, ticks: int) -> list[tuple[int, bytes]]:
    """Advance tick by tick with commands flowing, reading after each tick like the host does;
    returns (tick number, bytes read) per tick."""
    gw.receive(gw.config_frame())  # type: ignore[attr-defined]  # the host's CONFIG: the team
    out = []
    for k in range(1, ticks + 1):
        for r in (1, 2):
            cmd = protocol.Command(robot=r, seq=k & 0xFFFF, duty_left=60, duty_right=60,
                                   flags=int(protocol.CommandFlags.ENABLE), expiry_ms=100)
            gw.receive(protocol.encode_frame(cmd))  # type: ignore[attr-defined]
        gw.advance_to(k * TICK_US)  # type: ignore[attr-defined]
        out.append((k, gw.read()))  # type: ignore[attr-defined]
    return out


def _frames(data: bytes) -> list[bytes]:
    parts = data.split(b"\x00")
    assert parts[-1] == b"", "a read must end on a whole frame"
    return [p + b"\x00" for p in parts[:-1]]


def test_off_by_default_is_the_plain_gateway_and_byte_identical() -> None:
    s = parse_scenario(BASE)
    assert s.arrival_jitter is None
    gw = s.gateway()
    assert type(gw) is Gateway
    explicit_null = parse_scenario(BASE + "arrival_jitter: null\n")
    assert explicit_null.arrival_jitter is None
    assert _drive(gw, 60) == _drive(explicit_null.gateway(), 60)


def test_jitter_delays_frames_keeps_fifo_and_loses_nothing() -> None:
    plain = _drive(parse_scenario(BASE).gateway(), 300)
    s = parse_scenario(BASE + "arrival_jitter: {max_ms: 15, fraction: 0.3}\n")
    assert s.arrival_jitter == ArrivalJitter(15.0, 0.3)
    jgw = s.gateway()
    assert isinstance(jgw, JitteredGateway)
    jittered = _drive(jgw, 300)
    # the host's commands do not depend on what it read here, so the gateway's stream is the same:
    # jitter only moves frames to later reads, in order, whole, none lost or duplicated
    all_plain = b"".join(d for _, d in plain)
    all_jit = b"".join(d for _, d in jittered) + jgw.read()
    jgw.advance_to(400 * TICK_US)
    all_jit += jgw.read()
    assert all_plain == all_jit[: len(all_plain)]
    assert jgw.delayed > 0.2 * jgw.frames and jgw.delayed < 0.4 * jgw.frames
    # each frame arrives at most ceil(15 ms / 10 ms) = 2 ticks late; some arrive late
    plain_at = [(k, f) for k, d in plain for f in _frames(d)]
    jit_at = [(k, f) for k, d in jittered for f in _frames(d)]
    lateness = [kj - kp for (kp, fp), (kj, fj) in zip(plain_at, jit_at, strict=False) if fp == fj]
    assert len(lateness) == len(jit_at)  # same frames, same order
    assert min(lateness) == 0 and max(lateness) == math.ceil(15 / 10)
    assert 0 < sum(x > 0 for x in lateness) < len(lateness)


def test_jitter_is_seeded() -> None:
    text = BASE + "arrival_jitter: {max_ms: 8}\n"
    a = _drive(parse_scenario(text).gateway(), 100)
    b = _drive(parse_scenario(text).gateway(), 100)
    assert a == b
    c = _drive(parse_scenario(text).gateway(seed=12), 100)
    assert a != c
    # fraction defaults to 1: every frame of a tick is late, none is read in the tick it was written
    first = protocol.FrameDecoder().feed(a[0][1])
    # only what was written outside a tick: READY at boot, CONFIG's answer
    assert [type(m) for m in first] == [protocol.Ready, protocol.Error]
    plain = protocol.FrameDecoder().feed(_drive(parse_scenario(BASE).gateway(), 1)[0][1])
    assert any(isinstance(m, protocol.Pose) for m in plain)
    assert arrival_rng(11).random() == arrival_rng(11).random() != arrival_rng(12).random()


def test_ready_is_not_held_so_the_handshake_works() -> None:
    jgw = parse_scenario(BASE + "arrival_jitter: {max_ms: 20, fraction: 1.0}\n").gateway()
    frames = _frames(jgw.read())
    msgs = protocol.FrameDecoder().feed(b"".join(frames))
    assert any(isinstance(m, protocol.Ready) for m in msgs)


def test_jitter_partial_reads_stay_on_frame_boundaries() -> None:
    jgw = parse_scenario(BASE + "arrival_jitter: {max_ms: 5, fraction: 0.5}\n").gateway()
    _drive(jgw, 5)
    jgw.advance_to(50 * TICK_US)
    chunk = jgw.read(10)
    assert chunk.endswith(b"\x00") or chunk == b""
    assert jgw.pending_output >= 0


@pytest.mark.parametrize(
    ("entry", "key", "needle"),
    [
        ("arrival_jitter: {max_ms: 0}", "arrival_jitter", "max_ms"),
        ("arrival_jitter: {max_ms: -3}", "arrival_jitter", "max_ms"),
        ("arrival_jitter: {max_ms: 5, fraction: 1.5}", "arrival_jitter.fraction", "[0.0, 1.0]"),
        ("arrival_jitter: {fraction: 0.5}", "arrival_jitter", "max_ms"),
        ("arrival_jitter: {max_ms: 5, late: 1}", "arrival_jitter.late", "unknown key"),
        ("arrival_jitter: {max_ms: .nan}", "arrival_jitter.max_ms", "number"),
        ("arrival_jitter: 5", "arrival_jitter", "mapping"),
    ],
)
def test_bad_jitter_names_key_and_line(entry: str, key: str, needle: str) -> None:
    text = BASE + entry + "\n"
    with pytest.raises(ScenarioError) as err:
        parse_scenario(text, "jit.yaml")
    assert err.value.key == key
    assert err.value.line == text.count("\n")  # the last line
    assert needle in str(err.value)


def test_arrival_jitter_params_validate() -> None:
    with pytest.raises(ParameterError):
        ArrivalJitter(max_ms=float("inf"))
    with pytest.raises(ParameterError):
        ArrivalJitter(max_ms=1.0, fraction=-0.1)
    with pytest.raises(ParameterError):
        JitteredGateway(parse_scenario(BASE).gateway(), ArrivalJitter(1.0), arrival_rng(0)).advance(-1.0)
