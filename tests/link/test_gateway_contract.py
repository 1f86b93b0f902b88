"""One gateway contract, the same assertions on every gateway there is.

protocol/README.md is the specification; each test below checks one of its rules against:

* ``sim``       the emulator in this process (``sim://fault_free``, time moved by the test);
* ``pty``       ``daftc sim`` in lockstep in another process, over a pty;
* ``socket``    the same over ``socket://``;
* ``firmware``  the real ``firmware/build/gateway.elf`` (and a ``robot.elf`` per robot) in simavr,
                over the harness's pty, in its lockstep (time stops once the gateway has answered
                the host's input with LINK_STATS, READY or ERROR; see firmware/simavr/README.md).

Every backend is started once per module and first probed as it boots, before any HELLO: boot
READY, a COMMAND before any CONFIG, a CONFIG without a HELLO, ticks without a HELLO.  The other
tests then run on the configured gateway.  Nothing here depends on wall time except the bound on
how long a backend may take to answer (simavr is slow on a loaded machine).

Time passes differently on each backend, so the tests only ever "send something, then read up to
the answer": a COMMAND per robot and the tick's LINK_STATS (the lockstep marker), or a HELLO,
CONFIG or ROBOT_ADDRESS and its READY or ERROR.  On ``sim`` each read step also moves the
emulator's clock by one tick (10 ms); the other backends tick on the host's input.
"""

from __future__ import annotations

import struct
import subprocess
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

import protocol
from host.link import Transport, open_transport
from host.link.session import GatewaySession, RadioSettings
from host.runtime.clock import SimClock
from protocol.framing import build_frame, cobs_encode
from sim_robot.spawn import SimProcess

ROOT = Path(__file__).resolve().parents[2]
ROBOTS = [1, 2, 3, 4]  # the robots of sim_robot/scenarios fault_free (and of the simavr harness)
SETTINGS = RadioSettings()  # the host's CONFIG: channel 76, 2 Mbps, base "daft" as the robots are built
V = protocol.PROTOCOL_VERSION
M = protocol.Message
BOOT_TICKS = 20  # ticks (200 ms) in which every robot must have answered after the first CONFIG
Pred = Callable[[M], bool]


@dataclass
class Gateway:
    """One backend, spoken to frame by frame."""

    name: str
    transport: Transport
    clock: SimClock
    emulated: bool  # READY's capabilities say `emulated`
    step_s: float  # how long one read may wait for bytes
    wall_s: float  # how long an answer may take in all
    decoder: protocol.FrameDecoder = field(default_factory=protocol.FrameDecoder)
    pending: list[M] = field(default_factory=list)  # decoded, not yet collected
    seq: int = 100
    boot: dict[str, list[M]] = field(default_factory=dict)  # what the boot probe saw

    def write(self, *items: M | bytes) -> None:
        self.transport.write(b"".join(i if isinstance(i, bytes) else protocol.encode_frame(i) for i in items))

    def _step(self, nudge: bool) -> None:
        if self.name == "sim":
            self.clock.spend(0.01)  # one emulator tick
        data = self.transport.read(self.step_s)
        if not data and nudge and self.name == "firmware":
            # the harness stopped time at an ERROR whose READY was still leaving the UART:
            # idle fill (README serial rule 6) lets time run on to the end of that READY
            self.transport.write(b"\x00")
        self.pending += self.decoder.feed(data)

    def collect(self, until: Pred, *, wall_s: float | None = None, nudge: bool = False) -> list[M]:
        """Messages up to and including the first for which ``until`` holds (the rest stay pending).

        Gives up (returning what came, without a match) after ``wall_s`` of wall time; the sim
        backend after 40 steps (0.4 s of simulated time).
        """
        deadline = time.monotonic() + (self.wall_s if wall_s is None else wall_s)
        steps = 0
        while True:
            for i, m in enumerate(self.pending):
                if until(m):
                    got, self.pending = self.pending[: i + 1], self.pending[i + 1 :]
                    return got
            if time.monotonic() > deadline or (self.name == "sim" and steps >= 40):
                got, self.pending = self.pending, []
                return got
            self._step(nudge)
            steps += 1

    def drain(self) -> list[M]:
        """What earlier input brought and is still on its way (no sim tick): set aside."""
        while True:
            data = self.transport.read(min(self.step_s, 0.05))
            if not data:
                break
            self.pending += self.decoder.feed(data)
        got, self.pending = self.pending, []
        return got

    def commands(self, *, flags: int = 1, duty: int = 40, prefix: bytes = b"") -> int:
        """``prefix``, then one COMMAND per robot with a new seq, in one write; returns the seq."""
        self.seq += 1
        self.write(prefix, *(protocol.Command(robot=r, seq=self.seq, duty_left=duty, duty_right=duty,
                                              flags=flags, expiry_ms=100) for r in ROBOTS))
        return self.seq

    def tick(self, **kw: int | bytes) -> tuple[int, list[M]]:
        """A COMMAND per robot (after ``prefix``), then everything up to the tick's LINK_STATS.

        One write, one tick, on every backend: the in-process emulator ticks once per read step;
        ``daftc sim`` when the batch is complete; the harness runs the firmware from the write to
        its next tick's LINK_STATS.
        """
        self.drain()
        seq = self.commands(**kw)  # type: ignore[arg-type]
        return seq, self.collect(is_(protocol.LinkStats))


