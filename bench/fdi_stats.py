"""What one campaign mission produced, and the campaign's figures computed from it (pure).

A :class:`RunResult` holds, per robot, the mission times of every rising edge of ``detected``, every
change of the isolated wheel, and the ζ̂ of summary.json.  The functions below turn a list of
(:class:`~sim_robot.campaign.RunSpec`, :class:`RunResult`) pairs into the figures of bench/fdi.py.

Definitions (times are mission times of the host tick that took the decision, the clock of
summary.json's ``fault_detected_at_s``):

* **detection latency** of a faulty mission: first rising edge of ``detected`` on the faulty robot
  at or after the onset, minus the onset, in ms; a mission that never detects it counts as missed
  (+∞: it fails every percentile it reaches).
* **isolation** is correct when the first isolation on any robot at or after the onset names the
  faulty robot and the faulty wheel (a missing isolation is wrong).
* **ζ error** of a LOCE mission (abrupt or ramp): |ζ̂ − ζ|, ζ̂ = the faulty robot's summary.json
  ``zeta_hat``: its estimate at the end of the mission, or frozen when the robot was excluded (what
  an operator reads); 0 when nothing was isolated.  The faulty ζ of a ramp is its final value (a
  mission ends 10 s after the ramp does).
* **dead-motor ζ̂**: the same ζ̂ for the missions with a dead motor (the target is ζ̂ ≥ 0.95 for
  every one of them).
* **false alarm**: a rising edge of ``detected`` on a robot that is healthy at that time: every
  robot of a fault-free mission, the other robots of a faulty one, and the faulty robot before its
  onset.  Per hour means per hour of healthy robot time (robot-hours).

Percentiles interpolate linearly between order statistics (numpy's default "linear" method);
a percentile that touches a missed value is +∞.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from sim_robot.campaign import RunSpec

#: abrupt faults at least this large have the strict targets (issue 11)
STRICT_ZETA = 0.25


@dataclass
class RobotTrace:
    """What the host decided about one robot during one mission."""

    robot: int
    detections: list[float] = field(default_factory=list)  # s, each rising edge of `detected`
    isolations: list[tuple[float, str]] = field(default_factory=list)  # (s, wheel) each change to a wheel
    zeta_hat: float | None = None  # summary.json zeta_hat (end of mission, or frozen at exclusion)
    excluded_at: float | None = None  # s


@dataclass
class RunResult:
    """One mission's outcome; ``ok`` False when it failed (``error`` says why)."""

    index: int
    kind: str
    ok: bool
    error: str | None = None
    duration_s: float = 0.0  # simulated seconds the mission ran
    wall_s: float = 0.0
    cpu_s: float = 0.0
    completed: bool = False  # summary.json's completed
    robots: dict[int, RobotTrace] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["robots"] = {str(k): v for k, v in out["robots"].items()}
        return out


def percentile(values: Sequence[float], q: float) -> float:
    """The q-th percentile (0..100), linear interpolation; +∞ when it touches an infinite value.

    Raises ValueError on an empty sequence.
    """
    if not values:
        raise ValueError("percentile of no values")
    if not 0.0 <= q <= 100.0:
        raise ValueError(f"percentile q must lie in [0, 100], got {q}")
    xs = sorted(values)
    h = (len(xs) - 1) * q / 100.0
    lo = math.floor(h)
    hi = min(lo + 1, len(xs) - 1)
    a, b = xs[lo], xs[hi]
    if h == lo:
        return a
    if math.isinf(a) or math.isinf(b):
        return math.inf
    return a + (h - lo) * (b - a)


def detection_latency_ms(spec: RunSpec, result: RunResult) -> float:
    """ms from the onset to the faulty robot's first detection at or after it; +∞ if none."""
    f = spec.fault
    if f is None:
        raise ValueError(f"mission {spec.index} is fault-free: it has no detection latency")
    trace = result.robots.get(f.robot)
    if trace is None:
        return math.inf
    after = [t for t in trace.detections if t >= f.onset_s - 1e-9]
    return round((after[0] - f.onset_s) * 1e3, 3) if after else math.inf


