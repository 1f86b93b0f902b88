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
# summary.json's formation error leaves out the first second (the team settles into formation);
# its key formation_error_from_s says so, formation_link.png shades it
SETTLING_S = 1.0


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
    at_start: str = "silent"  # the latch bits of its first TELEMETRY ("ok": none; "silent": none came)
    rearmed: bool = False  # latched by an earlier session and re-armed at the start
    estop_latched_ticks: int = 0  # TELEMETRY saying E-STOP latched, after the start
    gap_run: int = 0  # ticks in a row without a usable measurement while a member
    max_gap_ticks: int = 0  # the longest such run ...
    max_gap_end_s: float = 0.0  # ... and when it ended (or the mission did)


_SEVERITY_NAMES: dict[tuple[type, Any], str] = {}
#: an /estimate record's team keys for a robot without a team status (its members: a new [] each)
_NO_STATUS = {"excluded": False, "members": None, "reference": None, "wheel_reference": None,
              "zeta_team": 0.0, "path_s": 0.0}


def _severity_name(sev: Severity) -> str:
    """The severity's name in lower case (a Severity member, or what else the diagnosis holds)."""
    key = (type(sev), sev)  # by type too: Severity.HEALTHY == 0, but a plain 0 is named "0"
    try:
        return _SEVERITY_NAMES[key]
    except KeyError:
        name = _SEVERITY_NAMES[key] = str(getattr(sev, "name", sev)).lower()
        return name
    except TypeError:  # not hashable
        return str(getattr(sev, "name", sev)).lower()


def _floats(values: Any) -> list[float]:
    """``[float(v) for v in values]``; a 1-D float64 array by ``tolist`` (the same floats, faster)."""
    if isinstance(values, np.ndarray) and values.dtype == np.float64 and values.ndim == 1:
        return values.tolist()  # type: ignore[no-any-return]
    return [float(v) for v in values]


def formation_error_reference(members: list[int], poses: dict[int, Any], refs: dict[int, Any]) -> float:
    """max over member pairs of |(p_i - p_j) - (r_i - r_j)| (0.0 for fewer than two), with numpy's
    norm of 2-vectors: the plain version of :func:`formation_error`."""
    ids = [r for r in members if r in refs and r in poses]
    p = {r: np.asarray(poses[r][:2], dtype=float) for r in ids}
    q = {r: np.asarray(refs[r][:2], dtype=float) for r in ids}
    err = 0.0
    for a in range(len(ids)):
        for b in range(a + 1, len(ids)):
            i, j = ids[a], ids[b]
            err = max(err, float(np.linalg.norm((p[i] - p[j]) - (q[i] - q[j]))))
    return err


