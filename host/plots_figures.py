"""The paper's figures, drawn from a :class:`~host.plots_data.FigureData` (Agg, no screen).

Each function returns a matplotlib Figure whose question it answers at a glance:

    trajectories    where did the team go, and when did it slow down? (marks every 10 s)
    probabilities   when did the hypothesis test see the fault, and which motor?
    theta_zeta      how much effectiveness did it estimate was lost, against the truth?
    wheel_speeds    did the wheels follow their references, before and after reconfiguration?
    formation_link  did the formation hold (what summary.json reports), and did the radio?

Conventions (host/plots_style.py): a colour per robot, green/blue/orange for fault-free/right/
left, the fault's onset (ground truth, emulator runs only) black solid, its detection red dashed,
an exclusion grey dash-dot.  Every artist that stands for data carries a ``gid`` (``onset``,
``detected``, ``excluded``, ``zeta-R``, ``reference-R``...) so tests can check the figure's
content from the data, not from pixels.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import matplotlib

matplotlib.use("Agg")
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from host.plots_data import FigureData
from host.plots_separation import separation_from_data
from host.plots_style import HYPOTHESES, MARKS, SETTLING, WHEEL, WHEEL_REFERENCE, robot_colour

TIME_MARK_S = 10.0  # the trajectories' time marks


def _figure(width_in: float, axes_in: float, top_in: float, bottom_in: float) -> Figure:
    """A figure ``axes_in`` tall for its axes, with ``top_in`` above them (the title) and
    ``bottom_in`` below (x label and legend).  Not pyplot (no global state, nothing to close)
    and no layout engine: margins set here, so saving draws it once, not two or three times."""
    height = axes_in + top_in + bottom_in
    fig = Figure(figsize=(width_in, height))
    fig.subplots_adjust(left=0.095, right=0.985, top=1 - top_in / height, bottom=bottom_in / height,
                        hspace=0.1)
    return fig


def _legend_in(n: int, ncol: int) -> float:
    """Inches a figure legend of n entries in ncol columns takes (font size 8)."""
    return 0.08 + 0.2 * -(-n // ncol)


def _figure_legend(fig: Figure, handles: list[Any], ncol: int) -> None:
    fig.legend(handles=handles, loc="lower center", bbox_to_anchor=(0.5, 0.0), ncol=ncol, fontsize=8,
               frameon=False)


def _vlines(ax: Any, data: FigureData, robot: int | None) -> None:
    """The onset, detection and exclusion lines of ``robot`` (None: of every robot)."""
    for f in data.onsets(robot):
        ax.axvline(f["onset_s"], gid="onset", zorder=5, **MARKS["onset"])
    for kind in ("detected", "excluded"):
        for e in data.decisions(kind, robot):
            ax.axvline(e["t"], gid=kind, zorder=5, **MARKS[kind])


def _mark_handles(data: FigureData) -> list[Any]:
    """Legend entries that say what the event lines are, with their robots and times."""
    hs: list[Any] = []
    if data.ground_truth is None:
        hs.append(Line2D([], [], color="none", label="fault onset: not known (no ground truth in the log: "
                         "a real robot, or an emulator in another process)"))
    elif not data.ground_truth["faults"]:
        hs.append(Line2D([], [], color="none", label="no fault injected (emulator ground truth)"))
    for f in data.onsets():
        what = {"loce": f"LOCE ζ = {f['zeta']:g}", "dead": "dead", "stuck": "stuck"}.get(f["kind"], f["kind"])
        hs.append(Line2D([], [], label=f"fault onset (ground truth): robot {f['robot']} {f['wheel']} motor "
                         f"{what} at {f['onset_s']:.2f} s", **MARKS["onset"]))
    det = data.decisions("detected")
    for e in det:
        hs.append(Line2D([], [], label=f"fault detected: robot {e.get('robot')} at {e['t']:.2f} s",
                         **MARKS["detected"]))
    if not det:
        hs.append(Line2D([], [], color="none", label="no fault detected"))
    for e in data.decisions("excluded"):
        hs.append(Line2D([], [], label=f"excluded: robot {e.get('robot')} at {e['t']:.2f} s",
                         **MARKS["excluded"]))
    return hs


def _row_note(ax: Any, data: FigureData, robot: int) -> None:
    """Top right of a robot's row: its onset, detection and the latency between them."""
    onset = data.onsets(robot)
    det = data.decisions("detected", robot)
    parts = []
    if onset:
        parts.append(f"onset {onset[0]['onset_s']:.2f} s")
    if det:
        lat = f" ({det[0]['t'] - onset[0]['onset_s']:+.2f} s)" if onset else ""
        parts.append(f"detected {det[0]['t']:.2f} s{lat}")
    elif onset:
        parts.append("not detected")
    if parts:
        ax.text(0.995, 0.95, ", ".join(parts), transform=ax.transAxes, ha="right", va="top", fontsize=8,
                bbox={"boxstyle": "round,pad=0.2", "fc": "white", "ec": "0.7", "alpha": 0.9}, zorder=10)