def is_(cls: type, **fields: int) -> Pred:
    return lambda m: isinstance(m, cls) and all(getattr(m, k) == v for k, v in fields.items())


def of(msgs: list[M], cls: type) -> list:  # type: ignore[type-arg]
    return [m for m in msgs if isinstance(m, cls)]


def config(mask: int | None = None) -> protocol.Config:
    return protocol.Config(channel=SETTINGS.channel, data_rate=SETTINGS.data_rate, tick_us=SETTINGS.tick_us,
                           retries=SETTINGS.retries, retry_delay=SETTINGS.retry_delay,
                           robot_mask=sum(1 << r for r in ROBOTS) if mask is None else mask,
                           address_base=SETTINGS.address_base)


def _probe_boot(gw: Gateway) -> None:
    """Before any HELLO: what a gateway says at boot, before and after its first CONFIG."""
    # over socket:// the host's own transport may flush the boot READY (pyserial's socket open()
    # resets its input right after connecting): then a frame of another version, which a gateway
    # answers with READY (README serial rule 4), asks for it again without a HELLO
    gw.boot["ready"] = gw.collect(is_(protocol.Ready), wall_s=3.0 if gw.name == "socket" else None)
    if gw.name == "socket" and not of(gw.boot["ready"], protocol.Ready):
        gw.write(build_frame((V % 255) + 1, 0x01, b""))
        gw.boot["ready"] += gw.collect(is_(protocol.Ready))
    gw.write(protocol.Command(robot=ROBOTS[0], seq=1, duty_left=0, duty_right=0, flags=0, expiry_ms=100))
    gw.boot["command"] = gw.collect(is_(protocol.Error, ref_id=0x10), wall_s=min(gw.wall_s, 2.0))
    gw.write(config())
    gw.boot["config"] = gw.collect(is_(protocol.Error, ref_id=0x40))
    gw.boot["ticks"] = []
    for _ in range(BOOT_TICKS):  # the robots boot meanwhile: their first ACK is READY
        gw.boot["ticks"] += gw.tick()[1]
        if {m.robot for m in of(gw.boot["ticks"], protocol.Telemetry)} == set(ROBOTS):
            break


# ---- backends ---------------------------------------------------------------------------------


def _inprocess() -> Iterator[Gateway]:
    t = open_transport("sim://fault_free")
    clock = SimClock()
    clock.advance_hooks.append(t.advance_to)  # type: ignore[attr-defined]
    yield Gateway("sim", t, clock, emulated=True, step_s=0.0, wall_s=5.0)
    t.close()


def _sim_process(name: str, port: str) -> Iterator[Gateway]:
    with SimProcess("fault_free", port) as sim:
        t = open_transport(sim.endpoint)
        yield Gateway(name, t, SimClock(), emulated=True, step_s=0.05, wall_s=15.0)  # a loaded machine
        t.close()


def _build_firmware() -> None:
    for args in (["-C", "firmware"], ["-C", "firmware/simavr"]):
        proc = subprocess.run(["make", *args], cwd=ROOT, capture_output=True, text=True, check=False)
        assert proc.returncode == 0, proc.stdout + proc.stderr


def _firmware() -> Iterator[Gateway]:
    from sim_robot.fil import Serving
    from sim_robot.scenario import load_scenario

    _build_firmware()
    with Serving(load_scenario("fault_free"), clock="lockstep") as fw:
        t = open_transport(fw.pty)
        # simavr runs the five MCUs a few times slower than real time, much slower under load
        yield Gateway("firmware", t, SimClock(), emulated=False, step_s=0.2, wall_s=30.0)
        t.close()


BACKENDS: dict[str, Callable[[], Iterator[Gateway]]] = {
    "sim": _inprocess,
    "pty": lambda: _sim_process("pty", "pty"),
    "socket": lambda: _sim_process("socket", "socket://127.0.0.1:0"),
    "firmware": _firmware,
}


