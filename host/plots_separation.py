"""``separation.png``: how close did the robots come, and when did the safety filter act?

Reads from the run log (docs/safety.md §6):

* ``/estimate`` - every robot's estimated pose per tick: the minimum centre distance over all
  pairs of robots with an estimate (excluded robots included: they are obstacles), per tick;
* ``/safety`` (written while ``controller.safety.enabled``) - per tick ``{"k", "modified": [ids],
  "infeasible": [ids], "constraints", "min_distance_m", "min_pair", "d_min_m"}``: the robots whose
  duties the filter changed, and those it had to stop;
* ``/config`` - ``controller.safety.d_min`` and ``robot_radius`` (the defaults when absent).

Two panels: the minimum pairwise distance over time with d_min and the robots' radius sum drawn;
below it, how many robots the filter modified per tick (and red marks where a QP had no solution).
A log without ``/safety`` (the filter off) gets the first panel and a note in the second.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from host.control.safety_config import SafetyConfig


def min_distance_series(estimates: dict[int, list[tuple[float, dict[str, Any]]]]
                        ) -> tuple[np.ndarray, np.ndarray]:
    """(t (N,), d (N,)): per log time with at least two estimated robots, the smallest centre
    distance between any two of them (m)."""
    at: dict[float, list[tuple[float, float]]] = defaultdict(list)
    for series in estimates.values():
        for t, rec in series:
            pose = rec["pose"]
            at[t].append((float(pose[0]), float(pose[1])))
    ts, ds = [], []
    for t in sorted(at):
        pts = np.array(at[t])  # (n, 2)
        if len(pts) < 2:
            continue
        d2 = ((pts[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2)
        np.fill_diagonal(d2, np.inf)
        ts.append(t)
        ds.append(math.sqrt(float(d2.min())))
    return np.array(ts), np.array(ds)


def min_distance_from_arrays(est: dict[int, dict[str, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """The same series from per-robot arrays ``est[r]["t"], ["x"], ["y"]`` (each (N_r,); the
    figures' FigureData layout): robots are matched by log time."""
    at: dict[float, list[tuple[float, float]]] = defaultdict(list)
    for series in est.values():
        for t, x, y in zip(series["t"], series["x"], series["y"], strict=True):
            if math.isfinite(x) and math.isfinite(y):  # a record without a pose holds NaN there
                at[float(t)].append((float(x), float(y)))
    ts, ds = [], []
    for t in sorted(at):
        pts = np.array(at[t])
        if len(pts) < 2:
            continue
        d2 = ((pts[:, None, :] - pts[None, :, :]) ** 2).sum(axis=2)
        np.fill_diagonal(d2, np.inf)
        ts.append(t)
        ds.append(math.sqrt(float(d2.min())))
    return np.array(ts), np.array(ds)


def separation_from_data(data: Any) -> Figure:
    """The figure from an object with ``est`` (per-robot arrays as :func:`min_distance_from_arrays`
    reads), ``safety`` (list of (t, /safety record)) and ``config`` (the /config record or None)."""
    t, d = min_distance_from_arrays(data.est)
    return _draw(t, d, data.safety, data.config)


def _limits(config: dict[str, Any] | None) -> tuple[float, float]:
    """(d_min, radius sum) from the /config record's parsed configuration, else the defaults."""
    default = SafetyConfig()
    try:
        safety = config["lab"]["controller"]["safety"]  # type: ignore[index]
        return float(safety["d_min"]), 2.0 * float(safety["robot_radius"])
    except (KeyError, TypeError, ValueError):
        return default.d_min, 2.0 * default.robot_radius


def separation_figure(estimates: dict[int, list[tuple[float, dict[str, Any]]]],
                      safety: Iterable[tuple[float, dict[str, Any]]],
                      config: dict[str, Any] | None) -> Figure:
    """The figure (see the module docstring); ValueError when no tick has two estimated robots."""
    t, d = min_distance_series(estimates)
    return _draw(t, d, safety, config)


def _draw(t: np.ndarray, d: np.ndarray, safety: Iterable[tuple[float, dict[str, Any]]],
          config: dict[str, Any] | None) -> Figure:
    if not len(t):
        raise ValueError("no tick has estimates of two robots: there is no distance to draw")
    d_min, contact = _limits(config)
    fig = Figure(figsize=(10, 6))
    a1, a2 = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    a1.plot(t, d, color="tab:blue", lw=1.0, label="min pairwise distance (estimates)")
    a1.axhline(d_min, color="tab:green", ls="--", lw=1.0, label=f"d_min = {d_min:.3f} m")
    a1.axhline(contact, color="red", ls=":", lw=1.0, label=f"contact (radius sum) = {contact:.3f} m")
    a1.set_ylabel("m")
    a1.set_ylim(0.0, max(float(np.percentile(d, 99)) * 1.2, d_min * 1.5))
    k = int(np.argmin(d))
    a1.plot([t[k]], [d[k]], "o", color="tab:blue")
    a1.annotate(f"{d[k]:.3f} m at {t[k]:.2f} s", (t[k], d[k]), textcoords="offset points", xytext=(6, -12))
    a1.legend(loc="center right", fontsize=8)
    recs = list(safety)
    if recs:
        st = np.array([tt for tt, _ in recs])
        n_mod = np.array([len(r["modified"]) for _, r in recs])
        a2.step(st, n_mod, where="post", color="tab:purple", lw=0.8, label="robots modified")
        bad = [(tt, len(r["infeasible"])) for tt, r in recs if r["infeasible"]]
        if bad:
            a2.plot([b[0] for b in bad], [b[1] for b in bad], "x", color="red", ms=4,
                    label="no QP solution (least violation)")
        share = float(np.mean(n_mod > 0))
        a2.set_title(f"safety filter: active on {100 * share:.1f} % of the ticks", fontsize=9)
        a2.legend(loc="upper right", fontsize=8)
    else:
        a2.text(0.5, 0.5, "no /safety records: the safety filter was off", ha="center", va="center",
                transform=a2.transAxes)
    a2.set_ylabel("robots")
    a2.set_xlabel("mission time t (s)")
    fig.suptitle("Minimum distance between robots, and the safety filter's activity")
    return fig
