"""What a mission records: per-robot decisions and events, the formation error, the summary.

:class:`MissionRecord` watches the controller's diagnostics after every tick, turns changes
into events (fault detected, isolated, severity, exclusion), writes the per-tick records of
the run log (``/estimate``, ``/command``, ``/team``), and builds ``summary.json``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

import protocol
from host.estimation.severity import Severity
from host.runtime.runlog import RunLog
from host.team.controller import TeamController

WHEELS = {0: None, 1: "right", 2: "left"}


@dataclass
class RobotRecord:
    """What the summary says of one robot."""

    id: int
    fault_detected_at_s: float | None = None
    isolated: str | None = None
    zeta_hat: float | None = None
    severity: str = "healthy"
    excluded: bool = False
    excluded_at_s: float | None = None
    telemetry_received: int = 0
    measurement_gaps: int = 0


def _severity_name(sev: Severity) -> str:
    return str(getattr(sev, "name", sev)).lower()


class MissionRecord:
    """The mission's memory of what happened, and the log's per-tick records."""

    def __init__(self, robots: list[int], controller: TeamController, period: float) -> None:
        self.robots = robots
        self.controller = controller
        self.period = period
        self.records = {r: RobotRecord(r) for r in robots}
        self.events: list[dict[str, Any]] = []
        self.formation_errors: list[float] = []
        self.telemetry_ages: list[float] = []
        self.log: RunLog | None = None

    def event(self, t: float, kind: str, text: str, robot: int | None = None) -> None:
        ev = {"t": t, "kind": kind, "robot": robot, "text": text}
        self.events.append(ev)
        if self.log is not None:
            self.log.write("/event", t, ev)

    def tick(self, k: int, t: float, cmds: list[protocol.Message]) -> None:
        """Record tick k (at mission time t) after the controller ran and ``cmds`` went out."""
        ctl = self.controller
        log = self.log
        refs: dict[int, np.ndarray] = {}
        poses: dict[int, np.ndarray] = {}
        members: tuple[int, ...] = ()
        for r in self.robots:
            d = ctl.diagnostics[r]
            diag, status = d.diagnosis, d.status
            rec = self.records[r]
            if diag.detected and rec.fault_detected_at_s is None:
                rec.fault_detected_at_s = t
                self.event(t, "detected", f"robot {r}: fault detected (P(fault) = {diag.p_fault:.3f})", r)
            wheel = WHEELS.get(int(diag.isolated))
            if wheel is not None and rec.isolated != wheel:
                rec.isolated = wheel
                self.event(t, "isolated", f"robot {r}: {wheel} motor, zeta = {diag.zeta:.3f}", r)
            if wheel is not None and not rec.excluded:  # frozen at exclusion: the motors are off then
                rec.zeta_hat = float(diag.zeta)
            sev = _severity_name(diag.severity)
            if sev != rec.severity and sev in ("healthy", "partial", "severe"):
                self.event(t, "severity", f"robot {r}: {rec.severity} -> {sev}", r)
                rec.severity = sev
            rec.measurement_gaps = int(diag.gap_count)
            if status is not None:
                if status.excluded and not rec.excluded:
                    rec.excluded = True
                    rec.excluded_at_s = t
                    self.event(t, "excluded", f"robot {r}: excluded from the team, motors off", r)
                if not status.excluded:
                    members = status.members
                if status.reference is not None:
                    refs[r] = np.array([status.reference.x, status.reference.y])
            poses[r] = np.asarray(diag.pose[:2], dtype=float)
            if log is not None:
                log.write(
                    "/estimate",
                    t,
                    {
                        "robot": r,
                        "k": k,
                        "measured": bool(diag.measured),
                        "p": [float(v) for v in diag.probabilities],
                        "p_fault": float(diag.p_fault),
                        "detected": bool(diag.detected),
                        "isolated": wheel,
                        "theta_hat": [float(v) for v in diag.theta_hat],
                        "zeta": float(diag.zeta),
                        "severity": sev,
                        "pose": [float(v) for v in diag.pose],
                        "eta_in": list(d.eta_in),
                        "excluded": bool(status.excluded) if status else False,
                        "members": list(status.members) if status else [],
                        "reference": [float(status.reference.x), float(status.reference.y)]
                        if status and status.reference is not None
                        else None,
                        "wheel_reference": list(status.wheel_reference) if status else None,
                        "zeta_team": float(status.zeta_team) if status else 0.0,
                        "path_s": float(status.path_s) if status else 0.0,
                    },
                )
        # formation error: max over member pairs of |(p_i - p_j) - (r_i - r_j)|
        ids = [r for r in members if r in refs and r in poses]
        err = 0.0
        for a in range(len(ids)):
            for b in range(a + 1, len(ids)):
                i, j = ids[a], ids[b]
                err = max(err, float(np.linalg.norm((poses[i] - poses[j]) - (refs[i] - refs[j]))))
        self.formation_errors.append(err)
        if log is not None:
            for c in cmds:
                assert isinstance(c, protocol.Command)
                log.write(
                    "/command",
                    t,
                    {
                        "robot": c.robot,
                        "seq": c.seq,
                        "duty_right": c.duty_right,
                        "duty_left": c.duty_left,
                        "flags": c.flags,
                    },
                )
            log.write("/team", t, {"k": k, "members": list(members), "formation_error": err})

    def summary(
        self, scenario: str, completed: bool, mode: str, stats: Any, link: dict[str, Any]
    ) -> dict[str, Any]:
        """summary.json: the keys the issue fixes, plus ``link`` and ``events``."""
        fe = np.asarray(self.formation_errors[round(1.0 / self.period) :] or [0.0])
        loop = (
            stats.summary()
            if stats is not None
            else {"ticks": 0, "overruns": 0, "tick_compute_p50_ms": 0.0, "tick_compute_p99_ms": 0.0}
        )
        ages = np.asarray(self.telemetry_ages or [0.0])
        return {
            "scenario": scenario,
            "completed": bool(completed and any(not r.excluded for r in self.records.values())),
            "robots": [
                {
                    "id": r.id,
                    "fault_detected_at_s": r.fault_detected_at_s,
                    "isolated": r.isolated,
                    "zeta_hat": r.zeta_hat,
                    "severity": r.severity,
                    "excluded": r.excluded,
                    "excluded_at_s": r.excluded_at_s,
                    "telemetry_received": r.telemetry_received,
                    "measurement_gaps": r.measurement_gaps,
                }
                for r in self.records.values()
            ],
            "team": {
                "formation_error_rms_m": float(math.sqrt(float(np.mean(fe**2)))),
                "formation_error_max_m": float(np.max(fe)),
            },
            "loop": {
                "ticks": int(loop["ticks"]),
                "overruns": int(loop["overruns"]),
                "tick_compute_p50_ms": float(loop["tick_compute_p50_ms"]),
                "tick_compute_p99_ms": float(loop["tick_compute_p99_ms"]),
                "telemetry_age_p99_ms": float(np.percentile(ages, 99) * 1e3),
                "clock": mode,
                "skipped_slots": int(loop.get("skipped_slots", 0)),
            },
            "link": link,
            "events": len(self.events),
        }
