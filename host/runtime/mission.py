"""The mission: the lab configuration, a gateway link, the team controller and the 100 Hz loop.

Per tick k (mission time t_k = k · period, controller time t_k + period):

1. collect what the gateway sent (TELEMETRY, POSE, LINK_STATS, ERROR) and turn it into
   measurements (:mod:`host.runtime.odometry`); a failed read or a gateway silent for more than
   ``gateway.silence_ticks`` ticks is LINK LOST (:mod:`host.runtime.link_policy`);
2. update which robots are reachable (:mod:`host.runtime.reachability`) and tell the team logic;
3. run every robot's agent (:class:`host.team.controller.TeamController`);
4. send one COMMAND per robot (sequence number, enable flag, expiry) in one write;
5. log everything to the run log (:mod:`host.runtime.runlog`), handed once per tick to the
   child process that writes it (:mod:`host.runtime.runlog_process`).

The outcome (``completed``, ``degraded``, ``aborted``) and its reasons: :mod:`host.runtime.outcome`.

Gateways: one :class:`~host.runtime.gateway_link.GatewayLink` per gateway (``self.links``): the one
``gateway:`` (every robot, radio id = team id), or each entry of ``gateways:``.  Steps 1 and 4 run
per gateway; link loss, E-STOP and reconnect are per gateway; with several, a lost gateway's robots
are unreachable at once and the others drive on (no team hold; docs/architecture.md, "Several
gateways").

Clocks: :mod:`host.runtime.clock_policy` (lockstep or wall, and how the gateway keeps in step).
Link loss and reconnect: :mod:`host.runtime.link_policy`.  Reachability:
:mod:`host.runtime.reachability`.  The run log's records: :mod:`host.runtime.mission_log`
(received messages, measurements with the tick's link decisions, config) and
:mod:`host.runtime.mission_record` (decisions, events, the summary).  The live status line:
:mod:`host.runtime.live_status`.

Telemetry age: a TELEMETRY sample is taken when a COMMAND reaches the robot and names that
command (``last_command_seq``), so its age when the host reads it is at most the time since
the host sent that command.  ``telemetry_age_p99_ms`` is that bound: 20 ms on a clean link at
100 Hz (one tick to the robot, one ACK payload back), more when exchanges are retried or lost.

Start: nothing is written (not even the output directory) before the handshake succeeded.  A
robot whose first TELEMETRY names a command seq this session never sent was left latched by an
earlier session (E-STOP or failsafe): it would drop our commands as older, so the mission continues
its seq from there, which re-arms it with the first enabled command (event ``rearmed``; the
summary's ``at_start`` says what it reported).

Safety: on any error, Ctrl-C, a link loss, or the end of the mission, ESTOP goes to every robot
before the link is closed.  Ctrl-C (KeyboardInterrupt) and errors after the start end the mission
``aborted`` with a summary; they are not re-raised.
"""

from __future__ import annotations

import contextlib
import gc
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import protocol
from host.calibrate.file import calibration_build_warning, calibration_dict
from host.calibrate.model import Calibration, apply_noise_floor, wheel_params, wheel_scale
from host.config import LabConfig
from host.control.motor_model import DUTY_STEPS
from host.errors import ConfigError
from host.link import LinkLostError, Transport
from host.link.errors import LinkError
from host.link.secure import security_record, security_summary, session_hooks, unit_auth_for
from host.link.session import GatewaySession
from host.runtime.clock import Clock, SimClock
from host.runtime.clock_policy import choose_clock, is_inprocess
from host.runtime.gateway_auth import TeamAuth, team_auths, team_security_summary
from host.runtime.gateway_link import (
    GatewayLink,
    gateway_plan,
    group_plan,
    open_transports,
    radio_settings_for,
    release,
    retag,
)
from host.runtime.ground_truth import TOPIC as GROUND_TRUTH_TOPIC
from host.runtime.ground_truth import ground_truth
from host.runtime.input_gate import AppliedDuty, InputGate
from host.runtime.link_policy import LinkWatch, Reconnector
from host.runtime.live_status import status_text
from host.runtime.loop import FixedRateLoop, LoopStats, SlowTick
from host.runtime.mission_log import (
    config_record,
    log_message,
    measurement_record,
    safety_record,
    slow_tick_record,
)
from host.runtime.mission_record import MissionRecord
from host.runtime.odometry import OdometryTracker
from host.runtime.outcome import Reason, decide, mission_reasons
from host.runtime.reachability import Reachability
from host.runtime.realtime import RealtimeState, apply_realtime
from host.runtime.runlog import RunLog
from host.runtime.runlog_process import FiguresDone, RunLogProcess, WriterAhead
from host.runtime.thread_usage import ThreadUsageProbe
from host.team.bus import TeamBus
from host.team.bus_registry import make_bus
from host.team.controller import TeamController
from protocol.errors import DaftcError

