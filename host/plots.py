"""``daftc plot LOG``: the paper's figures from a run log, as PNG files.

    trajectories.png    team trajectories (estimated) and references, fault and exclusion marked
    probabilities.png   hypothesis probabilities σ_0, σ_R, σ_L per robot
    theta_zeta.png      θ̂_R, θ̂_L and ζ̂ per robot
    wheel_speeds.png    measured wheel speeds and their references, before and after reconfiguration
    formation_link.png  formation error, and per-robot radio delivery from LINK_STATS

The whole log is read (every CRC checked) before anything is drawn: a damaged log raises
:class:`~host.runtime.runlog.RunLogCorruptError`, and a log with nothing to draw (no
``/estimate`` record: an empty or header-only log) raises :class:`PlotError`, both before
a file is written.  A log cut short is drawn as far as it goes (:attr:`PlotResult.log_end`
says where it ends).  A figure that cannot be drawn from the records is skipped and named in
:attr:`PlotResult.failed` with the reason; the others are still written.

Every PNG is written atomically: into a temporary file beside it, then ``os.replace``, so a
crash (or a failing figure) never leaves a half-written PNG, nor spoils an older one.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from host.errors import HostError
from host.plots_consistency import consistency_figure
from host.runtime.runlog import RunLogReader

FIGURES = ("trajectories", "probabilities", "theta_zeta", "wheel_speeds", "formation_link", "consistency")
# what a figure's drawing raises on records that lack what it draws
_DRAW_ERRORS = (KeyError, IndexError, TypeError, ValueError)


class PlotError(HostError):
    """Nothing can be drawn from the log (no estimates in it, records not what daftc writes,
    an output directory that cannot be created)."""


@dataclass
class PlotResult:
    """What :func:`plot_log` did: the PNGs written, the figures it could not draw and why."""

    written: list[Path] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)  # figure name -> why it was not drawn
    complete: bool = True  # the log was finished (not cut short)
    log_end: str = ""  # how the log ends (RunLogReader.describe_end)
    last_time_s: float | None = None  # the log time of its last record

    @property
    def ok(self) -> bool:
        """Every figure written, from a complete log: what ``daftc plot`` exits 0 for."""
        return self.complete and not self.failed


def _load(path: str | Path, reader: Iterable[tuple[str, float, dict[str, Any]]]) -> dict[str, Any]:
    est: dict[int, list[tuple[float, dict[str, Any]]]] = defaultdict(list)
    meas: dict[int, list[tuple[float, list[float]]]] = defaultdict(list)
    team: list[tuple[float, float]] = []
    link: dict[int, list[tuple[float, float]]] = defaultdict(list)
    events: list[dict[str, Any]] = []
    consistency: list[tuple[str, float, dict[str, Any]]] = []  # what host/plots_consistency.py reads
    for topic, t, rec in reader:
        if topic in ("/consistency", "/estimate", "/event", "/config"):
            consistency.append((topic, t, rec))
        try:
            if topic == "/estimate":
                if rec["measured"] or est[int(rec["robot"])]:  # from the first measurement on
                    est[int(rec["robot"])].append((t, rec))
            elif topic == "/measurement":
                for r, v in rec["m"].items():
                    if v is not None:
                        meas[int(r)].append((t, v))
            elif topic == "/team":
                team.append((t, float(rec["formation_error"])))
            elif topic == "/link_stats":
                if rec["sent"]:
                    link[int(rec["robot"])].append((t, rec["acked"] / rec["sent"]))
            elif topic == "/event":
                if not isinstance(rec.get("kind"), str) or not isinstance(rec.get("t"), int | float):
                    raise ValueError("an event needs a 'kind' and a time 't'")
                events.append(rec)
        except (KeyError, TypeError, ValueError, AttributeError, ZeroDivisionError) as exc:
            raise PlotError(
                f"{path}: the {topic} record at log time {t:.3f} s is not what daftc writes ({exc!r})"
            ) from exc
    return {"est": est, "meas": meas, "team": team, "link": link, "events": events,
            "consistency": consistency}


def _marks(ax: Any, events: list[dict[str, Any]]) -> None:
    for ev in events:
        if ev["kind"] in ("detected", "excluded"):
            ax.axvline(ev["t"], color="red" if ev["kind"] == "detected" else "black", ls="--", lw=0.8)


def _trajectories(data: dict[str, Any]) -> Figure:
    est, events = data["est"], data["events"]
    fig, ax = plt.subplots(figsize=(9, 5))
    for r in sorted(est):
        xs = [rec["pose"][0] for _, rec in est[r]]
        ys = [rec["pose"][1] for _, rec in est[r]]
        line = ax.plot(xs, ys, label=f"robot {r}")[0]
        refs = [rec["reference"] for _, rec in est[r] if rec.get("reference")]
        if refs:
            ax.plot([p[0] for p in refs], [p[1] for p in refs], ls=":", color=line.get_color(), lw=0.8)
        for ev in events:
            if ev.get("robot") == r and ev["kind"] in ("detected", "excluded") and est[r]:
                k = min(range(len(est[r])), key=lambda i: abs(est[r][i][0] - ev["t"]))
                ax.plot(xs[k], ys[k], marker="x" if ev["kind"] == "detected" else "s", color="red", ms=9)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Team trajectories (solid: estimated, dotted: reference;\n"
                 "x: fault detected, square: excluded)")
    ax.axis("equal")
    ax.legend()
    return fig


def _per_robot(data: dict[str, Any], title: str, draw: Callable[[Any, int], None],
               legend: dict[str, Any]) -> Figure:
    """One row of axes per robot, drawn by ``draw(ax, robot)``."""
    robots = sorted(data["est"])
    fig, axes = plt.subplots(len(robots), 1, figsize=(9, 2.2 * len(robots)), sharex=True, squeeze=False)
    for ax, r in zip(axes[:, 0], robots, strict=True):
        draw(ax, r)
    axes[0, 0].legend(**legend)
    axes[-1, 0].set_xlabel("t (s)")
    fig.suptitle(title)
    return fig


def _probabilities(data: dict[str, Any]) -> Figure:
    est, events = data["est"], data["events"]

    def draw(ax: Any, r: int) -> None:
        ts = [t for t, _ in est[r]]
        for j, label in enumerate(("σ0 fault-free", "σR right", "σL left")):
            ax.plot(ts, [rec["p"][j] for _, rec in est[r]], label=label)
        _marks(ax, [e for e in events if e.get("robot") == r])
        ax.set_ylabel(f"robot {r}")
        ax.set_ylim(-0.05, 1.05)

    return _per_robot(data, "Fault hypothesis probabilities", draw, {"loc": "center left", "ncol": 3})


def _theta_zeta(data: dict[str, Any]) -> Figure:
    est = data["est"]

    def draw(ax: Any, r: int) -> None:
        ts = [t for t, _ in est[r]]
        ax.plot(ts, [rec["theta_hat"][0] for _, rec in est[r]], label="θ̂R (right filter)")
        ax.plot(ts, [rec["theta_hat"][1] for _, rec in est[r]], label="θ̂L (left filter)")
        ax.plot(ts, [rec["zeta"] for _, rec in est[r]], label="ζ̂ (isolated filter)", lw=2)
        ax.axhline(0.65, color="grey", ls=":", lw=0.8)
        ax.set_ylabel(f"robot {r}")
        ax.set_ylim(-0.05, 1.25)

    return _per_robot(data, "Estimated effectiveness θ̂ and LOCE factor ζ̂ (dotted: severe threshold 0.65)",
                      draw, {"loc": "center left", "ncol": 3})


def _wheel_speeds(data: dict[str, Any]) -> Figure:
    est, events = data["est"], data["events"]

    def draw(ax: Any, r: int) -> None:
        m = data["meas"].get(r, [])
        ax.plot([t for t, _ in m], [v[3] for _, v in m], label="ωR measured", lw=0.8)
        ax.plot([t for t, _ in m], [v[4] for _, v in m], label="ωL measured", lw=0.8)
        refs = [(t, rec["wheel_reference"]) for t, rec in est[r] if rec.get("wheel_reference")]
        ax.plot([t for t, _ in refs], [w[0] for _, w in refs], ls="--", label="ωR reference")
        ax.plot([t for t, _ in refs], [w[1] for _, w in refs], ls="--", label="ωL reference")
        _marks(ax, events)
        ax.set_ylabel(f"robot {r} (rad/s)")

    return _per_robot(data, "Wheel speeds before and after reconfiguration (red: fault detected, "
                      "black: excluded)", draw, {"loc": "lower left", "ncol": 4, "fontsize": 8})


def _formation_link(data: dict[str, Any]) -> Figure:
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    a1.plot([t for t, _ in data["team"]], [e for _, e in data["team"]])
    a1.set_ylabel("formation error (m)")
    _marks(a1, data["events"])
    for r, pts in sorted(data["link"].items()):
        a2.plot([t for t, _ in pts], [100 * v for _, v in pts], label=f"robot {r}")
    a2.set_ylabel("radio delivered (%)")
    a2.set_xlabel("t (s)")
    if data["link"]:
        a2.legend()
    fig.suptitle("Formation error (max over member pairs) and link statistics")
    return fig


def _consistency(data: dict[str, Any]) -> Figure:
    fig = consistency_figure(data["consistency"])  # host/plots_consistency.py
    if fig is None:
        raise ValueError("the log holds no /consistency record (written by daftc since the fusion horizon)")
    return fig


_DRAW: dict[str, Callable[[dict[str, Any]], Figure]] = {
    "trajectories": _trajectories,
    "probabilities": _probabilities,
    "theta_zeta": _theta_zeta,
    "wheel_speeds": _wheel_speeds,
    "formation_link": _formation_link,
    "consistency": _consistency,
}


def save_figure(fig: Figure, path: Path) -> None:
    """Write ``fig`` as a PNG at ``path`` atomically: a temporary file beside it, synced, then
    renamed over ``path``; on any failure the temporary file is removed and ``path`` is untouched."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".png.part")
    try:
        with os.fdopen(fd, "wb") as f:
            fig.savefig(f, format="png", dpi=110)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def plot_log(path: str | Path, out_dir: str | Path) -> PlotResult:
    """Write the figures of :data:`FIGURES` for the log at ``path`` into ``out_dir``."""
    reader = RunLogReader(path)
    data = load_records(path, reader)
    result = PlotResult(complete=reader.finished, log_end=reader.describe_end(),
                        last_time_s=reader.last_time_s)
    return draw_figures(path, data, out_dir, result)


