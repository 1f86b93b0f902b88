"""``consistency.png``: are the filters consistent, and why was each decision taken?

Reads the run log's ``/consistency`` records (one per tick, for the robots measured that tick)::

    {"k": tick, "robots": {"<id>": {"nis": [n0, nR, nL],            # NIS of each filter of the bank
                                    "innovation": [[...], [...], [...]],  # (3, M) per filter, NaN/None
                                    "dof": M_i,                     #   where a component was not measured
                                    "r": [...]}}}                   # (M,) the R variances used

and, when present, ``/estimate`` (the hypothesis probabilities) and ``/event`` (detected, isolated,
excluded).  One row of four panels per robot:

1. **whole mission** - NIS / dof of each filter, averaged over a sliding window of
   ``window_s``, against the two-sided 98 % band of that average for a consistent filter
   (χ²_D / D with D the measured components summed over the window, so it narrows as data
   accumulate): the fault-free filter σ0 inside the band means the noise model fits; leaving it is
   what a fault (or a wrong R) looks like;
2. **around the decision** (the robot's first detection or isolation, else the team's first, else
   the whole mission) - the per-tick NIS of the three filters (dots; line: a ``smooth_s`` running
   mean) on a log scale against the χ² 95 % and 99 % bounds for that tick's dof: the hypothesis
   whose filter stays under the bounds while the others leave them is the one the test favours;
3. the fault-free filter's innovations per measured component in units of the measurement's σ
   (innovation / √r; symmetric-log scale beyond ±3 when some exceed ±10): which sensor saw the
   fault first;
4. the probabilities σ0, σR, σL, with the detection threshold (σ0 = 1 − detect_probability),
   and the decisions marked (red dashed: detected, blue/orange dashed: isolated right/left, grey
   dash-dot: excluded), and the fault's onset (black) when the log has the emulator's ground truth
   (``/ground_truth/faults``); the zoom then starts a second before the onset.

Component names follow the estimator's measurement layout (x, y, φ, ω_R, ω_L, g_z; a shorter
record is named by its first components).  :func:`plot_consistency_log` returns None for a log
without ``/consistency`` records (the paper's estimator writes none), so callers can skip it.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter, NullFormatter, NullLocator
from scipy.special import chdtri  # the χ² quantile; scipy.stats would cost a second to import

from host.plots_style import HYPOTHESES, MARKS, WHEEL, robot_colour

COMPONENTS = ("x", "y", "φ", "ωR", "ωL", "gz")
# the components' colours: the wheels' own (right blue, left orange), the others clear of the filters'
COMPONENT_COLOURS = ("0.1", "0.55", "tab:purple", WHEEL["right"], WHEEL["left"], "tab:pink")
FILTERS = tuple((label.split(" motor")[0], colour) for label, colour in HYPOTHESES)
WHEEL_COLOURS = WHEEL


@dataclass
class RobotSeries:
    """One robot's consistency records, in log order.

    t (N,) s; nis (N, 3); innovation (N, 3, M) NaN where not measured; dof (N,); r (N, M).
    """

    t: list[float] = field(default_factory=list)
    nis: list[list[float]] = field(default_factory=list)
    innovation: list[list[list[float]]] = field(default_factory=list)
    dof: list[int] = field(default_factory=list)
    r: list[list[float]] = field(default_factory=list)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        m = max((len(row) for inn in self.innovation for row in inn), default=0)
        inn = np.full((len(self.t), 3, m), np.nan)  # shape (N, 3, M)
        for i, rec in enumerate(self.innovation):
            for j, row in enumerate(rec[:3]):
                inn[i, j, : len(row)] = [np.nan if v is None else v for v in row]
        r = np.full((len(self.t), m), np.nan)  # shape (N, M)
        for i, row in enumerate(self.r):
            r[i, : len(row)] = [np.nan if v is None else v for v in row]
        nis = np.array([[np.nan if v is None else v for v in row[:3]] for row in self.nis], dtype=float)
        return np.asarray(self.t, dtype=float), nis.reshape(-1, 3), inn, np.asarray(self.dof, dtype=float), r


def collect(records: Iterable[tuple[str, float, dict[str, Any]]]) -> dict[str, Any]:
    """Group log records (topic, t, payload) into what the figure needs."""
    series: dict[int, RobotSeries] = defaultdict(RobotSeries)
    probs: dict[int, list[tuple[float, list[float]]]] = defaultdict(list)
    events: list[dict[str, Any]] = []
    detect_p = 0.9
    for topic, t, rec in records:
        if topic == "/consistency":
            for rid, c in rec.get("robots", {}).items():
                s = series[int(rid)]
                s.t.append(t)
                s.nis.append(list(c["nis"]))
                s.innovation.append([list(row) for row in c["innovation"]])
                s.dof.append(int(c["dof"]))
                s.r.append(list(c["r"]))
        elif topic == "/estimate":
            probs[int(rec["robot"])].append((t, list(rec["p"])))
        elif topic == "/event":
            events.append(rec)
        elif topic == "/config":
            hyp = rec.get("lab", {}).get("controller", {}).get("estimator", {}).get("hypothesis", {})
            detect_p = float(hyp.get("detect_probability", detect_p))
    arrays = {r: (np.array([t for t, _ in v], dtype=float),
                  np.array([p for _, p in v], dtype=float).reshape(-1, 3)) for r, v in probs.items()}
    return {"series": dict(series), "probs": arrays, "events": events, "detect_probability": detect_p,
            "onsets": []}


def collected_from(data: Any) -> dict[str, Any]:
    """What :func:`collect` gives, from a :class:`host.plots_data.FigureData` (finished)."""
    probs = {r: (e["t"], np.column_stack([e["p0"], e["pR"], e["pL"]])) for r, e in data.est.items()}
    return {"series": data.consistency, "probs": probs, "events": data.events,
            "detect_probability": data.detect_probability, "onsets": data.onsets()}


def _moving(values: np.ndarray, n: int) -> np.ndarray:
    """Trailing sums over n samples (shape of values; the first n-1 sum what there is)."""
    c = np.cumsum(np.nan_to_num(values))
    out = c.copy()
    out[n:] = c[n:] - c[:-n]
    return out


def _decision_window(robot: int, events: list[dict[str, Any]], t: np.ndarray,
                     onsets: list[dict[str, Any]] | None = None) -> tuple[float, float]:
    """The zoom of the robot's row: around its first decision (from its fault's onset, when the
    ground truth is known), else the team's first, else all."""
    decisions = [e for e in events if e.get("kind") in ("detected", "isolated")]
    mine = [e["t"] for e in decisions if e.get("robot") == robot]
    anyone = [e["t"] for e in decisions]
    if mine or anyone:
        t0 = min(mine) if mine else min(anyone)
        starts = [f["onset_s"] for f in onsets or []
                  if f["onset_s"] <= t0 and (not mine or f["robot"] == robot)]
        return min([t0, *starts]) - 1.0, t0 + 1.5
    return (float(t[0]), float(t[-1])) if len(t) else (0.0, 1.0)