def isolation_correct(spec: RunSpec, result: RunResult) -> bool:
    """The first isolation on any robot at or after the onset is the faulty robot's faulty wheel."""
    f = spec.fault
    if f is None:
        raise ValueError(f"mission {spec.index} is fault-free: nothing to isolate")
    first: tuple[float, int, str] | None = None
    for r, trace in result.robots.items():
        for t, wheel in trace.isolations:
            if t >= f.onset_s - 1e-9:
                if first is None or (t, r) < first[:2]:
                    first = (t, r, wheel)
                break
    return first is not None and first[1] == f.robot and first[2] == f.wheel


def zeta_estimate(spec: RunSpec, result: RunResult) -> float:
    """The faulty robot's ζ̂ (0 when nothing was isolated)."""
    f = spec.fault
    if f is None:
        raise ValueError(f"mission {spec.index} is fault-free: it has no ζ̂")
    trace = result.robots.get(f.robot)
    return 0.0 if trace is None or trace.zeta_hat is None else float(trace.zeta_hat)


def zeta_error(spec: RunSpec, result: RunResult) -> float | None:
    """|ζ̂ − ζ| for a LOCE mission, None for the other kinds."""
    f = spec.fault
    if f is None or not f.is_loce:
        return None
    return abs(zeta_estimate(spec, result) - f.zeta)


def false_alarms(spec: RunSpec, result: RunResult) -> list[tuple[int, float]]:
    """(robot, t) of every detection on a robot that was healthy at that time."""
    f = spec.fault
    out: list[tuple[int, float]] = []
    for r, trace in sorted(result.robots.items()):
        for t in trace.detections:
            if f is None or r != f.robot or t < f.onset_s - 1e-9:
                out.append((r, t))
    return out


def healthy_robot_seconds(spec: RunSpec, result: RunResult) -> float:
    """Robot-seconds of healthy operation in the mission (the faulty robot until its onset)."""
    total = 0.0
    for r in result.robots:
        if spec.fault is not None and r == spec.fault.robot:
            total += min(spec.fault.onset_s, result.duration_s)
        else:
            total += result.duration_s
    return total


def _pcts(values: Sequence[float]) -> dict[str, float | None]:
    """p50/p95 as JSON-able numbers (None when there are no values or the value is +∞)."""
    out: dict[str, float | None] = {}
    for name, q in (("p50", 50.0), ("p95", 95.0)):
        v = percentile(values, q) if values else None
        out[name] = None if v is None or math.isinf(v) else v
    return out


def _share(flags: Iterable[bool]) -> float | None:
    """Fraction of True among flags; None when there are none."""
    xs = list(flags)
    return sum(xs) / len(xs) if xs else None