@pytest.fixture(params=list(BACKENDS), scope="module")
def gw(request: pytest.FixtureRequest) -> Iterator[Gateway]:
    gen = BACKENDS[request.param]()
    gateway = next(gen)
    _probe_boot(gateway)
    yield gateway
    next(gen, None)


# ---- boot, before any HELLO -------------------------------------------------------------------------


def test_boot_ready_names_the_gateway(gw: Gateway) -> None:
    ready = of(gw.boot["ready"], protocol.Ready)
    assert ready, f"{gw.name}: no READY at boot: {gw.boot['ready']}"
    r = ready[-1]
    assert (r.protocol_version, r.schema_hash, r.role) == (V, protocol.SCHEMA_HASH, protocol.Role.GATEWAY)
    assert bool(r.capabilities & protocol.Capabilities.EMULATED) is gw.emulated
    assert r.max_robots >= len(ROBOTS)


def test_boot_team_is_empty_so_a_command_is_not_configured(gw: Gateway) -> None:
    """README, Boot: an empty team; COMMAND before the first CONFIG -> ERROR(not_configured)."""
    errors = of(gw.boot["command"], protocol.Error)
    assert errors == [protocol.Error(code=protocol.ErrorCode.NOT_CONFIGURED, ref_id=0x10, ref_seq=1,
                                     detail=ROBOTS[0])], gw.boot["command"]
    assert not of(gw.boot["command"], protocol.LinkStats)
    if gw.emulated:  # the emulator is its own pose source; the harness injects the lab's, not the gateway's
        assert not of(gw.boot["command"], protocol.Pose)


def test_config_without_hello_is_acknowledged_with_the_radio_settings_used(gw: Gateway) -> None:
    """README, What the gateway answers: ERROR(ok, 0x40, 0, ARC used | ARD used << 8)."""
    acks = of(gw.boot["config"], protocol.Error)
    assert len(acks) == 1 and (acks[0].code, acks[0].ref_id, acks[0].ref_seq) == (0, 0x40, 0), acks
    arc, ard = acks[0].detail & 0xFF, acks[0].detail >> 8
    # the gateway may lower ARC (every worst-case exchange must fit the tick) and raise ARD (a
    # 24-byte ACK payload must fit the wait), never the other way (README, nRF24L01 settings)
    assert arc <= SETTINGS.retries and SETTINGS.retry_delay <= ard <= 15, (arc, ard)


def test_nothing_waits_for_hello(gw: Gateway) -> None:
    """README, Nothing waits for HELLO: with a team, ticks bring TELEMETRY and LINK_STATS."""
    got = gw.boot["ticks"]
    assert {m.robot for m in of(got, protocol.Telemetry)} == set(ROBOTS)
    if gw.emulated:  # the emulator is a pose source too (the harness here injects no lab POSE)
        assert {m.robot for m in of(got, protocol.Pose)} == set(ROBOTS)
    assert 2 <= len(of(got, protocol.LinkStats)) <= BOOT_TICKS
    assert not of(got, protocol.Error) and gw.decoder.errors == 0


# ---- the handshake ------------------------------------------------------------------------------------


def test_the_host_handshake(gw: Gateway) -> None:
    session = GatewaySession(gw.transport, gw.clock, ROBOTS)
    session.read_timeout = gw.step_s
    session.decoder = gw.decoder
    gw.drain()
    ready = session.handshake(timeout_s=gw.wall_s)
    assert ready.schema_hash == protocol.SCHEMA_HASH and ready.role == protocol.Role.GATEWAY
    gw.drain()


def test_hello_of_another_schema_is_answered_and_changes_nothing(gw: Gateway) -> None:
    """README, Handshake 2 and 'no handshake state'.

    READY + ERROR(schema_mismatch, 0x01, 0, our hash & 0xFFFF), and the gateway goes on as before.
    """
    gw.drain()
    gw.write(protocol.Hello(protocol_version=V, schema_hash=protocol.SCHEMA_HASH ^ 0x5A5A0001))
    got = gw.collect(is_(protocol.Error, ref_id=0x01))
    got += gw.collect(is_(protocol.Ready), nudge=True) if not of(got, protocol.Ready) else []
    try:
        ready = of(got, protocol.Ready)
        assert ready and ready[-1].schema_hash == protocol.SCHEMA_HASH, got
        want = protocol.Error(code=protocol.ErrorCode.SCHEMA_MISMATCH, ref_id=0x01, ref_seq=0,
                              detail=protocol.SCHEMA_HASH & 0xFFFF)
        assert of(got, protocol.Error) == [want], got
        # the gateway is as before: COMMANDs are taken (no ERROR) and bring TELEMETRY
        ticks: list[M] = []
        for _ in range(3):
            ticks += gw.tick()[1]
        assert not of(ticks, protocol.Error), ticks
        assert {m.robot for m in of(ticks, protocol.Telemetry)} == set(ROBOTS)
    finally:  # a gateway that (wrongly) kept a refusal must not fail the tests after this one too
        gw.drain()
        gw.write(protocol.Hello(protocol_version=V, schema_hash=protocol.SCHEMA_HASH))
        gw.collect(is_(protocol.Ready), nudge=True)