def formation_error(members: tuple[int, ...] | list[int], poses: dict[int, tuple[float, float]],
                    refs: dict[int, tuple[float, float]]) -> float:
    """:func:`formation_error_reference` on (x, y) float pairs, the same floats: the differences as
    Python floats (the same IEEE operations numpy does elementwise) and the norm of each 2-vector as
    ``sqrt(dx * dx + dy * dy)``, which is what numpy's ``norm`` (``sqrt(x.dot(x))``) computes for two
    elements (each product rounded, then their sum: no fused multiply-add), the square root correctly
    rounded either way.  tests/runtime/test_formation_error.py checks it bit for bit against the
    numpy reference (on a BLAS whose 2-element dot fused the multiply-add, that test would tell)."""
    ids = [r for r in members if r in refs and r in poses]
    err = 0.0
    sqrt = math.sqrt
    for a in range(len(ids)):
        (pix, piy), (rix, riy) = poses[ids[a]], refs[ids[a]]
        for b in range(a + 1, len(ids)):
            (pjx, pjy), (rjx, rjy) = poses[ids[b]], refs[ids[b]]
            dx = (pix - pjx) - (rix - rjx)
            dy = (piy - pjy) - (riy - rjy)
            d = sqrt(dx * dx + dy * dy)
            if d > err:
                err = d
    return err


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

    def measured(self, t: float, meas: dict[int, Any], unreachable: set[int], hold: bool) -> None:
        """The estimator's input at tick t: runs of missing measurements of the members (neither
        excluded nor unreachable) while the link is up and the team not held.  A run counts when
        it ends with a measurement or with the mission (:meth:`end_gaps`); one that ends with the
        robot unreachable is told as that instead."""
        if hold:
            return
        for r, rec in self.records.items():
            if rec.excluded or r in unreachable:
                rec.gap_run = 0
            elif meas.get(r) is None:
                rec.gap_run += 1
            else:
                self._end_gap(rec, t)

    def _end_gap(self, rec: RobotRecord, t: float) -> None:
        if rec.gap_run > rec.max_gap_ticks:
            rec.max_gap_ticks, rec.max_gap_end_s = rec.gap_run, t
        rec.gap_run = 0

    def end_gaps(self, t: float) -> None:
        """The mission ended at ``t``: count the runs still open."""
        for rec in self.records.values():
            self._end_gap(rec, t)

    def tick(self, k: int, t: float, cmds: list[protocol.Message]) -> None:
        """Record tick k (at mission time t) after the controller ran and ``cmds`` went out."""
        ctl = self.controller
        log = self.log
        diagnostics, records = ctl.diagnostics, self.records
        refs: dict[int, tuple[float, float]] = {}
        poses: dict[int, tuple[float, float]] = {}
        members: tuple[int, ...] = ()
        for r in self.robots:
            d = diagnostics[r]
            diag, status = d.diagnosis, d.status
            rec = records[r]
            detected = diag.detected
            if detected and rec.fault_detected_at_s is None:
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
            ref_xy: list[float] | None = None
            if status is not None:
                if status.excluded and not rec.excluded:
                    rec.excluded = True
                    rec.excluded_at_s = t
                    self.event(t, "excluded", f"robot {r}: excluded from the team, motors off", r)
                if not status.excluded:
                    members = status.members
                reference = status.reference
                if reference is not None:
                    ref_xy = [float(reference.x), float(reference.y)]
                    refs[r] = (ref_xy[0], ref_xy[1])
            pose = diag.pose
            poses[r] = (float(pose[0]), float(pose[1]))
            if log is not None:
                est = {
                    "robot": r,
                    "k": k,
                    "measured": bool(diag.measured),
                    "p": _floats(diag.probabilities),
                    "p_fault": float(diag.p_fault),
                    "detected": bool(detected),
                    "isolated": wheel,
                    "theta_hat": _floats(diag.theta_hat),
                    "zeta": float(diag.zeta),
                    "severity": sev,
                    "pose": _floats(pose),
                    "eta_in": list(d.eta_in),
                }
                if status is not None:
                    est["excluded"] = bool(status.excluded)
                    est["members"] = list(status.members)
                    est["reference"] = ref_xy
                    est["wheel_reference"] = list(status.wheel_reference)
                    est["zeta_team"] = float(status.zeta_team)
                    est["path_s"] = float(status.path_s)
                else:
                    est.update(_NO_STATUS)
                    est["members"] = []
                log.write("/estimate", t, est)
        # formation error: max over member pairs of |(p_i - p_j) - (r_i - r_j)|
        err = formation_error(members, poses, refs)
        self.formation_errors.append(err)
        if log is not None:
            write = log.write
            for c in cmds:
                assert isinstance(c, protocol.Command)
                write("/command", t, {"robot": c.robot, "seq": c.seq, "duty_right": c.duty_right,
                                      "duty_left": c.duty_left, "flags": c.flags})
            write("/team", t, {"k": k, "members": list(members), "formation_error": err})

    def summary(
        self,
        scenario: str,
        outcome: str,
        mode: str,
        stats: Any,
        link: dict[str, Any],
        reachability: dict[int, str],
        unreachable_intervals: dict[int, list[list[float | None]]],
        end_s: float,
    ) -> dict[str, Any]:
        """summary.json: outcome (host.runtime.outcome), robots, team, loop, link, events; the
        caller adds ``reasons``.  ``completed`` is ``outcome == "completed"``."""
        fe = np.asarray(self.formation_errors[round(SETTLING_S / self.period) :] or [0.0])
        loop = (
            stats.summary()
            if stats is not None
            else {"ticks": 0, "overruns": 0, "tick_compute_p50_ms": 0.0, "tick_compute_p99_ms": 0.0}
        )
        ages = np.asarray(self.telemetry_ages or [0.0])
        return {
            "scenario": scenario,
            "outcome": outcome,
            "completed": outcome == "completed",
            "duration_run_s": end_s,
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
                    "max_gap_ticks": r.max_gap_ticks,
                    "reachability": reachability.get(r.id, "reachable"),
                    "unreachable_intervals": unreachable_intervals.get(r.id, []),
                    "at_start": r.at_start,
                    "rearmed": r.rearmed,
                }
                for r in self.records.values()
            ],
            "team": {
                "formation_error_rms_m": float(math.sqrt(float(np.mean(fe**2)))),
                "formation_error_max_m": float(np.max(fe)),
                "formation_error_from_s": SETTLING_S,  # both leave out the first second (settling)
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
