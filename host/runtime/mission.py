"""The mission: the lab configuration, a gateway link, the team controller and the 100 Hz loop.

Per tick k (mission time t_k = k · period, controller time t_k + period):

1. collect what the gateway sent (TELEMETRY, POSE, LINK_STATS, ERROR) and turn it into
   measurements (:mod:`host.runtime.odometry`);
2. run every robot's agent (:class:`host.team.controller.TeamController`);
3. send one COMMAND per robot (sequence number, enable flag, expiry) in one write;
4. log everything to the run log (:mod:`host.runtime.runlog`), handed once per tick to the
   child process that writes it (:mod:`host.runtime.runlog_process`).

Clocks: :mod:`host.runtime.clock_policy` (lockstep or wall, and how the gateway keeps in step).
Link loss and reconnect: :mod:`host.runtime.link_policy`.  The run log's records:
:mod:`host.runtime.mission_log` (received messages, measurements, config) and
:mod:`host.runtime.mission_record` (decisions, events, the summary).

Telemetry age: a TELEMETRY sample is taken when a COMMAND reaches the robot and names that
command (``last_command_seq``), so its age when the host reads it is at most the time since
the host sent that command.  ``telemetry_age_p99_ms`` is that bound: 20 ms on a clean link at
100 Hz (one tick to the robot, one ACK payload back), more when exchanges are retried or lost.

Safety: on any error, Ctrl-C, or the end of the mission, ESTOP goes to every robot
before the link is closed.  A lost link (USB unplugged) is reopened by URL every
``reconnect_interval_s`` (:mod:`host.runtime.link_policy`).
"""

from __future__ import annotations

import gc
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import protocol
from host.config import LabConfig
from host.control.motor_model import DUTY_STEPS
from host.link import LinkLostError, Transport, open_transport
from host.link.errors import LinkError
from host.link.session import GatewaySession
from host.runtime.clock import Clock, SimClock
from host.runtime.clock_policy import choose_clock
from host.runtime.input_gate import AppliedDuty, InputGate
from host.runtime.link_policy import Reconnector
from host.runtime.loop import FixedRateLoop, SlowTick
from host.runtime.mission_log import config_record, log_message, measurement_record, slow_tick_record
from host.runtime.mission_record import MissionRecord
from host.runtime.odometry import OdometryTracker
from host.runtime.realtime import RealtimeState, apply_realtime
from host.runtime.runlog import RunLog
from host.runtime.runlog_process import RunLogProcess
from host.runtime.thread_usage import ThreadUsageProbe
from host.team.controller import TeamController

ESTOP_OPERATOR, ESTOP_ERROR, ESTOP_EXIT = 0, 1, 2


@dataclass
class MissionResult:
    summary: dict[str, Any]
    log_path: Path | None


@dataclass
class MissionOptions:
    config: LabConfig
    port: str
    config_text: str = ""  # the YAML the config came from, kept in the log for `daftc replay`
    clock: str = "auto"  # auto | lockstep | wall
    duration_s: float | None = None
    log_path: Path | None = None
    scenario: str = ""
    metadata: dict[str, str] = field(default_factory=dict)
    on_progress: Callable[[float, str], None] | None = None
    on_warning: Callable[[str], None] | None = None  # e.g. an FTDI latency timer above 1 ms
    progress_every_s: float = 1.0
    stream_tick_timeout_s: float = 2.0
    reconnect_interval_s: float = 0.5


