"""What the figures draw, taken record by record from a run log (or from the records the log
writer holds).

:class:`FigureData` keeps only the numbers the figures need, as flat lists of floats while it
is fed, then as numpy arrays after :meth:`FigureData.finish` (what the drawing workers receive).

Fed from (topic, log time t in s, record)::

    /estimate     per robot, from its first measured tick on: t (N,), pose x, y (N,), reference
                  rx, ry (N,) (NaN when none), probabilities p (N, 3) [σ0, σR, σL], θ̂ (N, 2)
                  [right, left], ζ̂ (N,), isolated (N,) 0 none / 1 right / 2 left, excluded (N,),
                  wheel references (N, 2) [ωR, ωL] rad/s (NaN when none)
    /measurement  per robot: t (N,), measured ωR, ωL (N, 2) rad/s (the tick's last measurement)
    /team         t (N,), formation error (N,) m
    /link_stats   per robot: t (N,), cumulative sent, acked, lost, retries (N, 4)
    /consistency  per robot: what host/plots_consistency.py draws (NIS, the fault-free filter's
                  innovations, dof, R)
    /event        detected, isolated, excluded, severity (dicts as logged)
    /config       the detection probability, the severe threshold, the mission length
    /ground_truth/faults   the faults the emulator injected (host/runtime/ground_truth.py)
    /summary      summary.json as logged (its team formation error and its settling time)

A record that is not what daftc writes raises :class:`RecordError` naming its topic and time.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from host.errors import HostError

GROUND_TRUTH_TOPIC = "/ground_truth/faults"  # = host.runtime.ground_truth.TOPIC
SETTLING_S = 1.0  # the formation error's first second left out of summary.json (mission_record.SETTLING_S)
EVENT_KINDS = ("detected", "isolated", "excluded", "severity")
_EST = ("t", "x", "y", "rx", "ry", "p0", "pR", "pL", "thR", "thL", "zeta", "iso", "excl", "wR", "wL")
_ISO = {None: 0.0, "right": 1.0, "left": 2.0}
_NO_PAIR = (None, None)


class RecordError(HostError):
    """A record of the log is not what daftc writes."""

    def __init__(self, topic: str, t: float, exc: BaseException) -> None:
        super().__init__(f"the {topic} record at log time {t:.3f} s is not what daftc writes ({exc!r})")
        self.topic, self.t = topic, t


def _num(v: Any) -> float:
    """A logged number (None: not there) as a float; what float() refuses is an error."""
    return math.nan if v is None else float(v)


def _nums(values: Any) -> list[float]:
    return [math.nan if v is None else float(v) for v in values]


@dataclass
class ConsistencySeries:
    """One robot's /consistency, the shape :class:`host.plots_consistency.RobotSeries` gives:
    t (N,) s; nis (N, 3); innovation (N, 1, M) of the fault-free filter only; dof (N,); r (N, M)."""

    t: list[float] = field(default_factory=list)
    nis: list[list[float]] = field(default_factory=list)
    innovation: list[list[float]] = field(default_factory=list)  # the fault-free filter's row
    dof: list[int] = field(default_factory=list)
    r: list[list[float]] = field(default_factory=list)
    _arrays: tuple[np.ndarray, ...] | None = None
    #: rows already turned into arrays by :meth:`compact` (t, nis, innovation, dof, r), oldest first
    _chunks: list[tuple[np.ndarray, ...]] = field(default_factory=list)

    def _rows_as_arrays(self) -> tuple[np.ndarray, ...]:
        """The rows held in the lists as (t (n,), nis (n, 3), innovation (n, 1, m), dof (n,), r (n, m)),
        m the longest innovation row, NaN where a row is short."""
        n = len(self.t)
        m = max((len(row) for row in self.innovation), default=0)
        inn = np.full((n, 1, m), np.nan)
        r = np.full((n, m), np.nan)
        nis = np.full((n, 3), np.nan)
        for i in range(n):
            row, rr, nn = self.innovation[i], self.r[i], self.nis[i][:3]
            inn[i, 0, : len(row)] = row
            r[i, : len(rr)] = rr
            nis[i, : len(nn)] = nn
        return np.asarray(self.t, dtype=float), nis, inn, np.asarray(self.dof, dtype=float), r

    def compact(self) -> None:
        """Turn the rows gathered so far into arrays now (while more come in); :meth:`arrays` gives
        the same arrays as without it (each chunk NaN-padded to the longest row of all)."""
        if self._arrays is None and self.t:
            self._chunks.append(self._rows_as_arrays())
            self.t, self.nis, self.innovation, self.dof, self.r = [], [], [], [], []

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        if self._arrays is None:
            tail = self._rows_as_arrays()
            self.t, self.nis, self.innovation, self.dof, self.r = [], [], [], [], []  # keep one copy
            if not self._chunks:
                self._arrays = tail
            else:
                parts = [*self._chunks, tail]
                m = max(part[2].shape[2] for part in parts)

                def padded(a: np.ndarray) -> np.ndarray:  # (n, ..., m_part) -> (n, ..., m), NaN after
                    if a.shape[-1] == m:
                        return a
                    out = np.full((*a.shape[:-1], m), np.nan)
                    out[..., : a.shape[-1]] = a
                    return out

                self._arrays = (np.concatenate([part[0] for part in parts]),
                                np.concatenate([part[1] for part in parts]),
                                np.concatenate([padded(part[2]) for part in parts]),
                                np.concatenate([part[3] for part in parts]),
                                np.concatenate([padded(part[4]) for part in parts]))
                self._chunks = []
        t, nis, inn, dof, r = self._arrays
        return t, nis, inn, dof, r


class FigureData:
    """Everything the figures draw (see the module's docstring for the shapes)."""

    def __init__(self) -> None:
        self.est: dict[int, dict[str, Any]] = defaultdict(lambda: {k: [] for k in _EST})
        self.meas: dict[int, dict[str, Any]] = defaultdict(lambda: {"t": [], "wR": [], "wL": []})
        self.team: dict[str, Any] = {"t": [], "fe": []}
        self.link: dict[int, dict[str, Any]] = defaultdict(
            lambda: {"t": [], "sent": [], "acked": [], "lost": [], "retries": []})
        self.consistency: dict[int, ConsistencySeries] = defaultdict(ConsistencySeries)
        self.events: list[dict[str, Any]] = []
        self.detect_probability = 0.9
        self.severe_threshold = 0.65
        self.duration_s: float | None = None
        self.ground_truth: dict[str, Any] | None = None  # None: not known (no /ground_truth/faults)
        self.summary_team: dict[str, Any] | None = None
        self.config: dict[str, Any] = {}  # the /config record as logged
        self.safety: list[tuple[float, dict[str, Any]]] = []  # the /safety records (t, record)
        self.missing: set[tuple[str, str]] = set()  # (topic, key) some record lacked
        self._finished = False
        # columns already turned into arrays by compact(): (group, robot or None, key) -> chunks
        self._chunks: dict[tuple[str, int | None, str], list[np.ndarray]] = {}
        self._est_started: set[int] = set()  # robots with an /estimate row (their first measured one on)
        self._add: dict[str, Callable[[float, dict[str, Any]], None]] = {
            "/estimate": self._estimate, "/measurement": self._measurement, "/team": self._team,
            "/link_stats": self._link_stats, "/consistency": self._consistency, "/event": self._event,
            "/config": self._config, GROUND_TRUTH_TOPIC: self._ground_truth, "/summary": self._summary,
            "/safety": lambda t, rec: self.safety.append((t, rec)),
        }

    # -- feeding -------------------------------------------------------------------------------

    def wants(self, topic: str) -> bool:
        """Whether :meth:`add` keeps anything of ``topic``'s records (others it ignores)."""
        return topic in self._add

    def add(self, topic: str, t: float, rec: dict[str, Any]) -> None:
        """Take one record; :class:`RecordError` if it is not what daftc writes."""
        add = self._add.get(topic)
        if add is None:
            return
        try:
            add(t, rec)
        except (KeyError, TypeError, ValueError, AttributeError, IndexError) as exc:
            raise RecordError(topic, t, exc) from exc

    def _estimate(self, t: float, rec: dict[str, Any]) -> None:
        r = int(rec["robot"])
        if not rec["measured"] and r not in self._est_started:
            return  # from the robot's first measurement on
        pose = self._field(rec, "/estimate", "pose", 2)
        p = self._field(rec, "/estimate", "p", 3)
        th = self._field(rec, "/estimate", "theta_hat", 2)
        ref, wref = rec.get("reference") or _NO_PAIR, rec.get("wheel_reference") or _NO_PAIR
        row = (t, pose[0], pose[1], ref[0], ref[1], p[0], p[1], p[2], th[0], th[1], rec["zeta"],
               _ISO[rec.get("isolated")], 1.0 if rec.get("excluded") else 0.0, wref[0], wref[1])
        for col, v in zip(self.est[r].values(), row, strict=True):
            col.append(math.nan if v is None else float(v))
        self._est_started.add(r)

    def _field(self, rec: dict[str, Any], topic: str, key: str, n: int) -> Any:
        """rec[key], or n Nones when the record lacks it (noted: a figure drawing it says so)."""
        if key in rec:
            return rec[key]
        self.missing.add((topic, key))
        return (None,) * n

    def need(self, topic: str, *keys: str) -> None:
        """KeyError naming the first of ``keys`` some ``topic`` record lacked (the figure is not drawn)."""
        for key in keys:
            if (topic, key) in self.missing:
                raise KeyError(key)

    def _measurement(self, t: float, rec: dict[str, Any]) -> None:
        for r, v in rec["m"].items():
            if v is None:
                continue
            if v and isinstance(v[0], list):  # several measurements this tick, oldest first
                v = v[-1]
            cols = self.meas[int(r)]
            cols["t"].append(t)
            cols["wR"].append(_num(v[3]))
            cols["wL"].append(_num(v[4]))

    def _team(self, t: float, rec: dict[str, Any]) -> None:
        self.team["t"].append(t)
        self.team["fe"].append(_num(rec["formation_error"]))

    def _link_stats(self, t: float, rec: dict[str, Any]) -> None:
        vals = [_num(rec[k]) for k in ("sent", "acked", "lost", "retries")]
        cols = self.link[int(rec["robot"])]
        cols["t"].append(t)
        for k, v in zip(("sent", "acked", "lost", "retries"), vals, strict=True):
            cols[k].append(v)

    def _consistency(self, t: float, rec: dict[str, Any]) -> None:
        for rid, c in rec.get("robots", {}).items():
            s = self.consistency[int(rid)]
            nis, inn, r, dof = _nums(c["nis"]), _nums(c["innovation"][0]), _nums(c["r"]), int(c["dof"])
            s.t.append(t)
            s.nis.append(nis)
            s.innovation.append(inn)
            s.dof.append(dof)
            s.r.append(r)

    def _event(self, t: float, rec: dict[str, Any]) -> None:
        if not isinstance(rec.get("kind"), str) or not isinstance(rec.get("t"), int | float):
            raise ValueError("an event needs a 'kind' and a time 't'")
        if rec["kind"] in EVENT_KINDS:
            self.events.append(dict(rec))

    def _config(self, t: float, rec: dict[str, Any]) -> None:
        self.config = rec
        est = rec.get("lab", {}).get("controller", {}).get("estimator", {})
        self.detect_probability = float(est.get("hypothesis", {}).get("detect_probability", 0.9))
        self.severe_threshold = float(est.get("severity", {}).get("severe_threshold", 0.65))
        if isinstance(rec.get("duration_s"), int | float):
            self.duration_s = float(rec["duration_s"])

    def _ground_truth(self, t: float, rec: dict[str, Any]) -> None:
        faults = []
        for f in rec["faults"]:
            zeta = f.get("zeta")
            faults.append({"robot": int(f["robot"]), "wheel": str(f["wheel"]), "kind": str(f["kind"]),
                           "zeta": None if zeta is None else float(zeta), "onset_s": float(f["onset_s"]),
                           "ramp_s": float(f.get("ramp_s", 0.0)), "end_s": f.get("end_s")})
        self.ground_truth = {"scenario": str(rec.get("scenario", "")), "faults": faults}

    def _summary(self, t: float, rec: dict[str, Any]) -> None:
        team = rec.get("team")
        if isinstance(team, dict):
            self.summary_team = dict(team)

    # -- reading -------------------------------------------------------------------------------

    def _groups(self) -> list[tuple[str, int | None, dict[str, Any]]]:
        return [*(("est", r, g) for r, g in self.est.items()),
                *(("meas", r, g) for r, g in self.meas.items()),
                *(("link", r, g) for r, g in self.link.items()), ("team", None, self.team)]

    def compact(self) -> None:
        """Turn the values gathered so far into numpy arrays now, while more records come in (the run
        log's writer calls it once a second of log time, so that :meth:`finish`, which the figures
        wait for, has only the last second's lists left to convert and the chunks to join).
        :meth:`finish` gives the same arrays with or without it
        (tests/runtime/test_figure_data_compact.py)."""
        if self._finished:
            return
        chunks = self._chunks
        for name, r, group in self._groups():
            for k, v in group.items():
                if v:
                    chunks.setdefault((name, r, k), []).append(np.asarray(v, dtype=float))
                    group[k] = []
        for s in self.consistency.values():
            s.compact()

    def finish(self) -> FigureData:
        """Turn the lists into numpy arrays (once); returns self."""
        if self._finished:
            return self
        chunks = self._chunks
        for name, r, group in self._groups():
            for k, v in group.items():
                done = chunks.get((name, r, k))
                tail = np.asarray(v, dtype=float)
                group[k] = tail if not done else np.concatenate([*done, tail])
        self._chunks = {}
        for s in self.consistency.values():
            s.arrays()
        self.est, self.meas, self.link = dict(self.est), dict(self.meas), dict(self.link)
        self.consistency = dict(self.consistency)
        self._add = {}
        self._finished = True
        return self

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "_add"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._add = {}

    @property
    def robots(self) -> list[int]:
        """The robots with at least one measured estimate, in id order."""
        return sorted(r for r, c in self.est.items() if len(c["t"]))

    def onsets(self, robot: int | None = None) -> list[dict[str, Any]]:
        """The ground truth's faults (of ``robot``, or all), by onset."""
        if self.ground_truth is None:
            return []
        return sorted((f for f in self.ground_truth["faults"] if robot is None or f["robot"] == robot),
                      key=lambda f: f["onset_s"])

    def decisions(self, kind: str, robot: int | None = None) -> list[dict[str, Any]]:
        """The events of ``kind`` (of ``robot``, or all), in log order."""
        return [e for e in self.events if e["kind"] == kind and (robot is None or e.get("robot") == robot)]

    @property
    def settling_s(self) -> float:
        """The first seconds the summary's formation error leaves out (its key, else the default)."""
        if self.summary_team is not None and isinstance(self.summary_team.get("formation_error_from_s"),
                                                        int | float):
            return float(self.summary_team["formation_error_from_s"])
        return SETTLING_S