def summarise(pairs: Iterable[tuple[RunSpec, RunResult]]) -> dict[str, Any]:
    """The campaign's figures (the keys of bench/fdi.py --json, without timing and targets)."""
    pairs = list(pairs)
    ok = [(s, r) for s, r in pairs if r.ok]
    failed = [{"index": r.index, "kind": r.kind, "error": r.error} for _, r in pairs if not r.ok]
    faulty = [(s, r) for s, r in ok if s.fault is not None]
    free = [(s, r) for s, r in ok if s.fault is None]
    strict = [(s, r) for s, r in faulty
              if s.fault is not None and s.fault.kind == "abrupt" and s.fault.zeta >= STRICT_ZETA]
    lat_all = [detection_latency_ms(s, r) for s, r in faulty]
    lat_strict = [detection_latency_ms(s, r) for s, r in strict]
    per_kind: dict[str, Any] = {}
    for kind in sorted({s.kind for s, _ in faulty}):
        sub = [(s, r) for s, r in faulty if s.kind == kind]
        lat = [detection_latency_ms(s, r) for s, r in sub]
        errs = [e for e in (zeta_error(s, r) for s, r in sub) if e is not None]
        per_kind[kind] = {
            "runs": len(sub),
            "detection_latency_ms": _pcts(lat),
            "missed": sum(math.isinf(v) for v in lat),
            "isolation_accuracy": sum(isolation_correct(s, r) for s, r in sub) / len(sub),
            "zeta_error": _pcts(errs) if errs else None,
        }
    zerrs = [e for e in (zeta_error(s, r) for s, r in faulty) if e is not None]
    dead = [zeta_estimate(s, r) for s, r in faulty if s.kind == "dead"]
    fa_free = sum(len(false_alarms(s, r)) for s, r in free)
    fa_faulty = sum(len(false_alarms(s, r)) for s, r in faulty)
    healthy_h = sum(healthy_robot_seconds(s, r) for s, r in ok) / 3600.0
    return {
        "detection_latency_ms": _pcts(lat_strict),  # the key: abrupt faults with ζ ≥ 0.25
        "detection_latency_ms_all": _pcts(lat_all),
        "missed_detections": {"abrupt_strict": sum(math.isinf(v) for v in lat_strict),
                              "all": sum(math.isinf(v) for v in lat_all)},
        "isolation_accuracy": _share(isolation_correct(s, r) for s, r in strict),
        "isolation_accuracy_all": _share(isolation_correct(s, r) for s, r in faulty),
        "zeta_error": _pcts(zerrs),
        "dead_motor_zeta_hat": {"min": min(dead) if dead else None,
                                "p50": percentile(dead, 50.0) if dead else None, "runs": len(dead)},
        "false_alarms": {
            "fault_free_runs": fa_free,
            "faulty_runs": fa_faulty,
            "total": fa_free + fa_faulty,
            "per_robot_hour": (fa_free + fa_faulty) / healthy_h if healthy_h > 0 else None,
            "healthy_robot_hours": healthy_h,
            "fault_free_runs_with_alarm": sum(bool(false_alarms(s, r)) for s, r in free),
        },
        "faulty_runs": len(faulty),
        "fault_free_runs": len(free),
        "abrupt_strict_runs": len(strict),
        "failed_runs": failed,
        "per_kind": per_kind,
    }


#: (figure, label, limit, "max"|"min"|"eq") beside each figure the targets of issue 11
TARGETS: tuple[tuple[str, str, float, str], ...] = (
    ("detection_latency_ms.p50", "abrupt zeta>=0.25: detection p50 (ms)", 50.0, "max"),
    ("detection_latency_ms.p95", "abrupt zeta>=0.25: detection p95 (ms)", 100.0, "max"),
    ("isolation_accuracy", "abrupt zeta>=0.25: isolation", 1.0, "min"),
    ("zeta_error.p50", "LOCE zeta error p50", 0.02, "max"),
    ("zeta_error.p95", "LOCE zeta error p95", 0.05, "max"),
    ("dead_motor_zeta_hat.min", "dead motor zeta_hat (min)", 0.95, "min"),
    ("false_alarms.fault_free_runs", "false alarms, fault-free runs", 0.0, "max"),
    ("false_alarms.total", "false alarms, all runs", 0.0, "max"),
)


def lookup(figures: dict[str, Any], dotted: str) -> Any:
    v: Any = figures
    for part in dotted.split("."):
        v = v.get(part) if isinstance(v, dict) else None
    return v


def check_targets(figures: dict[str, Any]) -> list[dict[str, Any]]:
    """Each target with its figure and whether it is met (a missing figure is not met, except a
    latency percentile that is missing because missed detections made it +∞: also not met)."""
    out = []
    for key, label, limit, sense in TARGETS:
        v = lookup(figures, key)
        met = v is not None and (v <= limit if sense == "max" else v >= limit)
        out.append({"figure": key, "label": label, "value": v, "limit": limit, "sense": sense, "met": met})
    return out


def result_from_dict(d: dict[str, Any]) -> RunResult:
    """A RunResult from :meth:`RunResult.as_dict` (bench/fdi.py --out FILE.json keeps them)."""
    robots = {
        int(k): RobotTrace(int(v["robot"]), [float(t) for t in v["detections"]],
                           [(float(t), str(w)) for t, w in v["isolations"]], v["zeta_hat"], v["excluded_at"])
        for k, v in d.get("robots", {}).items()
    }
    return RunResult(int(d["index"]), str(d["kind"]), bool(d["ok"]), d.get("error"), float(d["duration_s"]),
                     float(d["wall_s"]), float(d["cpu_s"]), bool(d["completed"]), robots)