def load_records(path: str | Path, records: Iterable[tuple[str, float, dict[str, Any]]]) -> dict[str, Any]:
    """What the figures draw, from records ``(topic, log time s, record)`` in log order, exactly as
    :class:`RunLogReader` yields them (``path`` names the log in errors).  Raises :class:`PlotError`
    for a record that is not what daftc writes."""
    return _load(path, records)


def draw_figures(path: str | Path, data: dict[str, Any], out_dir: str | Path, result: PlotResult,
                 names: Sequence[str] = FIGURES) -> PlotResult:
    """Draw the figures ``names`` (of :data:`FIGURES`) from :func:`load_records`' ``data`` into
    ``out_dir``, adding to ``result`` what was written and what failed; returns ``result``.
    Raises :class:`PlotError` when there is nothing to plot or ``out_dir`` cannot be created."""
    if not any(data["est"].values()):
        raise PlotError(
            f"{path}: nothing to plot, no figure written: the log holds no /estimate record of a "
            f"measured robot; {result.log_end}"
        )
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise PlotError(f"{out}: cannot create the output directory: {exc}") from exc
    for name in names:
        try:
            fig = _DRAW[name](data)
        except _DRAW_ERRORS as exc:
            result.failed[name] = f"the records lack what it draws ({type(exc).__name__}: {exc})"
            plt.close("all")
            continue
        p = out / f"{name}.png"
        try:
            fig.tight_layout()
            save_figure(fig, p)
        except OSError as exc:
            result.failed[name] = f"cannot write {p}: {exc}"
            continue
        finally:
            plt.close(fig)
        result.written.append(p)
    return result
