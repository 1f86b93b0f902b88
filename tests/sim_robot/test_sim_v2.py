"""Radio schedule v2 in the emulator: the firmware's own v2 gateway and robot logic (radio_v2.cpp,
gateway.cpp, robot.cpp in libdaftc_sim.so) on the emulated radio's broadcast and slot window.

Simulated time only (the gateway's explicit clock or the host lockstep), seeded channels.
"""

from __future__ import annotations

import itertools
from collections import Counter

import pytest
import sim_helpers as h

import protocol
from protocol.framing import build_frame
from protocol.messages import TelemetryV2
from protocol.radio_v2 import MSG_COMMAND_BATCH, SLOT_US, CommandUnit, batch_pack
from sim_robot import team_kernel
from sim_robot.faults import FaultSchedule
from sim_robot.gateway import Gateway
from sim_robot.physics import RobotState
from sim_robot.radio import LinkParams
from sim_robot.world import RobotSpec

ENABLE = int(protocol.CommandFlags.ENABLE)


def batches(robots: list[int], seq: int, duty: int = 120, expiry_ms: int = 100) -> bytes:
    """One host tick's COMMAND_BATCH frames (unauthenticated trailer: ctr_lo = seq, zero tag)."""
    units = [CommandUnit(r, duty, -duty, ENABLE, expiry_ms, seq & 0xFFFF) for r in robots]
    out = b""
    for k in range(0, len(units), 4):
        out += build_frame(protocol.PROTOCOL_VERSION, MSG_COMMAND_BATCH, batch_pack(units[k:k + 4], k == 0))
    return out


def gateway(links: dict[int, LinkParams], team: list[int] | None = None, seed: int = 11,
            policy: str = "explicit") -> Gateway:
    specs = [RobotSpec(a, RobotState(0.0, 0.5 * i, 0.0, 0.0, 0.0), link=links[a])
             for i, a in enumerate(links)]
    gw = Gateway(specs, FaultSchedule(()), seed, policy=policy)  # type: ignore[arg-type]
    gw.read()
    gw.receive(gw.config_frame(team if team is not None else list(links)))
    (ok,) = h.decode(gw.read())
    assert isinstance(ok, protocol.Error) and ok.code == protocol.ErrorCode.OK, ok
    return gw


def run(gw: Gateway, robots: list[int], ticks: int, first_seq: int = 1) -> list[list[protocol.Message]]:
    """Each tick: the host's batches, the gateway's tick, what it wrote."""
    out = []
    for k in range(ticks):
        gw.receive(batches(robots, first_seq + k))
        gw.tick()
        out.append(h.decode(gw.read()))
    return out


def served(ticks: list[list[protocol.Message]]) -> Counter[int]:
    return Counter(m.robot for tick in ticks for m in tick if isinstance(m, TelemetryV2))


def test_every_robot_is_served_every_tick_with_this_ticks_command() -> None:
    gw = gateway({a: LinkParams() for a in (1, 2, 3, 4)})
    ticks = run(gw, [1, 2, 3, 4], 40)
    for k, msgs in enumerate(ticks):
        tele = [m for m in msgs if isinstance(m, TelemetryV2)]
        assert [t.robot for t in tele] == [1, 2, 3, 4]  # slot order = batch order
        # v2: the UPLINK is built after this tick's GROUP: it names this tick's command (v1: the last)
        assert all(t.last_command_seq == k + 1 for t in tele)
        assert isinstance(msgs[-1], protocol.LinkStats)  # the tick marker ends the tick
        assert not any(isinstance(m, protocol.Telemetry) for m in msgs)  # no v1 exchange ran
    c = gw.firmware_counters()
    assert c["v2_mode"] == 1 and c["v2_ticks"] == 40 and c["v2_uplinks"] == 160
    assert c["v2_batches"] == 40 and c["v2_groups"] == 80 and c["v2_bad_uplinks"] == 0
    for a, robot in gw.robots.items():
        fw = robot.firmware
        assert fw.driving and fw.duty_left == 120 and fw.duty_right == -120, a


def test_the_window_is_the_firmwares_plan_one_slot_per_robot() -> None:
    gw = gateway({a: LinkParams() for a in (1, 2, 3, 4)})
    run(gw, [1, 2, 3, 4], 3)
    owners, start = gw.native.v2_slots()
    assert owners == [1, 2, 3, 4]
    c = gw.firmware_counters()
    # the gateway listens for its slots + WINDOW_GUARD_US (800 us; gateway.cpp run_window, radio_v2.h),
    # from the window's start (the cap at the tick's end does not bind for 4 robots)
    assert c["v2_last_window_us"] == c["v2_slots"] * SLOT_US + 800
    # the window opens ROBOT_PREP_US (2900 us) after the (single) batch was relayed, which is when
    # its last byte is in: the frame's bytes at 10 us each (1 Mbaud) from the tick's start
    frame = len(batches([1, 2, 3, 4], 3))
    assert (start - 20_000) % (1 << 32) == frame * 10 + 2900