def _rows(data: FigureData, title: str, ylabel: str, draw: Callable[[Any, int], None],
          handles: list[Any], height: float = 2.1, top_in: float = 0.45, ncol: int = 3) -> Figure:
    """One row of axes per robot (its label in its colour), a legend of every line below them."""
    robots = data.robots
    handles = handles + _mark_handles(data)
    fig = _figure(10, height * len(robots), top_in, 0.55 + _legend_in(len(handles), ncol))
    axes = fig.subplots(len(robots), 1, sharex=True, squeeze=False)[:, 0]
    for ax, r in zip(axes, robots, strict=True):
        draw(ax, r)
        ax.set_ylabel(f"robot {r}\n{ylabel}", color=robot_colour(r))
        ax.grid(True, color="0.92", lw=0.6)
    axes[-1].set_xlabel("mission time t (s)")
    if data.duration_s:
        axes[-1].set_xlim(-0.01 * data.duration_s, data.duration_s)
    fig.suptitle(title, fontsize=11, y=1 - 0.1 / fig.get_figheight(), va="top")
    _figure_legend(fig, handles, ncol)
    return fig


def trajectories(data: FigureData) -> Figure:
    data.need("/estimate", "pose")
    robots = data.robots
    handles: list[Any] = [Line2D([], [], color=robot_colour(r), lw=1.3, label=f"robot {r}") for r in robots]
    handles += [Line2D([], [], color="0.5", lw=7, alpha=0.3, label="its reference (wide band)"),
                Line2D([], [], ls="none", marker="o", mfc="white", mec="0.3",
                       label=f"every {TIME_MARK_S:g} s (closer marks: slower)")]
    if data.onsets():
        handles.append(Line2D([], [], ls="none", marker="*", color="black", ms=11,
                              label="fault onset (ground truth)"))
    elif data.ground_truth is None:
        handles.append(Line2D([], [], color="none", label="onset not known (no ground truth in the log)"))
    if data.decisions("detected"):
        handles.append(Line2D([], [], ls="none", marker="X", color="red", ms=8, label="fault detected"))
    if data.decisions("excluded"):
        handles.append(Line2D([], [], ls="none", marker="s", color=MARKS["excluded"]["color"], ms=8,
                              label="excluded"))
    xs = np.concatenate([data.est[r]["x"] for r in robots])
    ys = np.concatenate([data.est[r]["y"] for r in robots])
    span_x = max(float(np.nanmax(xs) - np.nanmin(xs)), 0.5) + 0.4
    span_y = max(float(np.nanmax(ys) - np.nanmin(ys)), 0.2) + 0.5
    axes_h = min(7.0, max(2.2, 8.6 * span_y / span_x))  # equal scales on both axes
    fig = _figure(10, axes_h, 0.45, 0.55 + _legend_in(len(handles), 4))
    ax = fig.add_subplot()
    top = max(robots, key=lambda r: float(np.nanmean(data.est[r]["y"])))
    for r in robots:
        e, c = data.est[r], robot_colour(r)
        ok = np.isfinite(e["rx"])
        ax.plot(e["rx"][ok], e["ry"][ok], color=c, lw=7, alpha=0.22, solid_capstyle="butt", zorder=1,
                gid=f"reference-{r}")
        ax.plot(e["x"], e["y"], color=c, lw=1.3, zorder=3, gid=f"estimate-{r}")
        t = e["t"]
        marks = np.arange(np.ceil(t[0] / TIME_MARK_S) * TIME_MARK_S, t[-1] + 1e-9, TIME_MARK_S)
        k = np.clip(np.searchsorted(t, marks - 1e-9), 0, len(t) - 1)
        ax.plot(e["x"][k], e["y"][k], ls="none", marker="o", ms=5, mfc="white", mec=c, mew=1.3, zorder=4,
                gid=f"time-marks-{r}")
        if r == top:
            for tm, i in zip(marks, k, strict=True):
                ax.annotate(f"{tm:g} s", (e["x"][i], e["y"][i]), xytext=(0, 7), textcoords="offset points",
                            ha="center", fontsize=7.5)
        for f in data.onsets(r):
            i = min(int(np.searchsorted(t, f["onset_s"])), len(t) - 1)
            ax.plot(e["x"][i], e["y"][i], marker="*", color=MARKS["onset"]["color"], ms=13, ls="none",
                    zorder=6, gid="onset")
        for kind, marker in (("detected", "X"), ("excluded", "s")):
            for ev in data.decisions(kind, r):
                i = min(int(np.searchsorted(t, ev["t"])), len(t) - 1)
                ax.plot(e["x"][i], e["y"][i], marker=marker, color=MARKS[kind]["color"], ms=9, ls="none",
                        zorder=7, gid=kind)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    cx, cy = (np.nanmax(xs) + np.nanmin(xs)) / 2, (np.nanmax(ys) + np.nanmin(ys)) / 2
    ax.set_xlim(cx - span_x / 2, cx + span_x / 2)
    ax.set_ylim(cy - span_y / 2, cy + span_y / 2)
    ax.set_aspect("equal", adjustable="box")
    ax.grid(True, color="0.92", lw=0.6)
    _figure_legend(fig, handles, 4)
    fig.suptitle("Team trajectories: estimated pose (line) on its reference (band), a mark every "
                 f"{TIME_MARK_S:g} s", fontsize=11, y=1 - 0.1 / fig.get_figheight(), va="top")
    return fig


