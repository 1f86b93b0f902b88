"""``daftc plot LOG``: the paper's figures from a run log, as PNG files.

    trajectories.png    team trajectories (estimated) and references, fault and exclusion marked
    probabilities.png   hypothesis probabilities σ_0, σ_R, σ_L per robot
    theta_zeta.png      θ̂_R, θ̂_L and ζ̂ per robot
    wheel_speeds.png    measured wheel speeds and their references, before and after reconfiguration
    formation_link.png  formation error, and per-robot radio delivery from LINK_STATS
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from host.runtime.runlog import read_log

FIGURES = ("trajectories", "probabilities", "theta_zeta", "wheel_speeds", "formation_link")


def _load(path: str | Path) -> dict[str, Any]:
    est: dict[int, list[tuple[float, dict[str, Any]]]] = defaultdict(list)
    meas: dict[int, list[tuple[float, list[float]]]] = defaultdict(list)
    team: list[tuple[float, float]] = []
    link: dict[int, list[tuple[float, float]]] = defaultdict(list)
    events: list[dict[str, Any]] = []
    for topic, t, rec in read_log(path):
        if topic == "/estimate":
            if rec["measured"] or est[rec["robot"]]:  # from the first measurement on
                est[rec["robot"]].append((t, rec))
        elif topic == "/measurement":
            for r, v in rec["m"].items():
                if v is not None:
                    meas[int(r)].append((t, v))
        elif topic == "/team":
            team.append((t, rec["formation_error"]))
        elif topic == "/link_stats":
            if rec["sent"]:
                link[rec["robot"]].append((t, rec["acked"] / rec["sent"]))
        elif topic == "/event":
            events.append(rec)
    return {"est": est, "meas": meas, "team": team, "link": link, "events": events}


def _marks(ax: Any, events: list[dict[str, Any]]) -> None:
    for ev in events:
        if ev["kind"] in ("detected", "excluded"):
            ax.axvline(ev["t"], color="red" if ev["kind"] == "detected" else "black", ls="--", lw=0.8)


def plot_log(path: str | Path, out_dir: str | Path) -> list[Path]:
    """Write the figures of :data:`FIGURES` for the log at ``path`` into ``out_dir``."""
    data = _load(path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    est, events = data["est"], data["events"]
    robots = sorted(est)
    written: list[Path] = []

    def save(fig: Any, name: str) -> None:
        p = out / f"{name}.png"
        fig.tight_layout()
        fig.savefig(p, dpi=110)
        plt.close(fig)
        written.append(p)

    fig, ax = plt.subplots(figsize=(9, 5))
    for r in robots:
        xs = [rec["pose"][0] for _, rec in est[r]]
        ys = [rec["pose"][1] for _, rec in est[r]]
        line = ax.plot(xs, ys, label=f"robot {r}")[0]
        refs = [rec["reference"] for _, rec in est[r] if rec.get("reference")]
        if refs:
            ax.plot([p[0] for p in refs], [p[1] for p in refs], ls=":", color=line.get_color(), lw=0.8)
        for ev in events:
            if ev["robot"] == r and ev["kind"] in ("detected", "excluded"):
                k = min(range(len(est[r])), key=lambda i: abs(est[r][i][0] - ev["t"]))
                ax.plot(xs[k], ys[k], marker="x" if ev["kind"] == "detected" else "s", color="red", ms=9)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Team trajectories (solid: estimated, dotted: reference;\n"
                 "x: fault detected, square: excluded)")
    ax.axis("equal")
    ax.legend()
    save(fig, "trajectories")

    def per_robot(name: str, title: str, draw: Any, legend: dict[str, Any]) -> None:
        """One row of axes per robot, drawn by ``draw(ax, robot)``."""
        fig, axes = plt.subplots(len(robots), 1, figsize=(9, 2.2 * len(robots)), sharex=True, squeeze=False)
        for ax, r in zip(axes[:, 0], robots, strict=True):
            draw(ax, r)
        axes[0, 0].legend(**legend)
        axes[-1, 0].set_xlabel("t (s)")
        fig.suptitle(title)
        save(fig, name)

    def probabilities(ax: Any, r: int) -> None:
        ts = [t for t, _ in est[r]]
        for j, label in enumerate(("σ0 fault-free", "σR right", "σL left")):
            ax.plot(ts, [rec["p"][j] for _, rec in est[r]], label=label)
        _marks(ax, [e for e in events if e["robot"] == r])
        ax.set_ylabel(f"robot {r}")
        ax.set_ylim(-0.05, 1.05)

    def theta_zeta(ax: Any, r: int) -> None:
        ts = [t for t, _ in est[r]]
        ax.plot(ts, [rec["theta_hat"][0] for _, rec in est[r]], label="θ̂R (right filter)")
        ax.plot(ts, [rec["theta_hat"][1] for _, rec in est[r]], label="θ̂L (left filter)")
        ax.plot(ts, [rec["zeta"] for _, rec in est[r]], label="ζ̂ (isolated filter)", lw=2)
        ax.axhline(0.65, color="grey", ls=":", lw=0.8)
        ax.set_ylabel(f"robot {r}")
        ax.set_ylim(-0.05, 1.25)

    def wheel_speeds(ax: Any, r: int) -> None:
        m = data["meas"].get(r, [])
        ax.plot([t for t, _ in m], [v[3] for _, v in m], label="ωR measured", lw=0.8)
        ax.plot([t for t, _ in m], [v[4] for _, v in m], label="ωL measured", lw=0.8)
        refs = [(t, rec["wheel_reference"]) for t, rec in est[r] if rec.get("wheel_reference")]
        ax.plot([t for t, _ in refs], [w[0] for _, w in refs], ls="--", label="ωR reference")
        ax.plot([t for t, _ in refs], [w[1] for _, w in refs], ls="--", label="ωL reference")
        _marks(ax, events)
        ax.set_ylabel(f"robot {r} (rad/s)")

    per_robot("probabilities", "Fault hypothesis probabilities", probabilities,
              {"loc": "center left", "ncol": 3})
    per_robot("theta_zeta", "Estimated effectiveness θ̂ and LOCE factor ζ̂ (dotted: severe threshold 0.65)",
              theta_zeta, {"loc": "center left", "ncol": 3})
    per_robot("wheel_speeds", "Wheel speeds before and after reconfiguration (red: fault detected, "
              "black: excluded)", wheel_speeds, {"loc": "lower left", "ncol": 4, "fontsize": 8})

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    a1.plot([t for t, _ in data["team"]], [e for _, e in data["team"]])
    a1.set_ylabel("formation error (m)")
    _marks(a1, events)
    for r, pts in sorted(data["link"].items()):
        a2.plot([t for t, _ in pts], [100 * v for _, v in pts], label=f"robot {r}")
    a2.set_ylabel("radio delivered (%)")
    a2.set_xlabel("t (s)")
    if data["link"]:
        a2.legend()
    fig.suptitle("Formation error (max over member pairs) and link statistics")
    save(fig, "formation_link")
    return written
