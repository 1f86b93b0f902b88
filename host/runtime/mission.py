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
from host.gateways import refuse_gateways
from host.link import LinkLostError, Transport, open_transport
from host.link.errors import LinkError
from host.link.secure import security_record, security_summary, session_hooks, unit_auth_for
from host.link.session import GatewaySession
from host.runtime.clock import Clock, SimClock
from host.runtime.clock_policy import choose_clock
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
from host.runtime.runlog_process import FiguresDone, RunLogProcess
from host.runtime.thread_usage import ThreadUsageProbe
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


class Mission:
    def __init__(self, opts: MissionOptions) -> None:
        self.opts = opts
        cfg = opts.config
        self.cfg = cfg
        self.period = cfg.loop.period_s
        self.duration = opts.duration_s if opts.duration_s is not None else cfg.loop.duration_s
        refuse_gateways(cfg.gateways, "the mission runtime")  # host/gateways.py: not driven yet
        self.robots = list(cfg.robots)
        self.bus = make_bus(cfg.team_bus, self.robots)  # the agents' bus (the lab file's team_bus:)
        self.transport: Transport = open_transport(opts.port, baudrate=cfg.gateway.baudrate)
        for note in getattr(self.transport, "warnings", ()):
            if opts.on_warning is not None:
                opts.on_warning(note)
        self.clock_policy = policy = choose_clock(opts.clock, opts.port, self.transport)
        self.mode = policy.mode
        self.clock: Clock = policy.clock
        self.inprocess = policy.inprocess
        self.stream_lockstep = policy.stream_lockstep
        self.unit_auth = unit_auth_for(opts.key_file, self.robots, self.transport)
        self.session = GatewaySession(self.transport, self.clock, self.robots, cfg.radio_settings(),
                                      **session_hooks(self.unit_auth))
        if self.stream_lockstep:
            self.session.read_timeout = 0.05
        cal = opts.calibration
        self.controller = TeamController(self.robots, cfg.controller, bus=self.bus,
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
        self.link = LinkWatch(cfg.gateway.silence_ticks, cfg.gateway.on_link_loss)
        self.reach = Reachability(
            self.robots, cfg.loop.unreachable_after_ticks, cfg.loop.reachable_after_ticks
        )
        self.reconnects = 0
        self.reconnector = Reconnector(
            opts.port, cfg.gateway.baudrate, self.robots, cfg.radio_settings(),
            cfg.gateway.handshake_timeout_s, opts.reconnect_interval_s,
            read_timeout=0.05 if self.stream_lockstep else 0.0,
            session_hooks=session_hooks(self.unit_auth),
        )
        self._next_progress = 0.0
        self.completed = False  # every tick of the mission ran
        self.started = False  # the handshake succeeded: from here on a summary is always written
        self.reasons: list[Reason] = []  # why the mission ended early (aborted), if it did
        self.ticks_run = 0
        self._wrong_key: set[int] = set()  # robots named by _check_auth
        self._tick_t = 0.0  # mission time of the tick in progress
        self._waited = 0.0  # wall seconds spent waiting for a lockstep stream gateway's tick
        self._sent_at: dict[int, dict[int, float]] = {r: {} for r in self.robots}  # robot -> seq -> t sent
        self._last_sent_t: float | None = None  # mission time of the last COMMAND write that went out
        self._heard: set[int] = set()  # robots whose TELEMETRY arrived this tick
        self._first_status: dict[int, int] = {}  # robot -> the status of its first TELEMETRY
        self._rearm_fresh: set[int] = set()  # resume: members measured since the reconnect
        self._rearm_ticks = 0
        self._rebase: float | None = None  # path parameter the team was re-based to this tick
        self._held = False  # the team controller is held (resume policy, link lost or re-arming)
        self._serial_errors_before = 0  # decoder errors of the sessions before a reconnect
        self._gateway_resets_before = 0
        # which duty each robot applied, from TELEMETRY (its commands expire after command_expiry_ms)
        self.applied = AppliedDuty(self.robots, cfg.loop.command_expiry_ms * 1e-3)
        self.realtime = RealtimeState()  # what loop.realtime got from the OS (wall clock only)

    @property
    def link_up(self) -> bool:
        return self.link.up

    # -- helpers -----------------------------------------------------------------------------

    def _collect(self, t_ctrl: float, t: float) -> None:
        if not self.link_up:
            return
        if self.stream_lockstep:  # the last tick's messages; resends its COMMANDs if the line lost some
            waited = time.perf_counter()
            msgs = self.session.wait_tick(self.opts.stream_tick_timeout_s)
            self._waited += time.perf_counter() - waited
        else:
            msgs = self.session.poll()
        log = self.log
        for m in msgs:
            if log is not None:
                log_message(log, t, m)
            if isinstance(m, protocol.Telemetry):
                if m.robot in self.records:
                    self.records[m.robot].telemetry_received += 1
                    self._heard.add(m.robot)
                    self._check_latch(m, t)
                    self.gate.saw_telemetry(m.robot, m.last_command_seq, m.status)
                sent = self._sent_at.get(m.robot, {}).get(m.last_command_seq)
                # the send time on the controller's scale (mission time + period) bounds the sample time
                report = self.applied.on_telemetry(m.robot, m.last_command_seq, m.status, m.seq)
                duty, span = (None, None) if report is None else report
                self.odometry.on_telemetry(m, t_ctrl, None if sent is None else sent + self.period, duty,
                                           None if span is None else (span[0] + self.period,
                                                                      span[1] + self.period))
                if sent is not None:  # sampled when that command arrived: its age is an upper bound
                    self.telemetry_ages.append(t - sent)
            elif isinstance(m, protocol.Pose):
                self.odometry.on_pose(m, t_ctrl)
            elif isinstance(m, protocol.LinkStats):
                self.link_stats[m.robot] = m
            elif isinstance(m, protocol.Error) and m.code != protocol.ErrorCode.OK:
                self.record.event(
                    t,
                    "nack",
                    f"gateway: {protocol.ErrorCode(m.code).name.lower()} for message "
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
        for r in self.robots:
            c = wheel_cmds[r]
            # authenticated: the seq IS the unit's ctr_lo (the robot reports it back as
            # last_command_seq), so it is the counter the sealer uses next
            if self.unit_auth is not None and self.session.schedule == "v2":
                self.seq[r] = self.unit_auth.next_seq(r)
            else:
                self.seq[r] = (self.seq[r] + 1) & 0xFFFF
            sent = self._sent_at[r]
            sent[self.seq[r]] = t
            sent.pop((self.seq[r] - 256) & 0xFFFF, None)
            self.applied.sent(r, self.seq[r], (c.duty_right / DUTY_STEPS, c.duty_left / DUTY_STEPS)
                              if c.enable else (0.0, 0.0), t)
            flags = protocol.CommandFlags.ENABLE if c.enable else 0
            out.append(
                protocol.Command(
                    robot=r,
                    seq=self.seq[r],
                    duty_left=int(c.duty_left) if c.enable else 0,
                    duty_right=int(c.duty_right) if c.enable else 0,
                    flags=int(flags),
                    expiry_ms=expiry,
                )
            )
        return out

    # -- the link ----------------------------------------------------------------------------

    def _link_lost(self, t: float, reason: str) -> None:
        """LINK LOST: E-STOP attempted, the team held (resume) or the mission ended (abort)."""
        expiry = self.cfg.loop.command_expiry_ms * 1e-3
        stopped_by = (t if self._last_sent_t is None else self._last_sent_t) + expiry
        self.link.lost(t, reason, stopped_by)
        self.record.event(t, "link_lost", f"LINK LOST: {reason}; every robot's failsafe has stopped it "
                                          f"by t = {stopped_by:.2f} s (command expiry)")
        self._estop_attempt(t, ESTOP_ERROR)
        if self.link.policy == "abort":
            self.reasons.append(Reason(
                "link_lost", f"gateway link lost at t = {t:.2f} s ({reason}); on_link_loss: abort",
                aborts=True,
            ))
        else:
            self.controller.set_hold(True)
            self._held = True
        self._next_progress = 0.0  # show it now

    def _estop_attempt(self, t: float, reason: int) -> None:
        ok, detail = True, "sent"
        if self.transport.closed:
            ok, detail = False, "the port is closed"
        else:
            try:
                self.session.estop(reason)
            except LinkError as exc:
                ok, detail = False, str(exc)
        self.link.estop_attempts.append({"t": t, "ok": ok, "detail": detail})
        self.record.event(t, "estop", f"E-STOP {'sent' if ok else 'failed: ' + detail}")

    def _reconnect(self, t: float) -> None:
        began = self.clock.now()
        if not self.reconnector.due(began):
            return
        old = self.session
        try:
            self.transport, self.session = self.reconnector.reopen(
                self.transport, self.clock, self.clock_policy.attach
            )
        except LinkError as exc:
            self.record.event(t, "reconnect_failed", str(exc))
            return
        t = round(t + self.clock.now() - began, 6)  # the handshake took time: its deadlines are skipped
        self._serial_errors_before += int(old.decoder.errors)
        self._gateway_resets_before += old.gateway_resets
        self.link.restored(t)
        self.reach.restart()
        self._rearm_fresh.clear()
        self._rearm_ticks = 0
        self.reconnects += 1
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
        self.link.rearming = False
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
        host = self._serial_errors_before + int(self.session.decoder.errors)
        gw = max((s.serial_crc_errors + s.serial_framing_errors for s in self.link_stats.values()), default=0)
        return host, gw

    def _progress(self, t: float) -> None:
        cb = self.opts.on_progress
        if cb is None or t < self._next_progress:
            return
        self._next_progress = t + self.opts.progress_every_s
        cb(t, status_text(t, self.duration, self.link, self.reconnects, self.serial_errors(), self.records,
                          self.controller.diagnostics, self.link_stats, set(self.reach.unreachable())))

    # -- the loop ----------------------------------------------------------------------------

    def _tick(self, k: int, t_sched: float) -> bool:
        t = k * self.period
        self._tick_t = t
        t_ctrl = self.controller.t + self.period
        if not self.link_up and self.link.policy == "resume":
            self._reconnect(t)
        self._heard.clear()
        self._rebase = None
        if self.link_up:
            frames = self.session.decoder.counters["frames"]
            try:
                self._collect(t_ctrl, t)
            except LinkLostError as exc:
                self._link_lost(t, str(exc))
            else:
                if self.link.silent_too_long(t, self.session.decoder.counters["frames"] - frames):
                    ms = self.link.silent * self.period * 1e3
                    self._link_lost(t, f"{self.transport.url}: the gateway sent nothing for "
                                       f"{self.link.silent} ticks ({ms:.0f} ms)")
        if self.link_up:
            self._update_reachability(t)
            if self.link.rearming:
                self._resume_if_ready(t)
        meas = self.gate.apply(self.odometry.take(), self.seq, self.controller)
        if self.link.rearming:
            self._rearm_fresh.update(r for r, m in meas.items() if m is not None)
        self.record.measured(t, meas, set(self.reach.unreachable()), not self.link_up or self.link.rearming)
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
        if self.link_up:
            try:
                self.session.send(cmds)
                self._last_sent_t = t
            except LinkLostError as exc:
                self._link_lost(t, str(exc))
        self.record.tick(k, t, cmds)
        if self.log is not None:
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
            "port": opts.port,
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
            self.started = True
            cal = opts.calibration
            if cal is not None and ready.build_id != cal.build_id and opts.on_warning is not None:
                opts.on_warning(calibration_build_warning(cal, ready.build_id))
            if opts.log_path is not None:
                opts.log_path.parent.mkdir(parents=True, exist_ok=True)
                # written by a child process: chunk compression and disk writes stay out of the ticks
                self.log = self._log_process = RunLogProcess(
                    opts.log_path, self.cfg.log.flush_every_s, metadata=meta,
                    figures=opts.figures_dir is not None,
                )
                self.record.log = self.log
                self.log.write("/config", 0.0, config_record(
                    opts.config_text, self.duration, self.cfg,
                    None if opts.calibration is None else calibration_dict(opts.calibration)))
                truth = ground_truth(self.transport)  # the emulator's fault schedule, for the figures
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
            self.transport.close()
        return MissionResult(summary, opts.log_path, figures)

    def _compute_time(self) -> float:
        """The host's own time in lockstep: wall time minus waiting for the gateway's tick."""
        return time.perf_counter() - self._waited

    def _on_slow_tick(self, slow: SlowTick) -> None:
        self.record.event(slow.k * self.period, "slow_tick", slow.describe())

    def _safe_stop(self, reason: int) -> None:
        """E-STOP to every robot before the link closes (also attempted after a link loss)."""
        if self.transport.closed:
            return
        t = self.ticks_run * self.period
        self._estop_attempt(t, reason)
        if self.inprocess and self.link.estop_attempts[-1]["ok"]:  # let the emulator deliver it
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
        link = {
            "serial_errors": host_err,
            "serial_errors_at_gateway": gw_err,
            "gateway_resets": self._gateway_resets_before + self.session.gateway_resets,
            "session": dict(self.session.counters),  # handshake retries, tick resends (host/link/session.py)
            "reconnects": self.reconnects,
            "reconnected_at_s": list(self.link.reconnected_at),
            "on_link_loss": self.link.policy,
            "losses": [loss.as_dict() for loss in self.link.losses],
            "estop_attempts": list(self.link.estop_attempts),
            "per_robot": {
                str(r): {"sent": s.sent, "acked": s.acked, "lost": s.lost, "retries": s.retries}
                for r, s in sorted(self.link_stats.items())
            },
        }
        reasons = self.outcome_reasons(stats)
        outcome = decide(reasons)
        end = self.ticks_run * self.period
        reach = {r: ("unreachable" if not s.reachable else "reachable") for r, s in self.reach.robots.items()}
        intervals = {r: [list(iv) for iv in s.intervals] for r, s in self.reach.robots.items()}
        summary = self.record.summary(self.opts.scenario, outcome, self.mode, stats, link,
                                      reach, intervals, end)
        summary["reasons"] = [r.as_dict() for r in reasons]
        summary["security"] = security_summary(self.unit_auth, self.transport,
                                               int(self.session.counters.get("uplinks_refused", 0)))
        summary["loop"]["realtime"] = self.realtime.summary()
        slow = stats.slow_ticks[:20] if stats is not None else []
        summary["loop"]["slow_ticks"] = [slow_tick_record(t) for t in slow]
        return summary


def run_mission(opts: MissionOptions) -> MissionResult:
    """Build and run a mission; see :class:`Mission`."""
    return Mission(opts).run()