def test_a_frame_of_another_version_is_answered_with_ready_only(gw: Gateway) -> None:
    """README serial rule 4: counted under `version` (serial_unknown), answered READY in v1 framing."""
    before = gw.tick()[1]
    other = (V % 255) + 1
    gw.write(build_frame(other, 0x01, struct.pack("<BI", other, 0x12345678)),
             build_frame(other, 0x10, protocol.Command(robot=1, seq=9, duty_left=0, duty_right=0, flags=0,
                                                       expiry_ms=5).pack()))
    got = gw.collect(is_(protocol.Ready))
    assert of(got, protocol.Ready), got
    assert gw.decoder.foreign_ready is None  # the answer is in our framing
    after = gw.tick()[1]
    assert not of(got + after, protocol.Error), got + after
    s0, s1 = of(before, protocol.LinkStats)[-1], of(after, protocol.LinkStats)[-1]
    assert s1.serial_unknown - s0.serial_unknown == 2
    assert s1.serial_crc_errors == s0.serial_crc_errors
    assert s1.serial_framing_errors == s0.serial_framing_errors


# ---- what is answered and what is only counted ------------------------------------------------------------


def test_damaged_frames_are_counted_not_answered(gw: Gateway) -> None:
    before = gw.tick()[1]
    good = protocol.encode_frame(protocol.Estop(reason=1))
    bad_crc = bytearray(good)
    bad_crc[-2] ^= 0x01 if bad_crc[-2] != 0x01 else 0x03
    damaged = b"".join((bytes(bad_crc),  # crc
                        b"\x09\x01\x10\x02\x00",  # cobs
                        b"\x42" * 70 + b"\x00",  # oversize
                        cobs_encode(bytes((V, 0x10, 0x00))) + b"\x00",  # truncated
                        build_frame(V, 0x55, b"\x01\x02"),  # unknown_id
                        build_frame(V, 0x10, b"\x01" * 9)))  # bad_length
    _, after = gw.tick(prefix=damaged)  # in the same write: the firmware's time runs from it
    assert not of(after, protocol.Error), after
    s0, s1 = of(before, protocol.LinkStats)[-1], of(after, protocol.LinkStats)[-1]
    assert s1.serial_crc_errors - s0.serial_crc_errors == 1
    assert s1.serial_framing_errors - s0.serial_framing_errors == 4  # cobs, oversize, truncated, bad_length
    assert s1.serial_unknown - s0.serial_unknown == 1
    assert {m.robot for m in of(after, protocol.Telemetry)} == set(ROBOTS)  # and it keeps going


def test_out_of_range_and_wrong_direction_are_answered(gw: Gateway) -> None:
    before = gw.tick()[1]
    gw.write(build_frame(V, 0x10, struct.pack("<BHhhBH", 1, 7, 300, 0, 1, 100)))  # duty 300
    got = gw.collect(is_(protocol.Error))
    assert of(got, protocol.Error) == [protocol.Error(code=protocol.ErrorCode.OUT_OF_RANGE, ref_id=0x10,
                                                      ref_seq=0, detail=0)], got
    gw.write(protocol.encode_frame(protocol.Pose(robot=1, timestamp_ms=0, x=0, y=0, heading=0)))
    got = gw.collect(is_(protocol.Error))
    assert of(got, protocol.Error) == [protocol.Error(code=protocol.ErrorCode.UNKNOWN_MESSAGE, ref_id=0x12,
                                                      ref_seq=0, detail=0)], got
    # whatever its fields: a READY with role 7 from the host is unknown_message, not out_of_range
    gw.write(build_frame(V, 0x02, struct.pack("<BIIBHB", V, protocol.SCHEMA_HASH, 0, 7, 0, 0)))
    got = gw.collect(is_(protocol.Error))
    assert of(got, protocol.Error) == [protocol.Error(code=protocol.ErrorCode.UNKNOWN_MESSAGE, ref_id=0x02,
                                                      ref_seq=0, detail=0)], got
    after = gw.tick()[1]
    s0, s1 = of(before, protocol.LinkStats)[-1], of(after, protocol.LinkStats)[-1]
    assert s1.serial_framing_errors - s0.serial_framing_errors == 1  # range
    assert s1.serial_unknown - s0.serial_unknown == 2  # messages the host never sends