ESTOP_OPERATOR, ESTOP_ERROR, ESTOP_EXIT = 0, 1, 2
_LATCHED = int(protocol.TelemetryStatus.ESTOP_LATCHED)
_STATUS_NAMES = (
    (int(protocol.TelemetryStatus.ESTOP_LATCHED), "estop_latched"),
    (int(protocol.TelemetryStatus.FAILSAFE), "failsafe"),
    (int(protocol.TelemetryStatus.COMMAND_EXPIRED), "command_expired"),
)


def status_names(status: int) -> list[str]:
    """The latch bits of a TELEMETRY status, by name (empty: the robot applies our commands)."""
    return [name for bit, name in _STATUS_NAMES if status & bit]


@dataclass
class MissionResult:
    summary: dict[str, Any]
    log_path: Path | None
    #: with ``MissionOptions.figures_dir``: waits for the figures the log writer draws (None: none asked)
    figures: Callable[[], FiguresDone] | None = None


@dataclass
class MissionOptions:
    config: LabConfig
    port: str
    config_text: str = ""  # the YAML the config came from, kept in the log for `daftc replay`
    clock: str = "auto"  # auto | lockstep | wall
    duration_s: float | None = None
    log_path: Path | None = None  # its folder is created once the start succeeded
    #: draw the figures of the log (host.plots) into this folder once it is finished, if a tick ran:
    #: in the log writer's process, from the records it holds (MissionResult.figures waits for them)
    figures_dir: Path | None = None
    scenario: str = ""
    metadata: dict[str, str] = field(default_factory=dict)
    on_progress: Callable[[float, str], None] | None = None
    on_warning: Callable[[str], None] | None = None  # e.g. an FTDI latency timer above 1 ms
    progress_every_s: float = 1.0
    stream_tick_timeout_s: float = 30.0  # lockstep: silence before link lost (a dead gateway fails at once)
    reconnect_interval_s: float = 0.5
    #: host.calibrate's per-robot per-wheel models: the healthy-motor twin and the encoder scale use
    #: them (None: every robot is the nominal model, as before)
    calibration: Calibration | None = None
    #: the lab's auth.keys, resolved (issue 15: v2 command units sealed, uplinks opened with the
    #: robots' keys; an in-process emulator with keyed robots gives its own keys instead)
    key_file: Path | None = None
    #: the log writer's process, started early by the caller (host.cli: its start-up overlaps ours)
    writer_ahead: WriterAhead | None = None
    #: a team split across processes (host.agent.gateway_group, ``daftc agent --gateway K``): the
    #: robots of the team (``config.robots``) this mission drives, whole gateways of ``gateways:``
    #: (None: the whole team), and the team bus to use (opened by the caller, closed with the
    #: mission; None: make_bus of the lab's team_bus:)
    robots: list[int] | None = None
    bus: TeamBus | None = None