def _marks(ax: Any, events: list[dict[str, Any]], robot: int, lo: float, hi: float,
           onsets: list[dict[str, Any]] | None = None) -> None:
    for f in onsets or []:
        if f["robot"] == robot and lo <= f["onset_s"] <= hi:
            ax.axvline(f["onset_s"], gid="onset", **MARKS["onset"])
    for e in events:
        if e.get("robot") != robot or not lo <= e["t"] <= hi:
            continue
        kind = e.get("kind")
        if kind == "isolated":
            wheel = "right" if "right" in e.get("text", "") else "left"
            ax.axvline(e["t"], color=WHEEL_COLOURS[wheel], ls="--", lw=1.2, gid="isolated")
        elif kind in MARKS:
            ax.axvline(e["t"], gid=kind, **MARKS[kind])


def _event_text(events: list[dict[str, Any]], robot: int) -> str:
    parts = []
    for e in events:
        if e.get("robot") == robot and e.get("kind") in ("detected", "isolated", "excluded"):
            what = e["kind"]
            if what == "isolated":
                what = f"isolated {'right' if 'right' in e.get('text', '') else 'left'}"
            parts.append(f"{what} {e['t']:.2f} s")
    return "; ".join(parts[:3]) if parts else "no decision"


def plot_consistency(records: Iterable[tuple[str, float, dict[str, Any]]], out_path: str | Path,
                     window_s: float = 0.5, smooth_s: float = 0.05) -> Path | None:
    """Write the figure for these log records to ``out_path``; None if there is no /consistency.

    ``window_s``: the averaging window of the whole-mission panel; ``smooth_s``: the running mean
    drawn through the per-tick NIS around the decision.
    """
    from host.plots import save_figure  # here: host.plots imports this module

    fig = consistency_figure(records, window_s, smooth_s)
    if fig is None:
        return None
    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_figure(fig, out)  # atomic, as every figure of daftc plot
    return out