def test_command_for_a_robot_outside_the_team(gw: Gateway) -> None:
    gw.drain()
    gw.write(protocol.Command(robot=9, seq=77, duty_left=0, duty_right=0, flags=1, expiry_ms=100))
    got = gw.collect(is_(protocol.Error))
    assert of(got, protocol.Error) == [protocol.Error(code=protocol.ErrorCode.UNKNOWN_ROBOT, ref_id=0x10,
                                                      ref_seq=77, detail=9)], got


def test_robot_address_is_acknowledged(gw: Gateway) -> None:
    gw.drain()
    gw.write(protocol.RobotAddress(robot=2, address=SETTINGS.address_base + b"\x02"))
    got = gw.collect(is_(protocol.Error))
    assert of(got, protocol.Error) == [protocol.Error(code=0, ref_id=0x41, ref_seq=0, detail=2)], got
    _, ticks = gw.tick()
    _, more = gw.tick()
    assert 2 in {m.robot for m in of(ticks + more, protocol.Telemetry)}  # same address: still reached


def test_too_many_robots_are_refused_and_the_team_stays(gw: Gateway) -> None:
    gw.drain()
    ready = of(gw.boot["ready"], protocol.Ready)[-1]
    if ready.max_robots >= 32:
        pytest.skip(f"{gw.name}: max_robots {ready.max_robots}: no robot_mask can ask for more")
    n = ready.max_robots + 1
    gw.write(config(mask=(1 << n) - 1))
    got = gw.collect(is_(protocol.Error, ref_id=0x40))
    assert of(got, protocol.Error) == [protocol.Error(code=protocol.ErrorCode.OUT_OF_RANGE, ref_id=0x40,
                                                      ref_seq=0, detail=n)], got
    ticks: list[M] = []
    for _ in range(2):
        ticks += gw.tick()[1]
    assert {m.robot for m in of(ticks, protocol.Telemetry)} == set(ROBOTS)


# ---- the tick -------------------------------------------------------------------------------------------


def test_accepted_commands_get_no_reply_and_telemetry_is_one_exchange_old(gw: Gateway) -> None:
    """README, Telemetry age: the TELEMETRY for the exchange carrying seq s names s - 1."""
    gw.tick()
    gw.tick()
    for _ in range(5):
        seq, got = gw.tick()
        assert not of(got, protocol.Error), got
        tel = of(got, protocol.Telemetry)
        assert {m.robot for m in tel} == set(ROBOTS), got
        assert {m.last_command_seq for m in tel} == {seq - 1}, (seq, tel)
        assert all(m.status & protocol.TelemetryStatus.MOTORS_ENABLED for m in tel)
        assert len(of(got, protocol.LinkStats)) == 1


def test_estop_gets_no_reply_and_the_robots_report_it(gw: Gateway) -> None:
    """README: ESTOP is never answered; every robot latches and says so in its TELEMETRY while only
    COMMANDs without `enable` come; an enabled COMMAND with a newer seq re-arms it."""
    gw.tick()
    gw.drain()
    gw.write(protocol.Estop(reason=0))
    got = gw.collect(is_(protocol.LinkStats))
    latched: set[int] = set()
    for _ in range(5):  # the ESTOP goes out at once; the TELEMETRY that shows it is one exchange old
        _, more = gw.tick(flags=0)  # COMMANDs without `enable` keep the ticks going and the latch on
        got += more
        tel = of(more, protocol.Telemetry)
        latched |= {m.robot for m in tel if m.status & protocol.TelemetryStatus.ESTOP_LATCHED}
        assert not any(m.status & protocol.TelemetryStatus.MOTORS_ENABLED
                       for m in tel if m.status & protocol.TelemetryStatus.ESTOP_LATCHED)
        if latched == set(ROBOTS):
            break
    assert latched == set(ROBOTS), of(got, protocol.Telemetry)
    rearmed: set[int] = set()
    for _ in range(3):
        _, more = gw.tick()
        got += more
        rearmed |= {m.robot for m in of(more, protocol.Telemetry)
                    if m.status & protocol.TelemetryStatus.MOTORS_ENABLED
                    and not m.status & protocol.TelemetryStatus.ESTOP_LATCHED}
    assert rearmed == set(ROBOTS), of(got, protocol.Telemetry)
    assert not of(got, protocol.Error), got