def probabilities(data: FigureData) -> Figure:
    data.need("/estimate", "p")
    det_line = 1.0 - data.detect_probability

    def draw(ax: Any, r: int) -> None:
        e = data.est[r]
        for (_label, colour), key in zip(HYPOTHESES, ("p0", "pR", "pL"), strict=True):
            ax.plot(e["t"], e[key], color=colour, lw=1.8 if key == "p0" else 1.3, gid=f"{key}-{r}")
        ax.axhline(det_line, color="0.4", ls=":", lw=1.0, gid="detect-threshold")
        _vlines(ax, data, r)
        _row_note(ax, data, r)
        ax.set_ylim(-0.05, 1.05)
        span = _zoom_span(data, r)
        if span is not None:  # onset and detection are tenths of a second apart: zoom in on them
            z = ax.inset_axes((0.6, 0.2, 0.37, 0.52))
            sel = (e["t"] >= span[0]) & (e["t"] <= span[1])
            for (_label, colour), key in zip(HYPOTHESES, ("p0", "pR", "pL"), strict=True):
                z.plot(e["t"][sel], e[key][sel], color=colour, lw=1.5)
            z.axhline(det_line, color="0.4", ls=":", lw=1.0)
            _vlines(z, data, r)
            z.set_xlim(*span)
            z.set_ylim(-0.05, 1.05)
            z.set_yticks([0, 1])
            z.tick_params(labelsize=7)
            z.set_title("zoom", fontsize=7, pad=2)
            z.set_gid(f"zoom-{r}")

    handles: list[Any] = [Line2D([], [], color=c, lw=1.6, label=lab) for lab, c in HYPOTHESES]
    handles.append(Line2D([], [], color="0.4", ls=":", label=f"detection threshold: σ0 ≤ 1 − "
                          f"{data.detect_probability:g} (P(fault) ≥ {data.detect_probability:g})"))
    return _rows(data, "Fault hypothesis probabilities per robot: σ0 falls and σR or σL rises when a motor "
                 "fails", "probability", draw, handles)


