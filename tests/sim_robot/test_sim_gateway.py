"""sim_robot.gateway: the firmware's own gateway logic (native) with the emulator's ports: the
serial side, the radio schedule, the outputs, the lockstep."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sim_helpers import command, decode, gateway, of_type, team

import protocol
from protocol.framing import build_frame
from sim_robot.errors import ParameterError
from sim_robot.faults import Fault
from sim_robot.gateway import Gateway
from sim_robot.radio import BurstParams, LinkParams
from sim_robot.robot import FirmwareParams
from sim_robot.scenario import load_scenario

VECTORS = Path(protocol.__file__).parent / "vectors"
EC = protocol.ErrorCode
HOST_TO_GATEWAY = ("HELLO", "COMMAND", "ESTOP", "CONFIG", "ROBOT_ADDRESS")


def hello(version: int = protocol.PROTOCOL_VERSION, schema: int = protocol.SCHEMA_HASH) -> bytes:
    return protocol.encode_frame(protocol.Hello(protocol_version=version, schema_hash=schema))


def drive(gw, ticks: int, seq0: int = 1, robots=None, **kw) -> list:
    out = []
    for k in range(ticks):
        gw.receive(b"".join(command(a, seq0 + k, **kw) for a in (robots or gw.team())))
        gw.advance(0.01)
        out += decode(gw.read())
    return out


# -- boot and handshake ---------------------------------------------------------------------
def test_boots_like_the_board_with_an_empty_team() -> None:
    """Nothing is scheduled before the host's CONFIG: COMMANDs are refused not_configured, no
    tick writes anything, then CONFIG names the team."""
    for policy in ("explicit", "host"):
        gw = gateway(policy=policy, configure=False)
        (ready,) = decode(gw.read())
        assert isinstance(ready, protocol.Ready) and gw.team() == []
        gw.receive(command(1, 1))
        (err,) = decode(gw.read())
        assert (err.code, err.ref_id, err.ref_seq, err.detail) == (EC.NOT_CONFIGURED, 0x10, 1, 1)
        gw.advance(0.05)
        assert decode(gw.read()) == [] and gw.robots[1].firmware.accepted == 0
        gw.receive(gw.config_frame([1, 2]))
        (ok,) = decode(gw.read())
        assert (ok.code, ok.ref_id) == (EC.OK, protocol.Config.MSG_ID) and gw.team() == [1, 2]
        gw.receive(command(1, 2) + command(2, 2))
        gw.advance(0.01)
        assert of_type(decode(gw.read()), protocol.LinkStats), policy


def test_another_tick_before_config_is_refused() -> None:
    with pytest.raises(ParameterError, match="tick before CONFIG"):
        Gateway(team(), tick_us=20_000)



def test_ready_at_start_and_on_hello() -> None:
    gw = gateway()
    (ready,) = decode(gw.read())
    assert isinstance(ready, protocol.Ready)
    assert ready.role == protocol.Role.GATEWAY
    assert (ready.protocol_version, ready.schema_hash) == (protocol.PROTOCOL_VERSION, protocol.SCHEMA_HASH)
    caps = protocol.Capabilities(ready.capabilities)
    assert protocol.Capabilities.EMULATED in caps and protocol.Capabilities.POSE_SOURCE in caps
    gw.receive(hello())
    assert decode(gw.read()) == [ready]


def test_hello_with_another_schema_is_answered_and_nothing_is_refused() -> None:
    """The firmware's rule: ERROR(schema_mismatch, detail = our hash's low 16 bits), then READY;
    no refused state (a COMMAND after it is served)."""
    gw = gateway()
    (ready,) = decode(gw.read())
    gw.receive(hello(schema=protocol.SCHEMA_HASH ^ 1))
    err, again = decode(gw.read())
    assert isinstance(err, protocol.Error) and err.code == EC.SCHEMA_MISMATCH
    assert (err.ref_id, err.ref_seq, err.detail) == (protocol.Hello.MSG_ID, 0, protocol.SCHEMA_HASH & 0xFFFF)
    assert again == ready
    gw.receive(command(1, 1))
    gw.advance(0.01)
    assert gw.slot(1)["sent"] == 1 and gw.robots[1].firmware.accepted == 1


def test_hello_payload_version_is_not_what_counts_the_frame_header_is() -> None:
    gw = gateway()
    (ready,) = decode(gw.read())
    gw.receive(hello(version=protocol.PROTOCOL_VERSION + 1))  # our header version: a HELLO like any
    assert decode(gw.read()) == [ready]
    gw.receive(build_frame(protocol.PROTOCOL_VERSION + 1, protocol.Hello.MSG_ID, bytes(5)))
    assert decode(gw.read()) == [ready]  # another header version: counted, answered with READY only
    assert gw.decoder.counters["version"] == 1


def test_config_and_robot_address_are_acknowledged_and_applied() -> None:
    gw = gateway()
    gw.read()
    cfg = protocol.Config(
        channel=90,
        data_rate=0,
        tick_us=20000,
        retries=0,
        retry_delay=2,
        robot_mask=0b0110,
        address_base=b"abcd",
    )
    gw.receive(protocol.encode_frame(cfg))
    gw.receive(protocol.encode_frame(protocol.RobotAddress(robot=2, address=b"\x01\x02\x03\x04\x05")))
    acks = decode(gw.read())
    assert [(e.code, e.ref_id) for e in acks] == [(EC.OK, 0x40), (EC.OK, 0x41)]
    assert gw.team() == [1, 2]
    assert gw.settings.tick_us == 20000 and gw.advance(0.05) == 2  # 20 ms ticks now
    gw.read()
    gw.receive(command(3, 1))  # robot 3 is no longer in the team
    (err,) = decode(gw.read())
    assert (err.code, err.ref_id, err.ref_seq, err.detail) == (EC.UNKNOWN_ROBOT, 0x10, 1, 3)


# -- golden vectors and garbage ------------------------------------------------------------------
def test_every_valid_host_frame_of_the_golden_vectors_is_accepted() -> None:
    valid = json.loads((VECTORS / "valid.json").read_text())["vectors"]
    checked = 0
    for v in valid:
        if v["leg"] != "serial" or v["message"] not in HOST_TO_GATEWAY:
            continue
        gw = gateway(configure=False)
        gw.receive(bytes.fromhex(v["frame_hex"]))
        assert gw.decoder.counters["frames"] == 1, v["name"]
        assert gw.decoder.errors == 0, v["name"]
        checked += 1
    assert checked >= 5 * 4


def test_every_invalid_frame_of_the_golden_vectors_is_counted_under_its_kind() -> None:
    invalid = json.loads((VECTORS / "invalid.json").read_text())["vectors"]
    checked = 0
    for v in invalid:
        if v["leg"] != "serial":
            continue
        gw = gateway(configure=False)
        gw.receive(bytes.fromhex(v["stream_hex"]))
        c = gw.decoder.counters
        if v["name"].startswith("range/ready-"):
            # a message the gateway never receives is refused as such, whatever its fields hold
            assert gw.firmware_counters()["wrong_direction"] == 1 and c["range"] == 0, v["name"]
        else:
            assert c[v["error"]] >= 1, v["name"]
            assert c["frames"] == 0, v["name"]
        decode(gw.read())  # whatever the gateway answered is itself valid
        checked += 1
    assert checked >= 10


def test_bad_frames_are_counted_and_never_answered() -> None:
    """Line damage and unknown ids are only counted (LINK_STATS); a good frame that the gateway
    cannot take is answered: out of range -> out_of_range, a gateway->host message ->
    unknown_message (both naming the message)."""
    gw = gateway(configure=False)
    gw.read()
    good = command(1, 1)
    gw.receive(good[:-3] + bytes([good[-3] ^ 0xFF]) + good[-2:])  # CRC
    gw.receive(build_frame(protocol.PROTOCOL_VERSION, 0x55, b"\x01"))  # unknown id
    gw.receive(build_frame(protocol.PROTOCOL_VERSION, 0x10, b"\x01\x02"))  # bad length
    assert decode(gw.read()) == []
    c = gw.decoder.counters
    assert (c["crc"], c["unknown_id"], c["bad_length"], c["frames"]) == (1, 1, 1, 0)
    bad = protocol.Command(robot=1, seq=1, duty_left=0, duty_right=0, flags=0, expiry_ms=100)
    raw = bytearray(bad.pack())
    raw[-2:] = (0).to_bytes(2, "little")  # expiry_ms 0 is out of range
    gw.receive(build_frame(protocol.PROTOCOL_VERSION, protocol.Command.MSG_ID, bytes(raw)))
    gw.receive(protocol.encode_frame(protocol.Error(code=0, ref_id=0, ref_seq=0, detail=0)))
    errs = decode(gw.read())
    want = [(EC.OUT_OF_RANGE, 0x10), (EC.UNKNOWN_MESSAGE, protocol.Error.MSG_ID)]
    assert [(e.code, e.ref_id) for e in errs] == want
    assert gw.decoder.counters["range"] == 1 and gw.firmware_counters()["wrong_direction"] == 1


@settings(max_examples=200, deadline=None)
@given(st.lists(st.binary(max_size=200), max_size=8))
def test_garbage_is_counted_never_a_crash(chunks: list[bytes]) -> None:
    gw = gateway(addresses=(1,))
    for chunk in chunks:
        gw.receive(chunk)
        gw.advance(0.01)
    out = decode(gw.read())  # every reply is a valid frame
    # and the gateway still works: a valid command after a delimiter is taken
    gw.receive(b"\x00" + command(1, 1))
    gw.advance(0.01)
    assert gw.robots[1].link.sent >= 1
    assert out is not None


def test_a_flood_of_bad_frames_gets_no_reply() -> None:
    gw = gateway()
    gw.read()
    gw.receive(build_frame(protocol.PROTOCOL_VERSION, 0x55, b"") * 50)
    assert decode(gw.read()) == []
    assert gw.decoder.counters["unknown_id"] == 50


# -- commands, radio, outputs ------------------------------------------------------------------------
def test_each_tick_emits_telemetry_pose_and_one_link_stats() -> None:
    gw = gateway()
    gw.read()
    out = drive(gw, 1)
    assert of_type(out, protocol.Telemetry) == []  # the first ACK payload is each robot's READY
    assert all(gw.slot(a)["state"] & 0x04 for a in gw.team())  # the firmware's SLOT_READY_SEEN
    out = drive(gw, 8, seq0=2)
    tel = of_type(out, protocol.Telemetry)
    assert len(tel) == 4 * 8
    assert len(of_type(out, protocol.Pose)) == 4 * 8
    stats = of_type(out, protocol.LinkStats)
    assert [s.robot for s in stats] == [2, 3, 4, 1, 2, 3, 4, 1]  # round robin, one per tick
    # written at the end of the firmware's radio tick: the tick started at 80 ms
    assert stats[-1].sent == 9 and stats[-1].acked == 9 and 80 <= stats[-1].uptime_ms < 90
    assert [type(m) for m in out[-6:]] == [protocol.Telemetry, *[protocol.Pose] * 4, protocol.LinkStats]


def test_telemetry_is_one_exchange_old() -> None:
    gw = gateway(addresses=(1,))
    gw.read()
    out = drive(gw, 10, seq0=100)
    tel = of_type(out, protocol.Telemetry)
    # the ACK of the exchange carrying seq k holds the sample taken when seq k-1 arrived
    assert [t.last_command_seq for t in tel] == list(range(100, 109))
    assert [t.seq for t in tel] == list(range(9))


def test_gateway_never_sends_a_command_past_its_expiry() -> None:
    gw = gateway(addresses=(1,))
    gw.receive(command(1, 1, expiry_ms=35))
    gw.advance(0.1)
    link = gw.robots[1].link
    assert link.sent == 4  # held and resent at t = 0, 10, 20, 30 ms; at 40 ms it has expired
    assert gw.robots[1].firmware.duplicates == 3


def test_newest_command_wins_and_duplicates_are_suppressed() -> None:
    gw = gateway(addresses=(1,))
    gw.receive(command(1, 5, left=50) + command(1, 6, left=120))
    gw.advance(0.01)
    fw = gw.robots[1].firmware
    assert (fw.last_seq, fw.duty_left, fw.accepted) == (6, 120, 1)


def test_failsafe_stops_the_robot_100_ms_after_the_last_command() -> None:
    gw = gateway(addresses=(1,))
    drive(gw, 100, expiry_ms=1000)  # 1 s driving; long expiry so the failsafe is what stops it
    robot = gw.robots[1]
    assert robot.firmware.driving and robot.state.omega_r > 5
    last_arrival_ms = 990  # the last command reached the robot ~0.5 ms into the 990 ms tick
    gw.advance(0.09)  # to t = 1.09 s: < 100 ms since then
    assert robot.firmware.driving
    gw.advance(0.01)  # t = 1.10 s: the failsafe (990.5 + 100 ms) has tripped
    assert not robot.firmware.driving and robot.firmware.status & protocol.TelemetryStatus.FAILSAFE
    assert last_arrival_ms + 100 == 1090  # the firmware's millis(): tripped when it reads 1090
    gw.advance(1.0)
    assert robot.state.omega_r == 0.0  # stopped by friction and back-EMF braking
    drive(gw, 3, seq0=500, flags=0)  # newer commands without enable keep it latched
    assert not robot.firmware.driving
    drive(gw, 3, seq0=600)
    assert robot.firmware.driving


def test_configurable_failsafe_timeout() -> None:
    gw = gateway(addresses=(1,), firmware=FirmwareParams(failsafe_ms=30))
    drive(gw, 10, expiry_ms=1000)
    gw.advance(0.03)
    assert not gw.robots[1].firmware.driving


def test_estop_reaches_every_robot_and_drops_held_commands() -> None:
    gw = gateway()
    drive(gw, 20)
    gw.receive(protocol.encode_frame(protocol.Estop(reason=1)))
    gw.advance(0.01)
    for robot in gw.robots.values():
        assert robot.firmware.estop and not robot.firmware.driving
    sent = [r.link.sent for r in gw.robots.values()]
    gw.advance(0.05)
    assert [r.link.sent for r in gw.robots.values()] == sent  # nothing held any more
    drive(gw, 1, seq0=100)
    assert all(r.firmware.driving for r in gw.robots.values())


def test_lockstep_host_policy_ticks_when_every_robot_has_a_command() -> None:
    gw = gateway(policy="host")
    for a in (1, 2, 3):
        gw.receive(command(a, 1))
    assert gw.now_us == 0
    gw.receive(command(4, 1))
    assert gw.now_us == 10_000
    gw.receive(command(1, 2) + command(3, 2))  # the host drops robots 2 and 4 ...
    assert gw.now_us == 10_000
    gw.receive(command(1, 3))  # ... robot 1's repeat closes the batch {1, 3}
    assert gw.now_us == 20_000
    gw.receive(command(3, 3))  # {1, 3} is now expected: complete at once
    assert gw.now_us == 30_000
    gw.receive(command(1, 4) + command(3, 4))
    assert gw.now_us == 40_000
    gw.receive(command(2, 5) + command(1, 5) + command(3, 5))  # robot 2 is back: it joins
    assert gw.now_us == 50_000
    gw.receive(command(1, 6) + command(2, 6))
    assert gw.now_us == 50_000  # {1, 2, 3} expected now
    gw.receive(command(3, 6))
    assert gw.now_us == 60_000
    gw.receive(protocol.encode_frame(protocol.Estop(reason=0)))
    assert gw.now_us == 70_000


def _markers(gw) -> list[protocol.LinkStats]:
    return of_type(decode(gw.read()), protocol.LinkStats)


def test_lockstep_a_lost_command_is_recovered_by_the_hosts_resend() -> None:
    gw = gateway(policy="host")
    batch = b"".join(command(a, 1) for a in (1, 2, 3, 4))
    gw.read()
    gw.receive(b"".join(command(a, 1) for a in (1, 3, 4)))  # robot 2's COMMAND was lost on the line
    assert gw.now_us == 0 and _markers(gw) == []
    gw.receive(batch)  # the host resends the whole tick: the copies change nothing, robot 2 completes it
    assert gw.now_us == 10_000 and gw.counters["ticks"] == 1
    assert gw.counters["duplicate_commands"] == 3 and gw.counters["commands"] == 4
    assert [m.uptime_ms // 10 for m in _markers(gw)] == [0]  # one tick (the one from 0 ms), one marker
    gw.receive(b"".join(command(a, 2) for a in (1, 2, 3, 4)))  # the next tick is a whole batch again
    assert gw.now_us == 20_000


def test_lockstep_a_lost_marker_is_sent_again_when_the_host_resends_its_tick() -> None:
    gw = gateway(policy="host")
    batch = b"".join(command(a, 1) for a in (1, 2, 3, 4))
    gw.receive(batch)
    first = _markers(gw)  # ... and the host never saw it
    assert [m.uptime_ms // 10 for m in first] == [0]
    gw.receive(batch[: len(batch) // 2])  # a resend torn by the line: half of it is not enough
    assert _markers(gw) == []
    gw.receive(batch)  # the next resend: copies of every consumed command -> the marker again
    again = _markers(gw)
    assert again == first and gw.now_us == 10_000 and gw.counters["ticks"] == 1
    assert gw.counters["markers_resent"] == 1
    sent = gw.slot(1)["sent"]
    gw.receive(b"".join(command(a, 2) for a in (1, 2, 3, 4)))
    assert gw.now_us == 20_000 and gw.slot(1)["sent"] == sent + 1  # copies added no radio traffic


def test_lockstep_a_doubled_command_frame_does_not_run_a_tick_early() -> None:
    gw = gateway(policy="host")
    gw.receive(command(1, 1) + command(1, 1) + command(2, 1))  # the line doubled robot 1's frame
    assert gw.now_us == 0
    gw.receive(command(3, 1) + command(4, 1))
    assert gw.now_us == 10_000 and gw.counters["ticks"] == 1


def test_lockstep_a_copy_reaches_the_robot_as_a_stale_seq() -> None:
    """A copy runs no tick; the gateway holds it like any COMMAND (the board does the same) and
    the robot ignores its seq: one command accepted, the copies counted as stale."""
    gw = gateway(policy="host", addresses=(1,))
    gw.receive(command(1, 1, expiry_ms=25))
    assert gw.now_us == 10_000
    gw.receive(command(1, 1, expiry_ms=25) * 2)
    gw.receive(command(1, 2, expiry_ms=25))
    assert gw.now_us == 20_000 and gw.counters["duplicate_commands"] == 2
    fw = gw.robots[1].firmware
    assert (fw.accepted, fw.last_seq) == (2, 2)


def test_lockstep_a_hello_starts_a_new_host_session() -> None:
    gw = gateway(policy="host")
    gw.receive(b"".join(command(a, 1) for a in (1, 2, 3, 4)))
    gw.receive(command(1, 2) + command(2, 2))  # the old host dies mid-batch
    gw.receive(hello())
    gw.receive(b"".join(command(a, 1) for a in (1, 2, 3, 4)))  # a new run starts at seq 1 again
    assert gw.now_us == 20_000 and gw.counters["duplicate_commands"] == 0


@given(st.lists(st.sampled_from(["lose", "tear", "double", "ok"]), min_size=1, max_size=40),
       st.lists(st.booleans(), min_size=40, max_size=40))
@settings(max_examples=60, deadline=None)
def test_lockstep_never_deadlocks_whatever_the_line_loses(fates: list[str], marker_lost: list[bool]) -> None:
    """The host's side of the policy against a line that loses, tears or doubles its writes:
    it resends the tick until it sees a new marker; every tick ends, each exactly once."""
    gw = gateway(policy="host")
    gw.read()
    seen: int | None = None
    fate_of = iter(fates * 50)
    for k, lost in enumerate(marker_lost[: len(fates)]):
        batch = b"".join(command(a, k + 1) for a in (1, 2, 3, 4))
        for attempt in range(100):
            fate = next(fate_of) if attempt < 3 else "ok"  # the line lets a write through at last
            data = {"lose": b"", "tear": batch[: 16 * 2], "double": batch + batch, "ok": batch}[fate]
            gw.receive(data)
            markers = [m.uptime_ms for m in _markers(gw)]
            if lost and attempt == 0:
                markers = []  # the first marker of this tick is lost on the way back
            new = [u for u in markers if u != seen]
            if new:
                seen = new[0]
                break
        else:
            raise AssertionError(f"tick {k} never ended")
        assert gw.counters["ticks"] == k + 1 and seen // 10 == k  # the marker of the tick from 10k ms


@pytest.mark.parametrize("loss", [0.0, 0.5])
def test_the_radio_schedule_overflows_fairly_with_many_robots(loss: float) -> None:
    """16 robots (max_robots) on a 5 ms tick: the firmware defers what does not fit, rotates the
    start, and nobody starves."""
    gw = gateway(addresses=tuple(range(16)), link=LinkParams(loss=loss))
    d = protocol.messages
    cfg = protocol.Config(channel=d.DEFAULT_CHANNEL, data_rate=d.DEFAULT_DATA_RATE, tick_us=5000, retries=2,
                          retry_delay=1, robot_mask=0xFFFF, address_base=d.DEFAULT_ADDRESS_BASE)
    gw.receive(protocol.encode_frame(cfg))
    windows = []
    for k in range(32):
        gw.receive(b"".join(command(a, k + 1) for a in range(16)))
        gw.advance(0.005)
        if k % 16 == 15:
            windows.append([gw.slot(a)["sent"] for a in range(16)])
    served = windows[-1]
    assert 32 * 3 < sum(served) < 16 * 32  # a 5 ms tick carries some, not all, of 16 robots
    # the start rotates by one a tick: every robot is served within 16 ticks, nobody starves
    assert min(b - a for a, b in zip([0] * 16, windows[0], strict=True)) >= 1
    assert min(b - a for a, b in zip(windows[0], windows[1], strict=True)) >= 1
    if loss == 0.0:
        assert max(served) == min(served)  # 16 ticks: a full rotation, the same share for all
    assert gw.firmware_counters()["deferred"] == 16 * 32 - sum(served)


def test_more_robots_than_the_firmware_schedules_are_refused() -> None:
    with pytest.raises(ParameterError, match="at most 16"):
        gateway(addresses=tuple(range(17)))
    gw = gateway(addresses=(1,))
    gw.read()
    cfg = protocol.Config(channel=76, data_rate=1, tick_us=10000, retries=2, retry_delay=1,
                          robot_mask=(1 << 17) - 1, address_base=b"daft")
    gw.receive(protocol.encode_frame(cfg))
    (err,) = decode(gw.read())
    assert (err.code, err.ref_id, err.detail) == (EC.OUT_OF_RANGE, protocol.Config.MSG_ID, 17)
    assert gw.team() == [1]


def test_ghost_robot_in_the_mask_is_lost() -> None:
    gw = gateway(addresses=(1,))
    cfg = protocol.Config(
        channel=76,
        data_rate=1,
        tick_us=10000,
        retries=2,
        retry_delay=1,
        robot_mask=0b110,
        address_base=b"daft",
    )
    gw.read()
    gw.receive(protocol.encode_frame(cfg))
    (ok,) = decode(gw.read())
    assert (ok.code, ok.detail & 0xFF) == (EC.OK, 2)  # effective ARC 2 for a team of 2
    drive(gw, 2, robots=[1, 2])
    ghost = gw.slot(2)
    assert (ghost["sent"], ghost["acked"], ghost["lost"], ghost["retries"]) == (2, 0, 2, 4)
    assert gw.slot(1)["acked"] == 2


def test_a_robot_listening_on_another_address_is_unreachable() -> None:
    gw = gateway(addresses=(1,))
    cfg = protocol.Config(channel=76, data_rate=1, tick_us=10000, retries=2, retry_delay=1,
                          robot_mask=0b10, address_base=b"abcd")
    gw.receive(protocol.encode_frame(cfg))
    drive(gw, 3, robots=[1])
    assert gw.slot(1)["acked"] == 0 and gw.robots[1].firmware.accepted == 0
    gw.receive(protocol.encode_frame(protocol.RobotAddress(robot=1, address=b"daft\x01")))
    drive(gw, 3, seq0=10, robots=[1])
    assert gw.slot(1)["acked"] == 3 and gw.robots[1].firmware.accepted == 3


def test_link_stats_report_the_serial_counters() -> None:
    gw = gateway(addresses=(1,))
    good = command(1, 1)
    gw.receive(good[:-3] + bytes([good[-3] ^ 0xFF]) + good[-2:])  # CRC error
    gw.receive(b"\x05\x01\x02\x00")  # COBS says 4 more bytes: cobs error
    gw.receive(build_frame(protocol.PROTOCOL_VERSION, 0x66, b""))
    gw.read()
    gw.advance(0.01)
    (stats,) = of_type(decode(gw.read()), protocol.LinkStats)
    assert (stats.serial_crc_errors, stats.serial_framing_errors, stats.serial_unknown) == (1, 1, 1)


def test_lossy_link_counters_reflect_the_configured_loss() -> None:
    link = LinkParams(loss=0.0, burst=BurstParams(fraction=0.3, mean_ms=40.0), retries=3)
    gw = gateway(addresses=(1, 2), link=link)
    drive(gw, 2000, expiry_ms=1000)
    for robot in gw.robots.values():
        assert robot.link.lost / robot.link.sent == pytest.approx(0.3, abs=0.07)


# -- determinism ------------------------------------------------------------------------------------
def host_stream(ticks: int) -> list[bytes]:
    return [b"".join(command(a, k + 1, 180 - a * 10, 170) for a in (1, 2, 3, 4)) for k in range(ticks)]


def transcript(scenario: str, seed: int | None = None, ticks: int = 300) -> bytes:
    gw = load_scenario(scenario).gateway(policy="host", seed=seed)
    gw.receive(gw.config_frame())
    out = [gw.read()]
    for frame in host_stream(ticks):
        gw.receive(frame)
        out.append(gw.read())
    return b"".join(out)


def test_same_seed_gives_an_identical_byte_stream() -> None:
    a = transcript("lossy_link")
    assert a == transcript("lossy_link")
    assert a != transcript("lossy_link", seed=2)
    assert len(a) > 300 * 4 * 20


def test_fault_scenario_runs_the_paper_case() -> None:
    gw = gateway(faults=[Fault(robot=2, wheel="right", loce=0.4, start=0.5)])
    drive(gw, 150, left=200, right=200)
    assert gw.robots[2].state.phi < -0.3  # robot 2 veered right
    assert gw.robots[1].state.phi == 0.0


def test_messages_of_the_other_direction_are_answered_unknown_message() -> None:
    gw = gateway(configure=False)
    gw.read()
    gw.receive(protocol.encode_frame(protocol.Error(code=0, ref_id=0, ref_seq=0, detail=0)))
    (err,) = decode(gw.read())
    assert (err.code, err.ref_id) == (EC.UNKNOWN_MESSAGE, protocol.Error.MSG_ID)
    assert gw.decoder.counters["frames"] == 1 and gw.firmware_counters()["wrong_direction"] == 1