class Mission:
    def __init__(self, opts: MissionOptions) -> None:
        self.opts = opts
        cfg = opts.config
        self.cfg = cfg
        self.period = cfg.loop.period_s
        self.duration = opts.duration_s if opts.duration_s is not None else cfg.loop.duration_s
        self.robots = list(cfg.robots)
        self.transport: Transport = open_transport(opts.port, baudrate=cfg.gateway.baudrate)
        for note in getattr(self.transport, "warnings", ()):
            if opts.on_warning is not None:
                opts.on_warning(note)
        self.clock_policy = policy = choose_clock(opts.clock, opts.port, self.transport)
        self.mode = policy.mode
        self.clock: Clock = policy.clock
        self.inprocess = policy.inprocess
        self.stream_lockstep = policy.stream_lockstep
        self.session = GatewaySession(self.transport, self.clock, self.robots, cfg.radio_settings())
        if self.stream_lockstep:
            self.session.read_timeout = 0.05
        self.controller = TeamController(self.robots, cfg.controller)
        self.odometry = OdometryTracker(
            self.robots, cfg.odometry, cfg.controller.robot.r, cfg.controller.robot.L,
            clock_window=cfg.controller.estimator.fusion.clock_window,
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
        self.link_up = True
        self.reconnects = 0
        self.reconnector = Reconnector(
            opts.port, cfg.gateway.baudrate, self.robots, cfg.radio_settings(),
            cfg.gateway.handshake_timeout_s, opts.reconnect_interval_s,
        )
        self._next_progress = 0.0
        self.completed = False
        self._tick_t = 0.0  # mission time of the tick in progress
        self._waited = 0.0  # wall seconds spent waiting for a lockstep stream gateway's tick
        self._sent_at: dict[int, dict[int, float]] = {r: {} for r in self.robots}  # robot -> seq -> t sent
        self.applied = AppliedDuty(self.robots)  # which duty each robot applied, from TELEMETRY
        self.realtime = RealtimeState()  # what loop.realtime got from the OS (wall clock only)

    # -- helpers -----------------------------------------------------------------------------

    def _collect(self, t_ctrl: float, t: float) -> None:
        if not self.link_up:
            return
        msgs = self.session.poll()
        if self.stream_lockstep and t > 0:
            waited = time.perf_counter()
            deadline = time.monotonic() + self.opts.stream_tick_timeout_s
            while not any(isinstance(m, protocol.LinkStats) for m in msgs):
                if time.monotonic() > deadline:
                    raise LinkLostError(
                        f"{self.transport.url}: the lockstep gateway did not finish its tick "
                        f"within {self.opts.stream_tick_timeout_s:g} s"
                    )
                msgs += self.session.decoder.feed(self.transport.read(0.05))
            self._waited += time.perf_counter() - waited
        log = self.log
        for m in msgs:
            if log is not None:
                log_message(log, t, m)
            if isinstance(m, protocol.Telemetry):
                if m.robot in self.records:
                    self.records[m.robot].telemetry_received += 1
                    self.gate.saw_telemetry(m.robot, m.last_command_seq, m.status)
                sent = self._sent_at.get(m.robot, {}).get(m.last_command_seq)
                # the send time on the controller's scale (mission time + period) bounds the sample time
                duty = self.applied.on_telemetry(m.robot, m.last_command_seq, m.status)
                self.odometry.on_telemetry(m, t_ctrl, None if sent is None else sent + self.period, duty)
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

    def _commands(self, wheel_cmds: dict[int, Any]) -> list[protocol.Message]:
        out: list[protocol.Message] = []
        expiry = self.cfg.loop.command_expiry_ms
        t = self._tick_t
        for r in self.robots:
            c = wheel_cmds[r]
            self.seq[r] = (self.seq[r] + 1) & 0xFFFF
            sent = self._sent_at[r]
            sent[self.seq[r]] = t
            sent.pop((self.seq[r] - 256) & 0xFFFF, None)
            self.applied.sent(r, self.seq[r], (c.duty_right / DUTY_STEPS, c.duty_left / DUTY_STEPS)
                              if c.enable else (0.0, 0.0))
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

    def _reconnect(self, t: float) -> None:
        if not self.reconnector.due(self.clock.now()):
            return
        try:
            self.transport, self.session = self.reconnector.reopen(
                self.transport, self.clock, self.clock_policy.attach
            )
        except LinkError as exc:
            self.record.event(t, "reconnect_failed", str(exc))
            return
        self.link_up = True
        self.reconnects += 1
        self.record.event(t, "reconnected", f"{self.opts.port}: link restored, gateway re-configured")

    def _progress(self, t: float) -> None:
        cb = self.opts.on_progress
        if cb is None or t < self._next_progress:
            return
        self._next_progress = t + self.opts.progress_every_s
        parts = []
        for r in self.robots:
            rec = self.records[r]
            d = self.controller.diagnostics.get(r)
            pf = d.diagnosis.p_fault if d else 0.0
            ls = self.link_stats.get(r)
            q = f"{100 * ls.acked / ls.sent:.0f}%" if ls and ls.sent else "--"
            state = "EXCL" if rec.excluded else rec.severity
            z = f"{rec.zeta_hat:.2f}" if rec.zeta_hat is not None else "-"
            parts.append(f"R{r} link {q} P(f) {pf:.2f} zeta {z} {state}")
        cb(t, f"{t:6.1f}/{self.duration:g} s | " + " | ".join(parts))

    # -- the loop ----------------------------------------------------------------------------

    def _tick(self, k: int, t_sched: float) -> bool:
        t = k * self.period
        self._tick_t = t
        t_ctrl = self.controller.t + self.period
        if not self.link_up:
            self._reconnect(t)
        try:
            self._collect(t_ctrl, t)
        except LinkLostError as exc:
            self.link_up = False
            self.record.event(t, "link_lost", str(exc))
        meas = self.gate.apply(self.odometry.take(), self.seq, self.controller)
        if self.log is not None:
            self.log.write("/measurement", t, measurement_record(k, meas, self.gate.restarted_now))
        wheel_cmds = self.controller.tick(meas, self.period)
        if self.log is not None and (consistency := self.controller.consistency()):
            self.log.write("/consistency", t, {"k": k, "robots": consistency})  # NIS, innovations, R
        cmds = self._commands(wheel_cmds)
        if self.link_up:
            try:
                self.session.send(cmds)
            except LinkLostError as exc:
                self.link_up = False
                self.record.event(t, "link_lost", str(exc))
        self.record.tick(k, t, cmds)
        if self.log is not None:
            self.log.write("/tick", t, {"k": k, "link_up": self.link_up})
            self.log.sync()
        self._progress(t)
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
        stats = None
        error: BaseException | None = None
        try:
            self.session.handshake(timeout_s=self.cfg.gateway.handshake_timeout_s)
            if opts.log_path is not None:
                # written by a child process: chunk compression and disk writes stay out of the ticks
                self.log = RunLogProcess(opts.log_path, self.cfg.log.flush_every_s, metadata=meta)
                self.record.log = self.log
                self.log.write("/config", 0.0, config_record(opts.config_text, self.duration, self.cfg))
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
            finally:
                if probe is not None:
                    probe.close()
            self.stats_for_bench = stats
            self.completed = True
        except BaseException as exc:
            error = exc
            raise
        finally:
            self._safe_stop(ESTOP_EXIT if error is None else ESTOP_ERROR)
            self.realtime.restore()
            summary = self._summary(stats)
            if self.log is not None:
                self.log.write("/summary", len(self.formation_errors) * self.period, summary)
                self.log.close()
            self.transport.close()
        return MissionResult(summary, opts.log_path)

    def _compute_time(self) -> float:
        """The host's own time in lockstep: wall time minus waiting for the gateway's tick."""
        return time.perf_counter() - self._waited

    def _on_slow_tick(self, slow: SlowTick) -> None:
        self.record.event(slow.k * self.period, "slow_tick", slow.describe())

    def _safe_stop(self, reason: int) -> None:
        if not self.link_up or self.transport.closed:
            return
        try:
            self.session.estop(reason)
            if self.inprocess:  # let the emulator deliver it
                assert isinstance(self.clock, SimClock)
                self.clock.spend(2 * self.period)
        except LinkError:
            pass

    def _summary(self, stats: Any) -> dict[str, Any]:
        link = {
            "serial_errors": int(self.session.decoder.errors),
            "gateway_resets": self.session.gateway_resets,
            "reconnects": self.reconnects,
            "per_robot": {
                str(r): {"sent": s.sent, "acked": s.acked, "lost": s.lost, "retries": s.retries}
                for r, s in sorted(self.link_stats.items())
            },
        }
        summary = self.record.summary(self.opts.scenario, self.completed, self.mode, stats, link)
        summary["loop"]["realtime"] = self.realtime.summary()
        slow = stats.slow_ticks[:20] if stats is not None else []
        summary["loop"]["slow_ticks"] = [slow_tick_record(t) for t in slow]
        return summary


def run_mission(opts: MissionOptions) -> MissionResult:
    """Build and run a mission; see :class:`Mission`."""
    return Mission(opts).run()