def _zoom_span(data: FigureData, robot: int) -> tuple[float, float] | None:
    """From half a second before the robot's first onset or detection to a second after both."""
    onset = [f["onset_s"] for f in data.onsets(robot)][:1]
    times = onset + [e["t"] for e in data.decisions("detected", robot)][:1]
    if not times:
        return None
    return min(times) - 0.5, max(times) + 1.0


def _true_zeta(data: FigureData, robot: int, t: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """The ground truth ζ(t) of each faulty wheel of ``robot`` (loce and dead), at times t."""
    out = []
    for f in data.onsets(robot):
        if f["zeta"] is None:
            continue
        if f["ramp_s"] > 0:  # incipient: ζ grows linearly over the ramp
            z = f["zeta"] * np.clip((t - f["onset_s"]) / f["ramp_s"], 0.0, 1.0)
        else:  # abrupt: ζ from the onset on
            z = np.where(t >= f["onset_s"], f["zeta"], 0.0)
        if f["end_s"] is not None:
            z[t >= float(f["end_s"])] = 0.0
        out.append((f["wheel"], z))
    return out


def theta_zeta(data: FigureData) -> Figure:
    data.need("/estimate", "theta_hat")
    def draw(ax: Any, r: int) -> None:
        e = data.est[r]
        t = e["t"]
        ax.plot(t, e["thR"], color=WHEEL["right"], lw=0.9, gid=f"thetaR-{r}")
        ax.plot(t, e["thL"], color=WHEEL["left"], lw=0.9, gid=f"thetaL-{r}")
        ax.axhline(data.severe_threshold, color="0.5", ls=":", lw=1.0, gid="severe-threshold")
        # ζ̂ only where a wheel is isolated, and frozen at exclusion: what summary.json's zeta_hat says
        excluded = np.flatnonzero(e["excl"] > 0)
        live = np.ones(len(t), bool) if not len(excluded) else np.arange(len(t)) <= excluded[0]
        for code, wheel in ((1.0, "right"), (2.0, "left")):
            sel = (e["iso"] == code) & live
            if sel.any():
                z = np.where(sel, e["zeta"], np.nan)
                ax.plot(t, z, color=WHEEL_REFERENCE[wheel], lw=2.4, gid=f"zeta-{r}")
        if not (e["iso"] > 0).any():
            ax.text(0.01, 0.08, "ζ̂ not estimated: no fault isolated (summary.json: zeta_hat null)",
                    transform=ax.transAxes, fontsize=8, color="0.3")
        for _wheel, z in _true_zeta(data, r, t):
            ax.plot(t, z, color="black", lw=1.0, zorder=4, gid=f"true-zeta-{r}")  # over ζ̂
        _vlines(ax, data, r)
        _row_note(ax, data, r)
        ax.set_ylim(-0.05, 1.2)

    handles: list[Any] = [
        Line2D([], [], color=WHEEL["right"], lw=0.9, label="θ̂R right wheel effectiveness (1 = healthy)"),
        Line2D([], [], color=WHEEL["left"], lw=0.9, label="θ̂L left wheel effectiveness"),
        Line2D([], [], color=WHEEL_REFERENCE["right"], lw=2.4, label="ζ̂ = 1 − θ̂ of the isolated wheel "
               "(right: dark blue, left: dark orange)"),
        Line2D([], [], color="black", lw=1.0, label="true ζ (ground truth)"),
        Line2D([], [], color="0.5", ls=":", label=f"ζ = {data.severe_threshold:g}: above it severe (robot "
               "excluded)"),
    ]
    return _rows(data, "Estimated wheel effectiveness θ̂ and loss of control effectiveness (LOCE) ζ̂",
                 "θ̂, ζ̂", draw, handles, ncol=2)


def wheel_speeds(data: FigureData) -> Figure:
    def draw(ax: Any, r: int) -> None:
        m = data.meas.get(r)
        if m is not None and len(m["t"]):
            ax.plot(m["t"], m["wR"], color=WHEEL["right"], lw=0.6, alpha=0.55, gid=f"omegaR-{r}")
            ax.plot(m["t"], m["wL"], color=WHEEL["left"], lw=0.6, alpha=0.55, gid=f"omegaL-{r}")
        e = data.est[r]
        # ωR's reference wider, under ωL's: equal references (driving straight) show as one line
        # edged in the other's colour
        ax.plot(e["t"], e["wR"], color=WHEEL_REFERENCE["right"], lw=2.6, gid=f"omegaR-ref-{r}")
        ax.plot(e["t"], e["wL"], color=WHEEL_REFERENCE["left"], lw=1.0, gid=f"omegaL-ref-{r}")
        _vlines(ax, data, None)  # the whole team reconfigures at a robot's detection

    handles: list[Any] = [
        Line2D([], [], color=WHEEL["right"], lw=0.8, alpha=0.6, label="ωR measured"),
        Line2D([], [], color=WHEEL["left"], lw=0.8, alpha=0.6, label="ωL measured"),
        Line2D([], [], color=WHEEL_REFERENCE["right"], lw=2.6, label="ωR reference (wide)"),
        Line2D([], [], color=WHEEL_REFERENCE["left"], lw=1.0, label="ωL reference"),
    ]
    return _rows(data, "Wheel speeds and their references: the whole team slows to the faulty robot's "
                 "capability\n(each row marks every robot's onset and detection)", "rad/s", draw, handles,
                 top_in=0.65)


def formation_max(data: FigureData) -> tuple[float, float]:
    """The formation error's (rms, max) in m over what the summary counts: after its settling time."""
    t, fe = data.team["t"], data.team["fe"]
    kept = fe[t >= data.settling_s - 1e-9] if len(t) else fe
    if not len(kept):
        return 0.0, 0.0
    return float(np.sqrt(np.mean(kept**2))), float(np.max(kept))


def _rates(t: np.ndarray, counts: np.ndarray, bin_s: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Per-``bin_s`` increments of a cumulative counter sampled at t: (bin ends, increments / s)."""
    if len(t) < 2:
        return np.array([]), np.array([])
    edges = np.arange(np.floor(t[0] / bin_s) * bin_s, t[-1] + bin_s, bin_s)
    at = np.interp(edges, t, counts, left=counts[0], right=counts[-1])
    return edges[1:], np.maximum(np.diff(at), 0.0) / bin_s


_LINK_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def formation_link(data: FigureData) -> Figure:
    t, fe = data.team["t"], data.team["fe"]
    settle = data.settling_s
    rms, peak = formation_max(data)
    stated = ""
    if data.summary_team is not None and "formation_error_max_m" in data.summary_team:
        stated = (f" = summary.json's {data.summary_team['formation_error_max_m'] * 1e3:.1f} mm "
                  f"(rms {data.summary_team['formation_error_rms_m'] * 1e3:.1f} mm)")
    else:
        stated = f" (rms {rms * 1e3:.1f} mm; no summary in the log)"
    handles: list[Any] = [Patch(label=f"first {settle:g} s: settling, left out of summary.json's formation "
                                f"error", **SETTLING),
                          Line2D([], [], color="0.4", ls=":", label=f"max after the first {settle:g} s: "
                                 f"{peak * 1e3:.1f} mm{stated}")]
    handles += _mark_handles(data)
    fig = _figure(10, 5.6, 0.45, 0.55 + _legend_in(len(handles), 2))
    fig.subplots_adjust(hspace=0.08)
    a1, a2 = fig.subplots(2, 1, sharex=True, height_ratios=(3, 2))
    a1.axvspan(0.0, settle, gid="settling", zorder=0, **SETTLING)
    a1.plot(t, fe * 1e3, color="0.15", lw=0.9, gid="formation-error")
    a1.axhline(peak * 1e3, color="0.4", ls=":", lw=1.0, gid="formation-max")
    a1.set_ylabel("formation error (mm)\nmax over member pairs")
    _vlines(a1, data, None)
    a1.grid(True, color="0.92", lw=0.6)
    # the radio: losses and retries per second, per robot; totals in the legend
    top = 1.0
    for i, (r, c) in enumerate(sorted(data.link.items())):
        col, mk = robot_colour(r), _LINK_MARKERS[i % len(_LINK_MARKERS)]
        if not len(c["t"]):
            continue
        tb, lost = _rates(c["t"], c["lost"])
        _, retries = _rates(c["t"], c["retries"])
        n = len(data.link)
        # markers staggered between robots: lines on top of each other stay told apart
        every = (i * max(1, len(tb) // (4 * n)), max(1, len(tb) // 4))
        sent, acked = c["sent"][-1] - c["sent"][0], c["acked"][-1] - c["acked"][0]
        pct = 100.0 * acked / sent if sent > 0 else float("nan")
        a2.step(tb, lost, where="pre", color=col, lw=1.4, marker=mk, markevery=every, ms=6, gid=f"lost-{r}",
                label=f"robot {r}: {pct:.1f} % delivered, {c['lost'][-1] - c['lost'][0]:.0f} lost, "
                      f"{c['retries'][-1] - c['retries'][0]:.0f} retries of {sent:.0f}")
        a2.step(tb, retries, where="pre", color=col, lw=0.9, ls=":", gid=f"retries-{r}")
        top = max(top, float(np.max(lost, initial=0.0)), float(np.max(retries, initial=0.0)))
    a2.set_ylim(-0.05 * top, 1.15 * top)
    quiet = all(len(c["t"]) and c["lost"][-1] == c["lost"][0] and c["retries"][-1] == c["retries"][0]
                for c in data.link.values())
    if data.link and quiet:
        a2.text(0.02, 0.5, "no transmission lost, none retried", transform=a2.transAxes, fontsize=9,
                color="0.3", va="center", gid="radio-quiet")
    elif not data.link:
        a2.text(0.02, 0.5, "no LINK_STATS in the log", transform=a2.transAxes, fontsize=9, color="0.3",
                va="center", gid="radio-none")
    a2.set_ylabel("radio, per second\nlost (solid), retries (dotted)")
    a2.set_xlabel("mission time t (s)")
    a2.grid(True, color="0.92", lw=0.6)
    if data.link:
        a2.legend(fontsize=8, loc="upper right", title="transmissions (LINK_STATS)", title_fontsize=8)
    if data.duration_s:
        a2.set_xlim(-0.01 * data.duration_s, data.duration_s)
    _figure_legend(fig, handles, 2)
    fig.suptitle("Formation error, and what the radio lost", fontsize=11, y=1 - 0.1 / fig.get_figheight(),
                 va="top")
    return fig


DRAW: dict[str, Callable[[FigureData], Figure]] = {
    "trajectories": trajectories,
    "probabilities": probabilities,
    "theta_zeta": theta_zeta,
    "wheel_speeds": wheel_speeds,
    "formation_link": formation_link,
    "separation": separation_from_data,  # host/plots_separation.py (docs/safety.md §6)
}