def test_sixteen_robots_four_batches_all_served() -> None:
    robots = list(range(16))
    gw = gateway({a: LinkParams() for a in robots})
    ticks = run(gw, robots, 10)
    c = gw.firmware_counters()
    assert c["v2_batches"] == 40  # 4 frames per tick
    got = served(ticks)
    slots = c["v2_slots"]
    assert 0 < slots <= 16
    if slots == 16:
        assert all(got[r] == 10 for r in robots), got
    else:  # more robots than slots: fair rotation, everybody served some ticks
        assert sum(got.values()) == 10 * slots and min(got[r] for r in robots) >= 1, got


def test_a_dead_robot_costs_the_others_nothing() -> None:
    """Robot 5 is in the team but out of reach, robot 4's radio never gets through."""
    links = {1: LinkParams(), 2: LinkParams(), 3: LinkParams(), 4: LinkParams(loss=1.0)}
    gw = gateway(links, team=[1, 2, 3, 4, 5])
    ticks = run(gw, [1, 2, 3, 4, 5], 60)
    got = served(ticks)
    assert got[1] == got[2] == got[3] == 60
    assert got[4] == 0 and got[5] == 0
    assert not gw.robots[4].firmware.driving  # its failsafe stopped it: no command ever reached it


def test_twenty_percent_loss_on_one_robot_leaves_the_others_at_100_percent() -> None:
    links = {1: LinkParams(), 2: LinkParams(), 3: LinkParams(loss=0.2), 4: LinkParams()}
    gw = gateway(links)
    ticks = run(gw, [1, 2, 3, 4], 400)
    got = served(ticks)
    assert got[1] == got[2] == got[4] == 400
    # the link's loss is per exchange attempt, each direction 1 - sqrt(0.8) (sim_robot/radio.py):
    # the GROUP down and the UPLINK up together get through 80 % of the ticks
    assert 0.72 * 400 <= got[3] <= 0.88 * 400, got[3]
    link_stats = [m for tick in ticks for m in tick if isinstance(m, protocol.LinkStats) and m.robot == 3]
    last = link_stats[-1]
    assert last.lost > 0 and last.acked + last.lost == last.sent


def test_bad_batches_are_answered_never_relayed() -> None:
    gw = gateway({a: LinkParams() for a in (1, 2)})
    bad = bytearray(batch_pack([CommandUnit(1, 10, 10, ENABLE, 100, 1)], True))
    bad[2:4] = (300).to_bytes(2, "little", signed=True)  # duty_left 300: out of range
    gw.receive(build_frame(protocol.PROTOCOL_VERSION, MSG_COMMAND_BATCH, bytes(bad)))
    gw.tick()
    msgs = h.decode(gw.read())
    (err,) = h.of_type(msgs, protocol.Error)
    assert err.code == protocol.ErrorCode.OUT_OF_RANGE and err.ref_id == MSG_COMMAND_BATCH and err.detail == 1
    assert gw.firmware_counters()["v2_batches"] == 0
    # a unit for a robot outside the team: refused by name, the others go out
    gw.receive(batches([1, 9, 2], 2))
    gw.tick()
    msgs = h.decode(gw.read())
    (err,) = h.of_type(msgs, protocol.Error)
    assert err.code == protocol.ErrorCode.UNKNOWN_ROBOT and err.detail == 9 and err.ref_seq == 2
    assert sorted(m.robot for m in msgs if isinstance(m, TelemetryV2)) == [1, 2]


def test_host_lockstep_ticks_on_the_batches_and_ignores_their_copies() -> None:
    robots = list(range(1, 7))  # two batches per tick
    gw = gateway({a: LinkParams() for a in robots}, policy="host")
    data = batches(robots, 1)
    cut = len(build_frame(protocol.PROTOCOL_VERSION, MSG_COMMAND_BATCH, bytes(57)))
    gw.receive(data[:cut])  # the first batch alone covers robots 1..4: no tick yet
    assert gw.counters["ticks"] == 0
    gw.receive(data[cut:])
    assert gw.counters["ticks"] == 1 and gw.counters["windows"] == 1
    first = h.decode(gw.read())
    assert sorted(m.robot for m in first if isinstance(m, TelemetryV2)) == robots
    gw.receive(data)  # the host's resend: copies, no tick, the marker again
    assert gw.counters["ticks"] == 1 and gw.counters["duplicate_commands"] == 2
    assert gw.counters["markers_resent"] == 1
    (marker,) = h.decode(gw.read())
    assert isinstance(marker, protocol.LinkStats) and marker == first[-1]
    gw.receive(batches(robots, 2))
    assert gw.counters["ticks"] == 2


