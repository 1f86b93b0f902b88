"""The check's own little mission: phases of fixed duties sent through the real protocol.

    drive = CheckDrive(cfg, "sim://bringup/healthy")    # any port URL daftc run takes
    ready = drive.open()                                # the session's handshake (READY)
    drive.phase("rest", ticks=60, duties={})            # every robot enabled at duty 0
    drive.phase("spin.right", ticks=40, duties={r: (0, 77) for r in cfg.robots})
    drive.phase("loss", ticks=30, duties=..., hold=True)  # the last COMMAND resent, same seq
    drive.close()

Every tick: what the gateway sent is collected (``poll``, or ``wait_tick`` against a lockstep
stream, as the mission does), then one COMMAND per robot goes out in one write, then the clock
moves to the next tick.  With ``hold`` the COMMAND of the previous tick is sent again unchanged
(same seq): the gateway keeps relaying it and the robot sees only copies it must ignore, so its
failsafe is tested with the radio still up and its TELEMETRY still coming back.

What arrives is kept per robot as :class:`Sample` (encoders unwrapped, physical units), tagged
with the phase it arrived in; LINK_STATS and ERROR frames are kept too.

A keyed team (``auth``: a :class:`~host.link.secure.UnitAuth` over the gateway's radio ids, the one
the mission would use: host/runtime/gateway_auth.py) is driven through the authenticated path:
radio schedule v2, every command unit sealed, every TELEMETRY_V2 opened before it is used (a
robot refuses v1 COMMANDs: docs/security.md).  Its seq is the unit's ctr_lo, as in the mission;
``hold`` resends the same sealed unit (the robot refuses it as a replay and, with no unit opened
for 100 ms, still uplinks from its slot every 100 ms: firmware/src/logic/robot.h
REFUSED_UPLINK_QUIET_MS), which stages command loss as v1's same-seq copies do.

One gateway of several (``target``): its port, channel and robots; COMMANDs carry its radio ids
and what comes back is logged by team id.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace

import protocol
from host.config import LabConfig
from host.link import Transport, open_transport
from host.link.secure import UnitAuth
from host.link.session import GatewaySession
from host.runtime.clock_policy import choose_clock
from host.runtime.gateway_link import radio_settings_for, release

ACCEL_SCALE = 0.00059855  # m/s² per raw unit (TELEMETRY.accel_x)
GYRO_SCALE = 0.00013323124  # rad/s per raw unit (TELEMETRY.gyro_x)
BATTERY_SCALE = 0.05  # V per raw unit
HOLD_EXPIRY_MS = 1000  # a held COMMAND's expiry: longer than any failsafe under test
STREAM_TICK_TIMEOUT_S = 10.0


@dataclass(frozen=True)
class Sample:
    """One TELEMETRY as the host received it."""

    t: float  # host clock when it was collected, s
    phase: str
    last_command_seq: int
    accel: tuple[float, float, float]  # m/s², board axes
    gyro: tuple[float, float, float]  # rad/s
    enc_left: int  # unwrapped counts since the robot's first sample this session
    enc_right: int
    battery_v: float
    status: int  # TelemetryStatus bits


@dataclass
class RobotLog:
    """Everything one robot sent during the checks."""

    samples: list[Sample] = field(default_factory=list)
    link_stats: list[tuple[str, protocol.LinkStats]] = field(default_factory=list)
    sent_at: dict[int, float] = field(default_factory=dict)  # seq -> host time sent
    rtt_s: list[float] = field(default_factory=list)  # per seq: sent -> first TELEMETRY naming it
    last_new_at: float | None = None  # host time the last COMMAND of a new seq was sent
    hold_from: float | None = None  # last_new_at when the last hold phase began
    raw_enc: tuple[int, int] | None = None  # last raw (left, right)
    enc: tuple[int, int] = (0, 0)

    def in_phase(self, *phases: str) -> list[Sample]:
        return [s for s in self.samples if s.phase in phases]


def _unwrap16(prev: int, raw: int) -> int:
    return ((raw - prev + 0x8000) & 0xFFFF) - 0x8000


@dataclass(frozen=True)
class GatewayTarget:
    """One gateway the checks drive: ``index`` in the lab file's ``gateways:`` (None: the one
    ``gateway:``), its port and channel, its team robots and their radio ids."""

    index: int | None
    port: str
    channel: int
    robots: tuple[int, ...]
    radio_of: Mapping[int, int]

    @property
    def name(self) -> str:
        """How the report names it ("" for the one ``gateway:``)."""
        return "" if self.index is None else f"gateway {self.index}"


#: the gateway's UnitAuth once its transport is open (None: unauthenticated); may raise AuthError
AuthFor = Callable[[Transport, GatewayTarget], UnitAuth | None]


class CheckDrive:
    """A gateway session that runs the checks' phases and records what comes back."""

    def __init__(self, cfg: LabConfig, port: str, clock: str = "auto", target: GatewayTarget | None = None,
                 auth_for: AuthFor | None = None) -> None:
        self.cfg = cfg
        self.target = target if target is not None else GatewayTarget(
            None, port, cfg.gateway.radio.channel, tuple(cfg.robots), {r: r for r in cfg.robots})
        self.port = self.target.port
        self.robots = list(self.target.robots)  # team ids
        self.radio_of = dict(self.target.radio_of)
        self._team_of = {radio: team for team, radio in self.radio_of.items()}
        self.period = cfg.loop.period_s
        self.transport: Transport = open_transport(self.port, baudrate=cfg.gateway.baudrate)
        try:
            policy = choose_clock(clock, self.port, self.transport)
            self.auth: UnitAuth | None = auth_for(self.transport, self.target) if auth_for else None
        except BaseException:
            release([self.transport])
            raise
        self.clock = policy.clock
        self.stream_lockstep = policy.stream_lockstep
        # the checks are v1 procedures (acknowledged exchanges, a command the gateway holds and
        # resends while the host stays silent): radio schedule v1 whatever the lab file says --
        # but a keyed team, whose robots refuse v1 COMMANDs, in v2 (the sealer forces it)
        radio = replace(cfg.radio_settings(), schedule="v1")
        if self.target.index is not None:
            radio = radio_settings_for(radio, self.target.channel, self.radio_of)
        hooks: dict[str, object] = {}
        if self.auth is not None:
            auth = self.auth
            hooks = {"seal": self._seal, "open_uplink": lambda robot, payload: auth.open_uplink(payload).ok}
        self._holding = False
        self._warm = 0  # v1 warm-up COMMANDs of a keyed team sent so far (see phase)
        self._sealed: dict[int, bytes] = {}  # radio id -> the last sealed unit (resent by a hold)
        self.session = GatewaySession(self.transport, self.clock, sorted(self.radio_of.values()), radio,
                                      **hooks)  # type: ignore[arg-type]
        if self.stream_lockstep:
            self.session.read_timeout = 0.05
        self.logs = {r: RobotLog() for r in self.robots}
        self.errors: list[protocol.Error] = []
        self.seq = dict.fromkeys(self.robots, 0)
        self._last: dict[int, protocol.Command] = {}
        self._next = 0.0
        self.ready: protocol.Ready | None = None

    def open(self) -> protocol.Ready:
        self.ready = self.session.handshake(timeout_s=self.cfg.gateway.handshake_timeout_s)
        self._next = self.clock.now()
        return self.ready

    @property
    def authenticated(self) -> bool:
        """The team is driven through the authenticated path (v2, sealed units)."""
        return self.auth is not None and self.session.schedule == "v2"

    def _seal(self, robot: int, unit: bytes) -> bytes:
        """The session's unit sealer: a new counter per unit, but the last sealed unit again while a
        ``hold`` phase resends the last COMMAND (the robot must see a copy, not a newer command)."""
        assert self.auth is not None
        if self._holding and robot in self._sealed:
            return self._sealed[robot]
        sealed = self.auth.seal_command(unit)
        self._sealed[robot] = sealed
        return sealed

    def close(self, estop: bool = False) -> None:
        self._holding = False
        try:
            if estop:
                self.session.estop(reason=1)
        finally:
            try:
                if self.auth is not None:
                    self.auth.save()  # the counters used here: the mission continues above them
            finally:
                release([self.transport])

    def _collect(self, phase: str) -> None:
        msgs = self.session.wait_tick(STREAM_TICK_TIMEOUT_S) if self.stream_lockstep else self.session.poll()
        now = self.clock.now()
        team_of = self._team_of
        for m in msgs:
            if isinstance(m, protocol.Telemetry) and m.robot in team_of:
                self._telemetry(self.logs[team_of[m.robot]], team_of[m.robot], m, now, phase)
            elif isinstance(m, protocol.LinkStats) and m.robot in team_of:
                self.logs[team_of[m.robot]].link_stats.append((phase, m))
            elif isinstance(m, protocol.Error) and m.code != protocol.ErrorCode.OK:
                self.errors.append(m)

    def _telemetry(self, log: RobotLog, robot: int, m: protocol.Telemetry, now: float, phase: str) -> None:
        raw = (m.encoder_left, m.encoder_right)
        if log.raw_enc is not None:
            log.enc = (log.enc[0] + _unwrap16(log.raw_enc[0], raw[0]),
                       log.enc[1] + _unwrap16(log.raw_enc[1], raw[1]))
        log.raw_enc = raw
        sent = log.sent_at.pop(m.last_command_seq, None)
        if sent is not None:
            log.rtt_s.append(now - sent)
        ours = self.seq[robot]
        if 0 < ((m.last_command_seq - ours) & 0xFFFF) < 0x8000:
            self.seq[robot] = m.last_command_seq  # left by an earlier session: continue from there
        log.samples.append(Sample(
            t=now, phase=phase, last_command_seq=m.last_command_seq,
            accel=(m.accel_x * ACCEL_SCALE, m.accel_y * ACCEL_SCALE, m.accel_z * ACCEL_SCALE),
            gyro=(m.gyro_x * GYRO_SCALE, m.gyro_y * GYRO_SCALE, m.gyro_z * GYRO_SCALE),
            enc_left=log.enc[0], enc_right=log.enc[1], battery_v=m.battery * BATTERY_SCALE,
            status=m.status))

    def phase(self, name: str, ticks: int, duties: Mapping[int, tuple[int, int]],
              enable: bool = True, hold: bool = False) -> None:
        """``ticks`` ticks of one COMMAND per robot: raw (duty_left, duty_right) from ``duties``
        (absent robots: 0, 0), enabled or not; ``hold``: resend each robot's last COMMAND as is."""
        if hold:
            for log in self.logs.values():
                log.hold_from = log.last_new_at
        self._holding = hold
        for _ in range(ticks):
            self._collect(name)
            now = self.clock.now()
            self._warm = self._warm + 1 if self.session.warming_up else 0
            cmds: list[protocol.Message] = []
            for r in self.robots:
                last = self._last.get(r)
                if hold and last is not None:
                    cmds.append(last)
                    continue
                rid = self.radio_of[r]
                if self.auth is not None and self.authenticated:
                    # the unit's ctr_lo (host/link/secure.py); the v1 warm-up COMMANDs (refused by
                    # a keyed robot) count on above it, so a lockstep stream never takes one tick
                    # for a copy of the last (same seq) nor the first sealed batch for a copy
                    self.seq[r] = (self.auth.next_seq(rid) + self._warm) & 0xFFFF
                else:
                    self.seq[r] = (self.seq[r] + 1) & 0xFFFF
                dl, dr = duties.get(r, (0, 0))
                cmd = protocol.Command(
                    robot=rid, seq=self.seq[r], duty_left=dl if enable else 0, duty_right=dr if enable else 0,
                    flags=int(protocol.CommandFlags.ENABLE) if enable else 0,
                    expiry_ms=(HOLD_EXPIRY_MS if name.startswith("failsafe")
                               else self.cfg.loop.command_expiry_ms))
                self._last[r] = cmd
                self.logs[r].sent_at[cmd.seq] = now
                self.logs[r].last_new_at = now
                cmds.append(cmd)
            self.session.send(cmds)
            self._next += self.period
            self.clock.sleep_until(self._next)
        self._collect(name)
        self._holding = False