class Mission:
    def __init__(self, opts: MissionOptions) -> None:
        self.opts = opts
        cfg = opts.config
        self.cfg = cfg
        self.period = cfg.loop.period_s
        self.duration = opts.duration_s if opts.duration_s is not None else cfg.loop.duration_s
        self.robots = list(cfg.robots)
        plan = gateway_plan(cfg, opts.port)  # host/runtime/gateway_link.py: one entry per gateway
        if opts.robots is not None:  # a group of the team: its gateways alone
            self.robots, plan = group_plan(cfg, plan, opts.robots)
        self.multi = bool(cfg.gateways)  # several gateways (the lab file's gateways:)
        # the agents' bus (the lab file's team_bus:), or the caller's for a split team
        self.bus = opts.bus if opts.bus is not None else make_bus(cfg.team_bus, list(cfg.robots))
        transports = open_transports([p for p, _, _, _ in plan], cfg.gateway.baudrate)
        for transport in transports:
            for note in getattr(transport, "warnings", ()):
                if opts.on_warning is not None:
                    opts.on_warning(note)
        try:
            self.clock_policy = policy = choose_clock(opts.clock, plan[0][0], transports[0])
            if any(is_inprocess(t) != policy.inprocess for t in transports):
                raise ConfigError("gateways", "mix of in-process emulators (sim://) and other ports: "
                                  "one clock cannot drive both; use sim:// for every gateway or none")
        except BaseException:
            release(transports)
            raise
        self.mode = policy.mode
        self.clock: Clock = policy.clock
        self.inprocess = policy.inprocess
        self.stream_lockstep = policy.stream_lockstep
        try:  # several gateways: one UnitAuth per gateway, by radio id (host/runtime/gateway_auth.py)
            auths = (team_auths(opts.key_file, self.robots, plan, transports) if self.multi else
                     [unit_auth_for(opts.key_file, self.robots, transports[0])])
        except BaseException:
            release(transports)
            raise
        self.unit_auth: Any = auths[0] if not self.multi or not any(auths) else TeamAuth(
            [(f"gateway {g} ({e[0]})", e[3], a) for g, (e, a) in enumerate(zip(plan, auths, strict=True))])
        self.links: list[GatewayLink] = []
        for g, (entry, transport) in enumerate(zip(plan, transports, strict=True)):
            port, channel, robots, radio_of = entry
            hooks = session_hooks(auths[g])
            radio = cfg.radio_settings() if not self.multi else radio_settings_for(
                cfg.radio_settings(), channel, radio_of)
            session = GatewaySession(transport, self.clock, sorted(radio_of.values()), radio, **hooks)
            if self.stream_lockstep:
                session.read_timeout = 0.05
            watch = LinkWatch(cfg.gateway.silence_ticks, cfg.gateway.on_link_loss)
            reconnector = Reconnector(
                port, cfg.gateway.baudrate, sorted(radio_of.values()), radio,
                cfg.gateway.handshake_timeout_s, opts.reconnect_interval_s,
                read_timeout=0.05 if self.stream_lockstep else 0.0, session_hooks=hooks,
            )
            self.links.append(GatewayLink(g, port, robots, radio_of, transport, session, watch,
                                          reconnector, channel))
            if self.multi:
                watch.name = self.links[-1].name
        if self.multi and self.inprocess:  # every emulator moves with the clock (shared worlds: once)
            assert isinstance(self.clock, SimClock)
            self.clock.advance_hooks[:] = [t.advance_to for t in transports]  # type: ignore[attr-defined]
        self._radio_id = {r: rid for link in self.links for r, rid in link.radio_of.items()}
        self._gateway_of = {r: g for g, link in enumerate(self.links) for r in link.radio_of}
        self._warm: list[int] = []  # per gateway: v1 warm-up ticks in a row (_commands)
        cal = opts.calibration
        self.controller = TeamController(self.robots, cfg.controller, bus=self.bus, team=list(cfg.robots),
                                         wheel_params=None if cal is None else wheel_params(cal))
        if cal is not None:  # the rest noise it measured is the FDI's noise floor per robot
            apply_noise_floor(cal, self.robots, self.controller.estimator)
        self.odometry = OdometryTracker(
            self.robots, cfg.odometry, cfg.controller.robot.r, cfg.controller.robot.L,
            clock_window=cfg.controller.estimator.fusion.clock_window,
            wheel_scale=None if cal is None else wheel_scale(cal),
        )
        self.seq = dict.fromkeys(self.robots, 0)
        self.record = MissionRecord(self.robots, self.controller, self.period)
        self.records = self.record.records
        self.events = self.record.events
        self.formation_errors = self.record.formation_errors
        self.telemetry_ages = self.record.telemetry_ages
        self.gate = InputGate(self.robots)
        self.gated = self.gate.gated
        self.link_stats: dict[int, protocol.LinkStats] = {}
        self.log: RunLog | None = None
        self._log_process: RunLogProcess | None = None  # self.log, when written by a child process
        self.reach = Reachability(
            self.robots, cfg.loop.unreachable_after_ticks, cfg.loop.reachable_after_ticks
        )
        self.reconnects = 0
        self._next_progress = 0.0
        self.completed = False  # every tick of the mission ran
        self.started = False  # the handshake succeeded: from here on a summary is always written
        self.reasons: list[Reason] = []  # why the mission ended early (aborted), if it did
        self.ticks_run = 0
        self._wrong_key: set[int] = set()  # robots named by _check_auth
        self._tick_t = 0.0  # mission time of the tick in progress
        self._waited = 0.0  # wall seconds spent waiting for a lockstep stream gateway's tick
        self._sent_at: dict[int, dict[int, float]] = {r: {} for r in self.robots}  # robot -> seq -> t sent
        self._heard: set[int] = set()  # robots whose TELEMETRY arrived this tick
        self._first_status: dict[int, int] = {}  # robot -> the status of its first TELEMETRY
        self._rearm_fresh: set[int] = set()  # resume: members measured since the reconnect
        self._rearm_ticks = 0
        self._rebase: float | None = None  # path parameter the team was re-based to this tick
        self._held = False  # the team controller is held (resume policy, link lost or re-arming)
        # which duty each robot applied, from TELEMETRY (its commands expire after command_expiry_ms)
        self.applied = AppliedDuty(self.robots, cfg.loop.command_expiry_ms * 1e-3)
        self.realtime = RealtimeState()  # what loop.realtime got from the OS (wall clock only)

    # the first (with the one ``gateway:``, the only) gateway's link, transport and session
    @property
    def transport(self) -> Transport:
        return self.links[0].transport

    @property
    def session(self) -> GatewaySession:
        return self.links[0].session

    @property
    def link(self) -> LinkWatch:
        """The link state; with several gateways a snapshot over all of them (:meth:`_links_view`)."""
        return self.links[0].link if not self.multi else self._links_view()

    @property
    def link_up(self) -> bool:
        return all(link.link.up for link in self.links)

    def _links_view(self) -> LinkWatch:
        """Several gateways: one LinkWatch for the outcome and the summary (up: every gateway up;
        every gateway's losses, reconnects and E-STOP attempts in time order)."""
        first = self.links[0].link
        view = LinkWatch(first.silence_ticks, first.policy, up=self.link_up)
        for link in self.links:
            view.losses += link.link.losses
            view.reconnected_at += link.link.reconnected_at
            view.estop_attempts += link.link.estop_attempts
        view.losses.sort(key=lambda loss: loss.detected_s)
        view.reconnected_at.sort()
        view.estop_attempts.sort(key=lambda a: float(a["t"]))
        return view

    # -- helpers -----------------------------------------------------------------------------

    def _collect(self, gw: GatewayLink, t_ctrl: float, t: float) -> None:
        if not gw.link.up:
            return
        if self.stream_lockstep:  # the last tick's messages; resends its COMMANDs if the line lost some
            waited = time.perf_counter()
            msgs = gw.session.wait_tick(self.opts.stream_tick_timeout_s)
            self._waited += time.perf_counter() - waited
        else:
            msgs = gw.session.poll()
        msgs = gw.incoming(msgs)  # team ids (the one gateway: as they came)
        log = self.log
        # bound once per tick: the loop below runs for each of the ~9 messages of every tick
        records, heard, sent_at, period = self.records, self._heard, self._sent_at, self.period
        saw_telemetry, applied_on = self.gate.saw_telemetry, self.applied.on_telemetry
        odometry = self.odometry
        telemetry_cls, pose_cls = protocol.Telemetry, protocol.Pose
        for m in msgs:
            if log is not None:
                log_message(log, t, m)
            if isinstance(m, telemetry_cls):
                robot, last_seq = m.robot, m.last_command_seq
                rec = records.get(robot)
                if rec is not None:
                    rec.telemetry_received += 1
                    heard.add(robot)
                    self._check_latch(m, t)
                    saw_telemetry(robot, last_seq, m.status)
                sent_of = sent_at.get(robot)
                sent = None if sent_of is None else sent_of.get(last_seq)
                # the send time on the controller's scale (mission time + period) bounds the sample time
                report = applied_on(robot, last_seq, m.status, m.seq)
                duty, span = (None, None) if report is None else report
                odometry.on_telemetry(m, t_ctrl, None if sent is None else sent + period, duty,
                                      None if span is None else (span[0] + period, span[1] + period))
                if sent is not None:  # sampled when that command arrived: its age is an upper bound
                    self.telemetry_ages.append(t - sent)
            elif isinstance(m, pose_cls):
                odometry.on_pose(m, t_ctrl)
            elif isinstance(m, protocol.LinkStats):
                self.link_stats[m.robot] = m
            elif isinstance(m, protocol.Error) and m.code != protocol.ErrorCode.OK:
                self.record.event(
                    t,
                    "nack",
                    f"{gw.name if self.multi else 'gateway'}: "
                    f"{protocol.ErrorCode(m.code).name.lower()} for message "
                    f"0x{m.ref_id:02X} seq {m.ref_seq} (detail {m.detail})",
                )

    def _check_latch(self, m: protocol.Telemetry, t: float) -> None:
        """A robot's first TELEMETRY: latched by an earlier session?  Later: E-STOP latched?"""
        r = m.robot
        if r not in self._first_status:
            self._first_status[r] = m.status
            self.records[r].at_start = ",".join(status_names(m.status)) or "ok"
            last = m.last_command_seq
            if last and last not in self._sent_at[r]:
                # an earlier session's seq: the robot drops ours as older until we pass it
                self.seq[r] = last
                self.records[r].rearmed = True
                said = ", ".join(status_names(m.status)) or "no latch"
                self.record.event(
                    t, "rearmed",
                    f"robot {r}: left by an earlier session ({said}, last command seq {last}); "
                    f"re-armed: commands continue at seq {(last + 1) & 0xFFFF}", r,
                )
        elif m.status & _LATCHED and t >= self.cfg.loop.stale_after_ticks * self.period:
            rec = self.records[r]
            if not rec.estop_latched_ticks:
                self.record.event(t, "estop_latched", f"robot {r}: reports E-STOP latched", r)
            rec.estop_latched_ticks += 1

    def _commands(self, wheel_cmds: dict[int, Any]) -> list[protocol.Message]:
        out: list[protocol.Message] = []
        expiry = self.cfg.loop.command_expiry_ms
        t = self._tick_t
        radio_id = self._radio_id
        if self.unit_auth is not None:  # v1 warm-up ticks in a row, per gateway (below)
            self._warm = [w + 1 if gw.session.warming_up else 0
                          for w, gw in zip(self._warm or [0] * len(self.links), self.links, strict=True)]
        for r in self.robots:
            c = wheel_cmds[r]
            # authenticated: the seq IS the unit's ctr_lo (the robot reports it back as
            # last_command_seq), so it is the counter the sealer uses next; the v1 warm-up
            # COMMANDs (a keyed robot refuses them) count on above it, so a lockstep stream
            # gateway takes neither the next warm-up tick nor the first sealed batch for a copy
            if self.unit_auth is not None and (  # several gateways: a keyed robot's is v2
                    self.unit_auth.keyed(r) if self.multi else self.session.schedule == "v2"):
                self.seq[r] = (self.unit_auth.next_seq(r) + self._warm[self._gateway_of[r]]) & 0xFFFF
            else:
                self.seq[r] = (self.seq[r] + 1) & 0xFFFF
            sent = self._sent_at[r]
            sent[self.seq[r]] = t
            sent.pop((self.seq[r] - 256) & 0xFFFF, None)
            self.applied.sent(r, self.seq[r], (c.duty_right / DUTY_STEPS, c.duty_left / DUTY_STEPS)
                              if c.enable else (0.0, 0.0), t)
            flags = protocol.CommandFlags.ENABLE if c.enable else 0
            rid = radio_id[r]
            cmd = protocol.Command(
                robot=rid,
                seq=self.seq[r],
                duty_left=int(c.duty_left) if c.enable else 0,
                duty_right=int(c.duty_right) if c.enable else 0,
                flags=int(flags),
                expiry_ms=expiry,
            )
            out.append(cmd if rid == r else retag(cmd, r))  # team ids (GatewayLink.outgoing)
        return out

    # -- the link ----------------------------------------------------------------------------

    def _link_lost(self, gw: GatewayLink, t: float, reason: str) -> None:
        """LINK LOST: E-STOP attempted, the team held (resume) or the mission ended (abort).  With
        several gateways (resume) only this gateway's robots are lost: unreachable at once, the
        others drive on (host/runtime/gateway_link.py)."""
        expiry = self.cfg.loop.command_expiry_ms * 1e-3
        stopped_by = (t if gw.last_sent_t is None else gw.last_sent_t) + expiry
        gw.link.lost(t, reason, stopped_by)
        if not self.multi:
            self.record.event(t, "link_lost", f"LINK LOST: {reason}; every robot's failsafe has stopped "
                                              f"it by t = {stopped_by:.2f} s (command expiry)")
        else:
            self.record.event(t, "link_lost", f"LINK LOST: {gw.name}: {reason}; the failsafe of its "
                                              f"robots {gw.robots} has stopped them by t = "
                                              f"{stopped_by:.2f} s (command expiry)")
        self._estop_attempt(gw, t, ESTOP_ERROR)
        if gw.link.policy == "abort":
            self.reasons.append(Reason(
                "link_lost", f"{gw.name if self.multi else 'gateway'} link lost at t = {t:.2f} s "
                             f"({reason}); on_link_loss: abort",
                aborts=True,
            ))
        elif self.multi:
            for r in self.reach.mark_unreachable(t, gw.robots):
                self.controller.set_unreachable(r, True)
                self.record.event(t, "unreachable", f"robot {r}: unreachable, its gateway {gw.index} "
                                                    "is lost; dropped from the formation (not a fault)", r)
        else:
            self.controller.set_hold(True)
            self._held = True
        self._next_progress = 0.0  # show it now

    def _estop_attempt(self, gw: GatewayLink, t: float, reason: int) -> None:
        ok, detail = True, "sent"
        if gw.transport.closed:
            ok, detail = False, "the port is closed"
        else:
            try:
                gw.session.estop(reason)
            except LinkError as exc:
                ok, detail = False, str(exc)
        attempt: dict[str, float | bool | str] = {"t": t, "ok": ok, "detail": detail}
        if self.multi:
            attempt["gateway"] = gw.index
        gw.link.estop_attempts.append(attempt)
        name = f"{gw.name}: " if self.multi else ""
        self.record.event(t, "estop", f"{name}E-STOP {'sent' if ok else 'failed: ' + detail}")

    def _attach(self, gw: GatewayLink) -> Callable[[Transport], None]:
        """How a reopened transport of ``gw`` joins the clock (several emulators: its own hook)."""
        if not self.multi:
            return self.clock_policy.attach

        def attach(transport: Transport) -> None:
            if isinstance(self.clock, SimClock) and hasattr(transport, "advance_to"):
                self.clock.advance_hooks[gw.index] = transport.advance_to

        return attach

    def _reconnect(self, gw: GatewayLink, t: float) -> None:
        began = self.clock.now()
        if not gw.reconnector.due(began):
            return
        old = gw.session
        try:
            gw.transport, gw.session = gw.reconnector.reopen(gw.transport, self.clock, self._attach(gw))
        except LinkError as exc:
            self.record.event(t, "reconnect_failed", f"{gw.name}: {exc}" if self.multi else str(exc))
            return
        t = round(t + self.clock.now() - began, 6)  # the handshake took time: its deadlines are skipped
        gw.serial_errors_before += int(old.decoder.errors)
        gw.gateway_resets_before += old.gateway_resets
        gw.link.restored(t)
        gw.reconnects += 1
        self.reconnects += 1
        if self.multi:  # no team hold: its robots rejoin once reachable again (TELEMETRY, the count)
            gw.link.rearming = False
            self.reach.restart(gw.robots)
            self.record.event(t, "reconnected", f"{gw.name}: link restored, gateway re-configured "
                                                f"(HELLO/READY, CONFIG); robots {gw.robots} rejoin "
                                                "once reachable")
        else:
            self.reach.restart()
            self._rearm_fresh.clear()
            self._rearm_ticks = 0
            self.record.event(t, "reconnected", f"{self.opts.port}: link restored, gateway re-configured "
                                                "(HELLO/READY, CONFIG); re-arming the robots")
        self._next_progress = 0.0

    def _resume_if_ready(self, t: float) -> None:
        """After a reconnect: once every member has a fresh measurement (or the reachability bound
        passed), re-base the reference at the robots' positions and release the hold."""
        self._rearm_ticks += 1
        members = [r for r in self.robots
                   if r not in self.reach.unreachable() and not self.controller.agents[r].excluded]
        waiting = [r for r in members if r not in self._rearm_fresh]
        if waiting and self._rearm_ticks <= self.cfg.loop.unreachable_after_ticks:
            return
        s0 = self.controller.path_s
        s = self.controller.nearest_path_parameter()
        self.controller.rebase(s)
        self.controller.set_hold(False)
        self._held = False
        self.links[0].link.rearming = False
        self._rebase = s
        self.record.event(t, "resumed", f"team resumed: reference re-based from path s = {s0:.2f} s "
                                        f"to {s:.2f} s, at the robots' positions (no catch-up)")

    def _update_reachability(self, t: float) -> None:
        for r, reachable in self.reach.update(t, self._heard):
            self.controller.set_unreachable(r, not reachable)
            loop = self.cfg.loop
            n = loop.reachable_after_ticks if reachable else loop.unreachable_after_ticks
            text = (f"robot {r}: unreachable, no TELEMETRY for {n} ticks; dropped from the formation "
                    "(not a fault)" if not reachable else
                    f"robot {r}: reachable again (TELEMETRY in {n} ticks in a row); rejoins the formation")
            self.record.event(t, "unreachable" if not reachable else "reachable", text, r)
            self._next_progress = 0.0
        if self.unit_auth is not None:  # once per tick while the link is up (tick k = ticks_run)
            self._check_auth(self.ticks_run, t)

    def _check_auth(self, k: int, t: float) -> None:
        """Names a robot whose uplinks all fail authentication (once: an event, a warning and a
        reason, so the mission is not ``completed``), and logs ``/security`` once a second."""
        auth = self.unit_auth
        assert auth is not None
        for r in auth.wrong_key_robots():
            if r in self._wrong_key:
                continue
            self._wrong_key.add(r)
            text = auth.wrong_key_problem(r)
            self.reasons.append(Reason("wrong_key", text, r))
            self.record.event(t, "wrong_key", text, r)
            if self.opts.on_warning is not None:
                self.opts.on_warning(text)
        if self.log is not None and k % max(1, round(1.0 / self.period)) == 0:
            self.log.write("/security", t, security_record(k, auth))

    # -- the live line -----------------------------------------------------------------------

    def serial_errors(self) -> tuple[int, int]:
        """(bad frames the host received, bad frames the gateway received from the host so far)."""
        host = sum(gw.serial_errors_before + int(gw.session.decoder.errors) for gw in self.links)
        gw = max((s.serial_crc_errors + s.serial_framing_errors for s in self.link_stats.values()), default=0)
        return host, gw

    def _progress(self, t: float) -> None:
        cb = self.opts.on_progress
        if cb is None or t < self._next_progress:
            return
        self._next_progress = t + self.opts.progress_every_s
        lost = (sum(not gw.link.up for gw in self.links), len(self.links)) if self.multi else None
        cb(t, status_text(t, self.duration, self.link, self.reconnects, self.serial_errors(), self.records,
                          self.controller.diagnostics, self.link_stats, set(self.reach.unreachable()),
                          lost))

    # -- the loop ----------------------------------------------------------------------------

    def _tick(self, k: int, t_sched: float) -> bool:
        t = k * self.period
        self._tick_t = t
        t_ctrl = self.controller.t + self.period
        for gw in self.links:
            if not gw.link.up and gw.link.policy == "resume":
                self._reconnect(gw, t)
        self._heard.clear()
        self._rebase = None
        for gw in self.links:
            if not gw.link.up:
                continue
            frames = gw.session.decoder.counters["frames"]
            try:
                self._collect(gw, t_ctrl, t)
            except LinkLostError as exc:
                self._link_lost(gw, t, str(exc))
            else:
                if gw.link.silent_too_long(t, gw.session.decoder.counters["frames"] - frames):
                    ms = gw.link.silent * self.period * 1e3
                    self._link_lost(gw, t, f"{gw.transport.url}: the gateway sent nothing for "
                                           f"{gw.link.silent} ticks ({ms:.0f} ms)")
        up = self.link_up if not self.multi else any(gw.link.up for gw in self.links)
        rearming = self.links[0].link.rearming  # several gateways: never (no team hold)
        if up:
            self._update_reachability(t)
            if rearming:
                self._resume_if_ready(t)
                rearming = self.links[0].link.rearming
        meas = self.gate.apply(self.odometry.take(), self.seq, self.controller)
        if rearming:
            self._rearm_fresh.update(r for r, m in meas.items() if m is not None)
        self.record.measured(t, meas, set(self.reach.unreachable()), not up or rearming)
        if self.log is not None:
            rec = measurement_record(k, meas, self.gate.restarted_now)
            rec.update(hold=self._held, unreachable=self.reach.unreachable(), rebase=self._rebase)
            self.log.write("/measurement", t, rec)
        wheel_cmds = self.controller.tick(meas, self.period)
        if self.log is not None and (consistency := self.controller.consistency()):
            self.log.write("/consistency", t, {"k": k, "robots": consistency})  # NIS, innovations, R
        if self.log is not None and (safety := self.controller.safety_record()) is not None:
            self.log.write("/safety", t, safety_record(k, safety))  # the safety filter's activity
        cmds = self._commands(wheel_cmds)
        for gw in self.links:
            if not gw.link.up:
                continue
            try:
                gw.session.send(cmds if not self.multi else gw.outgoing(cmds))  # type: ignore[arg-type]
                gw.last_sent_t = t
            except LinkLostError as exc:
                self._link_lost(gw, t, str(exc))
        self.record.tick(k, t, cmds)
        if self.log is not None:
            if self.multi:
                self.log.write("/tick", t, {"k": k, "link_up": self.link_up,
                                            "gateways_up": [gw.link.up for gw in self.links]})
            else:
                self.log.write("/tick", t, {"k": k, "link_up": self.link_up})
            self.log.sync()
        self.ticks_run = k + 1
        self._progress(t)
        if any(r.aborts for r in self.reasons):
            return False
        return (k + 1) * self.period < self.duration - 1e-9

    def run(self) -> MissionResult:
        opts = self.opts
        meta = {
            "port": opts.port if not self.multi else ",".join(gw.port for gw in self.links),
            "clock": self.mode,
            "scenario": opts.scenario,
            "protocol_version": str(protocol.PROTOCOL_VERSION),
            "schema_hash": f"0x{protocol.SCHEMA_HASH:08X}",
            "robots": ",".join(map(str, self.robots)),
            "period_s": repr(self.period),
            **opts.metadata,
        }
        stats: LoopStats | None = None
        error: BaseException | None = None
        try:
            ready = self.session.handshake(timeout_s=self.cfg.gateway.handshake_timeout_s)
            for gw in self.links[1:]:  # several gateways: every one answers before anything starts
                gw.session.handshake(timeout_s=self.cfg.gateway.handshake_timeout_s)
            self.started = True
            cal = opts.calibration
            if cal is not None and ready.build_id != cal.build_id and opts.on_warning is not None:
                opts.on_warning(calibration_build_warning(cal, ready.build_id))
            if opts.log_path is not None:
                opts.log_path.parent.mkdir(parents=True, exist_ok=True)
                # written by a child process: chunk compression and disk writes stay out of the ticks
                self.log = self._log_process = RunLogProcess(
                    opts.log_path, self.cfg.log.flush_every_s, metadata=meta,
                    figures=opts.figures_dir is not None, ahead=opts.writer_ahead,
                )
                self.record.log = self.log
                self.log.write("/config", 0.0, config_record(
                    opts.config_text, self.duration, self.cfg,
                    None if opts.calibration is None else calibration_dict(opts.calibration)))
                # the emulator's fault schedule, for the figures (several gateways: not told yet)
                truth = ground_truth(self.transport) if not self.multi else None
                if truth is not None:
                    self.log.write(GROUND_TRUTH_TOPIC, 0.0, truth)
            if self.mode == "wall" and self.cfg.loop.realtime.wanted:
                self.realtime = apply_realtime(self.cfg.loop.realtime)
                for note in self.realtime.warnings:
                    self.record.event(0.0, "realtime", note)
                    if opts.on_warning is not None:
                        opts.on_warning(note)
            probe = ThreadUsageProbe() if self.mode == "wall" else None  # lockstep: no OS to blame
            gc.collect()
            gc.freeze()  # what exists now lives to the end: keep it out of the collector's tick-time scans
            loop = FixedRateLoop(
                self.clock,
                self.period,
                on_slow_tick=self._on_slow_tick,
                compute_timer=self._compute_time if self.mode == "lockstep" else None,
                usage=probe.now if probe is not None else None,
            )
            try:
                stats = loop.run(self._tick)
            except KeyboardInterrupt:
                stats = loop.stats
                self.reasons.append(Reason(
                    "interrupted", f"stopped by the operator (Ctrl-C or SIGTERM) at t = {self._tick_t:.2f} s",
                    aborts=True))
            except DaftcError as exc:
                stats = loop.stats
                self.reasons.append(Reason("error", f"t = {self._tick_t:.2f} s: {exc}", aborts=True))
            finally:
                if probe is not None:
                    probe.close()
            self.stats_for_bench = stats
            self.completed = not any(r.aborts for r in self.reasons)
        except BaseException as exc:
            error = exc
            raise
        finally:
            aborted = error is not None or any(r.aborts for r in self.reasons)
            if self.started:
                self._safe_stop(ESTOP_ERROR if aborted else ESTOP_EXIT)
            self.realtime.restore()
            self.bus.close()
            if self.unit_auth is not None:
                self.unit_auth.save()  # the host's counters across its restarts (a key file only)
            summary = self._summary(stats)
            figures: Callable[[], FiguresDone] | None = None
            if self.log is not None:
                self.log.write("/summary", len(self.formation_errors) * self.period, summary)
                writer = self._log_process
                if writer is not None and opts.figures_dir is not None and summary["loop"]["ticks"] > 0:
                    writer.request_figures(opts.figures_dir)
                    figures = writer.figures
                self.log.close()
            release([gw.transport for gw in self.links])
        return MissionResult(summary, opts.log_path, figures)

    def _compute_time(self) -> float:
        """The host's own time in lockstep: wall time minus waiting for the gateway's tick."""
        return time.perf_counter() - self._waited

    def _on_slow_tick(self, slow: SlowTick) -> None:
        self.record.event(slow.k * self.period, "slow_tick", slow.describe())

    def _safe_stop(self, reason: int) -> None:
        """E-STOP to every robot before the link closes (also attempted after a link loss)."""
        t = self.ticks_run * self.period
        sent = False
        for gw in self.links:
            if gw.transport.closed:
                continue
            self._estop_attempt(gw, t, reason)
            sent = sent or bool(gw.link.estop_attempts[-1]["ok"])
        if self.inprocess and sent:  # let the emulator deliver it
            assert isinstance(self.clock, SimClock)
            with contextlib.suppress(LinkError):
                self.clock.spend(2 * self.period)

    def outcome_reasons(self, stats: LoopStats | None = None) -> list[Reason]:
        """Every reason the mission is not ``completed`` (host.runtime.outcome)."""
        end = self.ticks_run * self.period
        self.record.end_gaps(end)
        return mission_reasons(self.reasons, stats, self.link, self.reach, self.records, self.cfg.loop,
                               end, self.started, self.ticks_run)

    def _summary(self, stats: LoopStats | None) -> dict[str, Any]:
        host_err, gw_err = self.serial_errors()
        watch = self.link
        session: dict[str, int] = {}
        for gw in self.links:
            for key, n in gw.session.counters.items():
                session[key] = session.get(key, 0) + n
        link: dict[str, Any] = {
            "serial_errors": host_err,
            "serial_errors_at_gateway": gw_err,
            "gateway_resets": sum(gw.gateway_resets_before + gw.session.gateway_resets for gw in self.links),
            "session": session,  # handshake retries, tick resends (host/link/session.py)
            "reconnects": self.reconnects,
            "reconnected_at_s": list(watch.reconnected_at),
            "on_link_loss": watch.policy,
            "losses": [loss.as_dict() for loss in watch.losses],
            "estop_attempts": list(watch.estop_attempts),
            "per_robot": {
                str(r): {"sent": s.sent, "acked": s.acked, "lost": s.lost, "retries": s.retries}
                for r, s in sorted(self.link_stats.items())
            },
        }
        if self.multi:  # each gateway: where, which robots, what became of its link
            link["gateways"] = [{
                "index": gw.index, "port": gw.port, "channel": gw.channel, "robots": list(gw.robots),
                "radio_ids": [gw.radio_of[r] for r in gw.robots], "up_at_end": gw.link.up,
                "reconnects": gw.reconnects, "losses": [loss.as_dict() for loss in gw.link.losses],
                "serial_errors": gw.serial_errors_before + int(gw.session.decoder.errors),
                "gateway_resets": gw.gateway_resets_before + gw.session.gateway_resets,
            } for gw in self.links]
        reasons = self.outcome_reasons(stats)
        outcome = decide(reasons)
        end = self.ticks_run * self.period
        reach = {r: ("unreachable" if not s.reachable else "reachable") for r, s in self.reach.robots.items()}
        intervals = {r: [list(iv) for iv in s.intervals] for r, s in self.reach.robots.items()}
        summary = self.record.summary(self.opts.scenario, outcome, self.mode, stats, link,
                                      reach, intervals, end)
        summary["reasons"] = [r.as_dict() for r in reasons]
        summary["security"] = security_summary(self.unit_auth, self.transport, int(
            self.session.counters.get("uplinks_refused", 0))) if not self.multi else team_security_summary(
            self.unit_auth, [(gw.transport, gw.radio_of, int(gw.session.counters.get("uplinks_refused", 0)))
                             for gw in self.links])
        summary["loop"]["realtime"] = self.realtime.summary()
        slow = stats.slow_ticks[:20] if stats is not None else []
        summary["loop"]["slow_ticks"] = [slow_tick_record(t) for t in slow]
        return summary


def run_mission(opts: MissionOptions) -> MissionResult:
    """Build and run a mission; see :class:`Mission`."""
    return Mission(opts).run()