def test_a_config_returns_the_gateway_to_v1() -> None:
    gw = gateway({a: LinkParams() for a in (1, 2)})
    run(gw, [1, 2], 2)
    assert gw.firmware_counters()["v2_mode"] == 1
    gw.receive(gw.config_frame([1, 2]))
    gw.read()
    gw.receive(h.command(1, 50) + h.command(2, 50))
    gw.tick()
    gw.tick()
    msgs = h.decode(gw.read())
    assert gw.firmware_counters()["v2_mode"] == 0
    assert h.of_type(msgs, protocol.Telemetry) and not h.of_type(msgs, TelemetryV2)


@pytest.mark.parametrize("loss", [0.0, 0.3])
def test_the_compiled_team_kernel_and_the_python_robots_agree(monkeypatch: pytest.MonkeyPatch,
                                                              loss: float) -> None:
    links = {a: LinkParams(loss=loss if a == 2 else 0.0) for a in (1, 2, 3)}
    compiled = gateway(links)
    if compiled.world is None:
        pytest.skip("no C compiler: the compiled team kernel is off here")
    monkeypatch.setattr(team_kernel, "team_kernel", lambda robots: None)
    python = gateway(links)
    assert python.world is None
    a = run(compiled, [1, 2, 3], 80)
    b = run(python, [1, 2, 3], 80)
    assert a == b
    assert [r.state for r in compiled.robots.values()] == [r.state for r in python.robots.values()]


def test_more_robots_than_slots_rotate_fairly() -> None:
    """A 6 ms tick fits 6 slots for 8 robots (radio_v2.cpp plan_tick: (6000 - ROBOT_PREP_US 2900 -
    reserve 700) / 360 = 6; it was a 5 ms tick before ROBOT_PREP_US went from 1500 to 2900): the
    slots rotate by GROUP packet, so each pair of robots sits out one tick in four."""
    robots = list(range(1, 9))
    specs = [RobotSpec(a, RobotState(0.0, 0.5 * a, 0.0, 0.0, 0.0)) for a in robots]
    gw = Gateway(specs, FaultSchedule(()), 3)
    gw.read()
    gw.receive(gw.config_frame(robots, tick_us=6000))
    gw.read()
    assert gw.tick_us == 6000
    ticks = run(gw, robots, 40)
    assert gw.firmware_counters()["v2_slots"] == 6
    got = served(ticks)
    assert [got[r] for r in robots] == [30] * 8, got  # 40 ticks x 6 / 8
    # every command still reaches its robot every tick: only the telemetry slots rotate
    assert all(gw.robots[r].firmware.accepted == 40 for r in robots)


def test_a_second_host_session_after_v2_ticks_every_period() -> None:
    """Lockstep over a stream (host policy), two host sessions on one emulator: the first ends in
    v2, the second starts as every session does (HELLO, CONFIG, v1 warm-up COMMANDs, then
    batches).  Every tick of the second session must run and write its LINK_STATS, one period
    apart.  (Before the fix the emulator took serial line time for the second session's HELLO
    while v2 was still on, its CONFIG restarted the v1 schedule off the tick boundaries, and the
    second warm-up tick never ran: the host lost its link.)"""
    robots = [1, 2, 3, 4]
    gw = gateway({a: LinkParams() for a in robots}, policy="host")
    for k in range(5):  # the first session's batches: each one completes a tick (host policy)
        gw.receive(batches(robots, 1 + k))
        assert h.of_type(h.decode(gw.read()), protocol.LinkStats)
    assert gw.firmware_counters()["v2_mode"] == 1
    gw.receive(protocol.encode_frame(protocol.Hello(protocol_version=protocol.PROTOCOL_VERSION,
                                                    schema_hash=protocol.SCHEMA_HASH)))
    gw.receive(gw.config_frame(robots))
    ticks_before = gw.counters["ticks"]
    uptimes = []
    for k in range(3):  # the v1 warm-up: one COMMAND per robot, one tick per period
        gw.receive(b"".join(h.command(r, 100 + k) for r in robots))
        stats = h.of_type(h.decode(gw.read()), protocol.LinkStats)
        assert stats, f"warm-up tick {k} wrote no LINK_STATS"
        uptimes.append(stats[-1].uptime_ms)
    for k in range(3):  # then v2 again
        gw.receive(batches(robots, 200 + k))
        tick = h.decode(gw.read())
        stats = h.of_type(tick, protocol.LinkStats)
        assert stats
        uptimes.append(stats[-1].uptime_ms)
        assert sorted(m.robot for m in tick if isinstance(m, TelemetryV2)) == robots
    assert gw.counters["ticks"] == ticks_before + 6
    steps = [b - a for a, b in itertools.pairwise(uptimes)]
    # one period apart within each schedule (a v2 tick's radio work ends later in its period)
    assert steps[:2] == [10, 10] and steps[3:] == [10, 10] and 10 <= steps[2] < 20, uptimes