def consistency_figure(records: Iterable[tuple[str, float, dict[str, Any]]], window_s: float = 0.5,
                       smooth_s: float = 0.05) -> Figure | None:
    """The figure of :func:`plot_consistency`, not saved; None if there is no /consistency."""
    return figure_from(collect(records), window_s, smooth_s)


def _ppf(q: float, dof: np.ndarray) -> np.ndarray:
    """The χ² quantile q for dof degrees of freedom (scipy.stats' chi2.ppf(q, dof)), shape of dof."""
    values, inverse = np.unique(dof, return_inverse=True)  # few distinct values: each computed once
    return np.asarray(chdtri(values, 1.0 - q))[inverse].reshape(dof.shape)


def figure_from(data: dict[str, Any], window_s: float = 0.5, smooth_s: float = 0.05) -> Figure | None:
    """The figure from what :func:`collect` (or :func:`collected_from`) gives; None without
    /consistency records."""
    series: dict[int, Any] = data["series"]
    if not series:
        return None
    events, probs, onsets = data["events"], data["probs"], data.get("onsets", [])
    robots = sorted(series)
    height = 2.9 * len(robots) + 1.9
    fig = Figure(figsize=(19, height))  # margins by hand: no layout engine, saving draws it once
    fig.subplots_adjust(left=0.045, right=0.995, top=1 - 1.0 / height, bottom=0.95 / height, wspace=0.22,
                        hspace=0.42)
    axes = fig.subplots(len(robots), 4, squeeze=False, gridspec_kw={"width_ratios": [1.6, 1.2, 1.2, 1.0]})
    for row, robot in zip(axes, robots, strict=True):
        t, nis, inn, dof, r = series[robot].arrays()
        a_all, a_nis, a_inn, a_p = row
        # 1. whole mission: windowed NIS/dof against the band of a consistent filter
        dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.01
        n = max(1, round(window_s / dt))
        d_sum = _moving(dof, n)
        ok = d_sum > 0
        lo_b = np.where(ok, _ppf(0.01, np.maximum(d_sum, 1)) / np.maximum(d_sum, 1), np.nan)
        hi_b = np.where(ok, _ppf(0.99, np.maximum(d_sum, 1)) / np.maximum(d_sum, 1), np.nan)
        a_all.fill_between(t, lo_b, hi_b, color="0.82", step="post")
        for j, (_, colour) in enumerate(FILTERS):
            avg = _moving(nis[:, j], n) / np.where(ok, d_sum, np.nan)
            a_all.plot(t, avg, color=colour, lw=1.0 if j else 1.6)
        a_all.set_yscale("log")
        a_all.set_ylabel(f"robot {robot}\nNIS/dof, {window_s:g} s mean", color=robot_colour(robot))
        lo, hi = _decision_window(robot, events, t, onsets)
        if hi - lo < (t[-1] - t[0] if len(t) else 0):
            a_all.axvspan(lo, hi, color="gold", alpha=0.25, lw=0)
        _marks(a_all, events, robot, -math.inf, math.inf, onsets)
        onset = [f"onset {f['onset_s']:.2f} s" for f in onsets if f["robot"] == robot][:1]
        a_all.set_title("; ".join([*onset, _event_text(events, robot)]), fontsize=9, loc="left")
        # 2. around the decision: per-tick NIS of the three filters against the chi2 bounds
        sel = (t >= lo) & (t <= hi)
        ts = t[sel]
        dd = np.maximum(dof[sel], 1)
        a_nis.step(ts, _ppf(0.95, dd), where="post", color="0.4", ls=(0, (2, 1)), lw=1.0)
        a_nis.step(ts, _ppf(0.99, dd), where="post", color="0.1", ls=":", lw=1.3)
        k = max(1, round(smooth_s / dt))
        for j, (_, colour) in enumerate(FILTERS):
            y = np.maximum(nis[sel, j], 1e-3)
            a_nis.plot(ts, y, ls="none", marker=".", ms=2.5, color=colour, alpha=0.35)
            a_nis.plot(ts, _moving(y, k) / np.minimum(np.arange(1, len(y) + 1), k), color=colour,
                       lw=2.0 if j == 0 else 1.3)
        a_nis.set_yscale("log")
        a_nis.set_ylabel(f"NIS per tick\n(line: {smooth_s * 1e3:.0f} ms mean)")
        _marks(a_nis, events, robot, lo, hi, onsets)
        # 3. the fault-free filter's innovations, in sigmas of each measured component
        z = inn[sel, 0, :] / np.sqrt(r[sel, :])  # shape (n_sel, M)
        for m in range(z.shape[1]):
            if np.isfinite(z[:, m]).any():
                a_inn.plot(ts, z[:, m], lw=0.8, label=COMPONENTS[m] if m < len(COMPONENTS) else f"c{m}",
                           color=COMPONENT_COLOURS[m % len(COMPONENT_COLOURS)])
        a_inn.axhspan(-3, 3, color="0.9", lw=0, zorder=0)
        if np.nanmax(np.abs(z), initial=0.0) > 10.0:  # a fault's hundreds of σ would flatten the rest
            a_inn.set_yscale("symlog", linthresh=3.0)
        a_inn.set_ylabel("σ0 innovation / √r\n(grey: ±3)")
        _marks(a_inn, events, robot, lo, hi, onsets)
        # 4. the probabilities and the detection threshold
        t_p, p_all = probs.get(robot, (np.array([]), np.zeros((0, 3))))
        in_zoom = (t_p >= lo) & (t_p <= hi)
        if in_zoom.any():
            tp, pp = t_p[in_zoom], p_all[in_zoom]  # shapes (n,), (n, 3)
            for j, (label, colour) in enumerate(FILTERS):
                a_p.plot(tp, pp[:, j], color=colour, lw=2.0 if j == 0 else 1.3, label=label)
            a_p.axhline(1.0 - data["detect_probability"], color="0.3", ls=":", lw=0.9)  # σ0 below it
        a_p.set_ylim(-0.05, 1.05)
        a_p.set_ylabel("probability")
        _marks(a_p, events, robot, lo, hi, onsets)
        for ax in (a_nis, a_inn, a_p):
            ax.set_xlim(lo, hi)
    for ax in axes[:, 2]:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7, loc="upper left", ncol=6, handlelength=1.0, columnspacing=0.8)
    for ax in axes.flat:
        if ax.get_yscale() in ("log", "symlog"):
            ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            ax.yaxis.set_minor_formatter(NullFormatter())
            ax.yaxis.set_minor_locator(NullLocator())  # their dozens of ticks cost more than they show
    handles: list[Any] = [Line2D([], [], color=c, lw=2.0 if j == 0 else 1.3, label=lab)
                          for j, (lab, c) in enumerate(FILTERS)]
    handles += [Patch(color="0.82", label="98 % band of a consistent filter's mean"),
                Line2D([], [], color="0.4", ls=(0, (2, 1)), label="χ² 95 % (dof of the tick)"),
                Line2D([], [], color="0.1", ls=":", lw=1.3, label="χ² 99 %")]
    if onsets:
        handles.append(Line2D([], [], label="fault onset (ground truth)", **MARKS["onset"]))
    else:
        handles.append(Line2D([], [], color="none", label="onset not known (no ground truth in the log)"))
    handles += [Line2D([], [], label="detected", **MARKS["detected"]),
                Line2D([], [], color=WHEEL["right"], ls="--", label="isolated right"),
                Line2D([], [], color=WHEEL["left"], ls="--", label="isolated left"),
                Line2D([], [], label="excluded", **MARKS["excluded"])]
    fig.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=6, fontsize=8,
               frameon=False)
    for ax in axes[-1]:
        ax.set_xlabel("mission time t (s)")
    for col, text in ((0, "whole mission (yellow: zoom of the row)"), (1, "NIS around the decision"),
                      (2, "what each sensor saw"),
                      (3, "hypothesis test (dotted: detection)")):
        axes[0, col].annotate(text, (0.0, 1.0), xycoords="axes fraction", xytext=(0, 22),
                              textcoords="offset points", fontsize=10, weight="bold", va="bottom")
    fig.suptitle("Filter consistency: each filter's NIS against its χ² bounds, the innovations, and the "
                 "decisions they led to", fontsize=11, y=1 - 0.12 / height, va="top")
    return fig


def plot_consistency_log(log_path: str | Path, out_dir: str | Path) -> Path | None:
    """``out_dir/consistency.png`` from a run log; None if the log has no /consistency records."""
    from host.runtime.runlog import read_log

    return plot_consistency(read_log(log_path), Path(out_dir) / "consistency.png")
