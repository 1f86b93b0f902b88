"""host/plots_consistency.py: the consistency figure from synthetic /consistency records."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import matplotlib.image as mpimg
import numpy as np
import pytest

from host.plots_consistency import _decision_window, collect, plot_consistency, plot_consistency_log
from host.runtime.runlog import RunLogWriter

R = [0.005**2, 0.005**2, 0.01**2, 0.04, 0.04, 1e-6]  # the 6 R variances (x, y, φ, ωR, ωL, gz)


Record = tuple[str, float, dict[str, Any]]


def synthetic(seed: int = 3, duration: float = 30.0, onset: float = 20.0) -> list[Record]:
    """4 robots, 100 Hz; robot 2's right wheel loses effectiveness at ``onset``: its fault-free and
    left filters' NIS grow, the right filter's stays χ²; robot 4 has no pose (dof 3, NaN pose)."""
    rng = np.random.default_rng(seed)
    out: list[Record] = [
        ("/config", 0.0, {"lab": {"controller": {"estimator": {"hypothesis": {"detect_probability": 0.9}}}}})]
    p2 = np.array([0.98, 0.01, 0.01])
    for k in range(int(duration * 100)):
        t = round(k * 0.01, 2)
        robots = {}
        for rid in (1, 2, 3, 4):
            mask = np.ones(6, bool) if rid != 4 else np.array([False, False, False, True, True, True])
            inn = rng.standard_normal(6) * np.sqrt(R) + 0.2 * rng.standard_normal((3, 6)) * np.sqrt(R)
            if rid == 2 and t >= onset:
                inn[0, 3] += 0.6 * (1 - math.exp(-(t - onset) / 0.05))  # ωR slower than the healthy model
                inn[2, 3] += 0.6
            inn[:, ~mask] = np.nan
            nis = np.nansum(inn**2 / np.array(R), axis=1)
            innovation = [[None if math.isnan(v) else float(v) for v in row] for row in inn]
            robots[str(rid)] = {"nis": nis.tolist(), "innovation": innovation, "dof": int(mask.sum()), "r": R}
        if k % 7 == 3:
            del robots["3"]  # a robot not measured this tick
        out.append(("/consistency", t, {"k": k, "robots": robots}))
        for rid in (1, 2, 3, 4):
            p = [0.98, 0.01, 0.01]
            if rid == 2:
                lik = np.exp(-0.5 * np.array(robots["2"]["nis"]) + 0.5 * min(robots["2"]["nis"]))
                p2 = np.maximum(p2 * lik / (p2 * lik).sum(), 1e-3)
                p2 = p2 / p2.sum()
                p = p2.tolist()
            out.append(("/estimate", t, {"robot": rid, "p": p}))
        if rid == 4 and abs(t - (onset + 0.04)) < 1e-9:
            out.append(("/event", t, {"t": t, "kind": "detected", "robot": 2, "text": "robot 2: detected"}))
        if abs(t - (onset + 0.08)) < 1e-9:
            out.append(("/event", t, {"t": t, "kind": "isolated", "robot": 2,
                                      "text": "robot 2: right motor, zeta = 0.4"}))
    return out


def test_collect_groups_records_per_robot() -> None:
    recs = synthetic(duration=2.0, onset=1.0)
    data = collect(recs)
    assert sorted(data["series"]) == [1, 2, 3, 4]
    _, nis, inn, dof, r = data["series"][4].arrays()
    assert nis.shape == (200, 3) and inn.shape == (200, 3, 6) and r.shape == (200, 6)
    assert set(dof.tolist()) == {3.0} and np.isnan(inn[:, :, :3]).all()
    assert len(data["series"][3].t) < 200  # the ticks robot 3 was not measured are absent
    assert data["detect_probability"] == 0.9
    assert [e["kind"] for e in data["events"]] == ["detected", "isolated"]


def test_decision_window_prefers_the_robot_then_the_team() -> None:
    events = [{"t": 20.04, "kind": "detected", "robot": 2}, {"t": 25.0, "kind": "isolated", "robot": 3},
              {"t": 1.0, "kind": "nack", "robot": None}]
    t = np.arange(0, 30, 0.01)
    assert _decision_window(2, events, t) == pytest.approx((19.04, 21.54))
    assert _decision_window(3, events, t) == pytest.approx((24.0, 26.5))
    assert _decision_window(1, events, t) == pytest.approx((19.04, 21.54))  # the team's first decision
    assert _decision_window(1, [], t) == pytest.approx((0.0, 29.99))


def test_figure_from_synthetic_records(tmp_path: Path) -> None:
    out = plot_consistency(synthetic(duration=8.0, onset=5.0), tmp_path / "sub" / "consistency.png")
    assert out == tmp_path / "sub" / "consistency.png"
    img = mpimg.imread(out)
    assert img.shape[0] > 1000 and img.shape[1] > 1800  # 4 robot rows of 4 panels
    assert img.std() > 0.05  # not a blank canvas
    assert not list(tmp_path.glob("sub/*.tmp.png"))  # written atomically


def test_no_consistency_records_no_figure(tmp_path: Path) -> None:
    recs = [r for r in synthetic(duration=1.0) if r[0] != "/consistency"]
    assert plot_consistency(recs, tmp_path / "c.png") is None
    assert not (tmp_path / "c.png").exists()


def test_from_a_run_log(tmp_path: Path) -> None:
    log = tmp_path / "log.mcap"
    w = RunLogWriter(log)
    for topic, t, rec in synthetic(duration=3.0, onset=2.0):
        w.write(topic, t, rec)
    w.close()
    out = plot_consistency_log(log, tmp_path)
    assert out == tmp_path / "consistency.png" and out.stat().st_size > 10_000
