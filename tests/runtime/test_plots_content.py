"""What the figures show, checked from the data they are drawn from (the artists' gids, positions,
colours), not from pixels: the fault's onset where the ground truth puts it and nowhere without
one, detection apart from onset, no ζ̂ for a robot the summary has none for, the settling second
the summary leaves out, one colour per robot."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from host.plots import (
    FIGURES,
    FigurePool,
    PlotError,
    PlotResult,
    _drawer,
    draw_figures,
    load_records,
    plot_data,
)
from host.plots_data import SETTLING_S, FigureData
from host.plots_figures import TIME_MARK_S, formation_max
from host.plots_style import MARKS, robot_colour

ONSET, DETECTED, ISOLATED, DURATION = 12.0, 12.3, 12.4, 30.0
TIME_FIGURES = ("probabilities", "theta_zeta", "wheel_speeds", "formation_link", "consistency")
Record = tuple[str, float, dict[str, Any]]


def records(ground_truth: bool = True, lost_per_tick: int = 0) -> list[Record]:
    """A 30 s mission of robots 1 and 2 at 20 Hz; robot 2's right motor loses 40 % at ONSET
    (mission time), detected at DETECTED, isolated at ISOLATED; the formation error peaks at
    12 mm at t = 0.1 (settling) and at 7 mm after the fault."""
    out: list[Record] = [("/config", 0.0, {"duration_s": DURATION, "lab": {"controller": {"estimator": {
        "hypothesis": {"detect_probability": 0.9}, "severity": {"severe_threshold": 0.65}}}}})]
    if ground_truth:
        out.append(("/ground_truth/faults", 0.0, {"source": "emulator", "scenario": "x", "faults": [
            {"robot": 2, "wheel": "right", "kind": "loce", "zeta": 0.4, "onset_s": ONSET,
             "at_s": ONSET + 0.02, "ramp_s": 0.0, "end_s": None, "duty": 0.0}]}))
    rng = np.random.default_rng(1)
    sent = dict.fromkeys((1, 2), 0)
    lost = dict.fromkeys((1, 2), 0)
    for k in range(int(DURATION * 20)):
        t = round(k * 0.05, 2)
        for r in (1, 2):
            faulty = r == 2 and t >= ISOLATED
            v = 0.2 if t < DETECTED else 0.12
            out.append(("/estimate", t, {
                "robot": r, "k": k, "measured": True,
                "p": [0.02, 0.97, 0.01] if faulty else [0.98, 0.01, 0.01],
                "theta_hat": [0.6 if faulty else 1.0, 1.0], "zeta": 0.4 if faulty else 0.0,
                "isolated": "right" if faulty else None, "excluded": False,
                "pose": [v * t, 0.5 * r, 0.0], "reference": [v * t, 0.5 * r], "wheel_reference": [5.0, 5.0]}))
            sent[r] += 1
            lost[r] += lost_per_tick if r == 1 else 0
            out.append(("/link_stats", t, {"robot": r, "sent": sent[r], "acked": sent[r] - lost[r],
                                           "lost": lost[r], "retries": 2 * lost[r]}))
        fe = 0.002 + 0.0005 * rng.random()
        fe = 0.012 if abs(t - 0.1) < 1e-9 else (0.007 if abs(t - 13.0) < 1e-9 else fe)
        out.append(("/team", t, {"k": k, "members": [1, 2], "formation_error": fe}))
        out.append(("/measurement", t, {"k": k, "m": {"1": [0, 0, 0, 5.0, 5.1], "2": [0, 0, 0, 4.9, 5.0]}}))
        out.append(("/consistency", t, {"k": k, "robots": {str(r): {
            "nis": [3.0, 3.0, 3.0], "innovation": [[0.001, -0.001, 0.002], [0, 0, 0], [0, 0, 0]], "dof": 3,
            "r": [2.5e-5, 2.5e-5, 1e-4]} for r in (1, 2)}}))
        if t == DETECTED:
            out.append(("/event", t, {"t": t, "kind": "detected", "robot": 2, "text": "detected"}))
        if t == ISOLATED:
            out.append(("/event", t, {"t": t, "kind": "isolated", "robot": 2, "text": "right motor"}))
    team = {"formation_error_rms_m": 0.0025, "formation_error_max_m": 0.007,
            "formation_error_from_s": SETTLING_S}
    out.append(("/summary", DURATION, {"team": team}))
    return out


def data_of(recs: list[Record]) -> FigureData:
    data = FigureData()
    for rec in recs:
        data.add(*rec)
    return data.finish()


@pytest.fixture(scope="module")
def truth() -> FigureData:
    return data_of(records())


@pytest.fixture(scope="module")
def no_truth() -> FigureData:
    return data_of(records(ground_truth=False))


def lines(fig: Figure, gid: str) -> list[Line2D]:
    return [a for a in fig.findobj(Line2D) if a.get_gid() == gid]


def style(line: Line2D) -> tuple[tuple[float, ...], str]:
    return to_rgba(line.get_color()), line.get_linestyle()


@pytest.mark.parametrize("name", TIME_FIGURES)
def test_onset_and_detection_drawn_where_they_happened_and_told_apart(truth: FigureData, name: str) -> None:
    fig = _drawer(name)(truth)
    onsets, detected = lines(fig, "onset"), lines(fig, "detected")
    assert onsets and detected
    assert {tuple(line.get_xdata()) for line in onsets} == {(ONSET, ONSET)}
    assert {tuple(line.get_xdata()) for line in detected} == {(DETECTED, DETECTED)}
    assert {style(line) for line in onsets} == {(to_rgba(MARKS["onset"]["color"]), "-")}
    assert {style(line) for line in detected} == {(to_rgba(MARKS["detected"]["color"]), "--")}


@pytest.mark.parametrize("name", [*TIME_FIGURES, "trajectories"])
def test_without_ground_truth_no_onset_is_drawn_and_it_says_so(no_truth: FigureData, name: str) -> None:
    fig = _drawer(name)(no_truth)
    assert lines(fig, "onset") == []
    texts = [t.get_text() for legend in fig.legends for t in legend.get_texts()]
    assert any("not known" in t for t in texts), texts


def test_nothing_else_looks_like_a_detection(truth: FigureData) -> None:
    # the reference lines once shared the detection's red dashes
    for name in FIGURES:
        fig = _drawer(name)(truth)
        look_alike = [line for line in fig.findobj(Line2D)  # drawn on axes (not the legend's samples)
                      if line.axes is not None and line.get_gid() != "detected"
                      and style(line) == (to_rgba(MARKS["detected"]["color"]), "--")]
        assert look_alike == [], name


def test_zeta_hat_only_where_a_wheel_is_isolated(truth: FigureData) -> None:
    fig = _drawer("theta_zeta")(truth)
    assert lines(fig, "zeta-1") == []  # robot 1: summary.json's zeta_hat is null
    (z,) = lines(fig, "zeta-2")
    x, y = np.asarray(z.get_xdata()), np.asarray(z.get_ydata(), dtype=float)
    assert x[np.isfinite(y)][0] == pytest.approx(ISOLATED)
    assert np.nanmax(y) == pytest.approx(0.4)
    (true,) = lines(fig, "true-zeta-2")
    ty = np.asarray(true.get_ydata())
    tx = np.asarray(true.get_xdata())
    assert ty[tx < ONSET].max() == 0.0 and ty[tx >= ONSET].min() == pytest.approx(0.4)
    assert "loss of control effectiveness (LOCE)" in fig.get_suptitle()


def test_formation_figure_agrees_with_the_summary_and_shades_the_settling_second(truth: FigureData) -> None:
    fig = _drawer("formation_link")(truth)
    (peak,) = lines(fig, "formation-max")
    assert peak.get_ydata()[0] == pytest.approx(7.0)  # mm: the max after the first second, not 12 mm at 0.1 s
    assert formation_max(truth)[1] == pytest.approx(truth.summary_team["formation_error_max_m"])
    (settling,) = [p for p in fig.findobj() if getattr(p, "get_gid", lambda: None)() == "settling"]
    x0, x1 = settling.get_extents().x0, settling.get_extents().x1
    assert x1 > x0
    ax = fig.axes[0]
    inv = ax.transData.inverted()
    assert inv.transform((x0, 0))[0] == pytest.approx(0.0, abs=0.05)
    assert inv.transform((x1, 0))[0] == pytest.approx(SETTLING_S, abs=0.05)
    texts = [t.get_text() for legend in fig.legends for t in legend.get_texts()]
    assert any("summary.json's 7.0 mm" in t for t in texts), texts


def test_radio_panel_counts_losses_per_second_on_a_sensible_axis() -> None:
    quiet = _drawer("formation_link")(data_of(records()))
    lo, hi = quiet.axes[1].get_ylim()
    assert lo <= 0 < 1 <= hi  # not a 96-104 % axis around four flat lines
    assert [t.get_gid() for t in quiet.axes[1].texts] == ["radio-quiet"]
    lossy = _drawer("formation_link")(data_of(records(lost_per_tick=1)))
    (lost1,) = lines(lossy, "lost-1")
    (lost2,) = lines(lossy, "lost-2")
    y1 = np.asarray(lost1.get_ydata())
    assert np.median(y1) == pytest.approx(20.0)  # 1 per tick at 20 Hz
    assert np.asarray(lost2.get_ydata()).max() == 0.0
    assert lost1.get_marker() != lost2.get_marker()  # overlapping lines stay told apart
    assert len(lossy.axes[1].texts) == 0


def test_time_marks_every_10_s_show_the_slowdown(truth: FigureData) -> None:
    fig = _drawer("trajectories")(truth)
    e = truth.est[2]
    (marks,) = lines(fig, "time-marks-2")
    times = np.arange(0, DURATION, TIME_MARK_S)
    want = [e["x"][int(np.searchsorted(e["t"], tm - 1e-9))] for tm in times]
    assert list(marks.get_xdata()) == pytest.approx(want)
    gaps = np.diff(marks.get_xdata())
    assert gaps[-1] < gaps[0]  # closer marks after the fault: the team slowed down
    ref = lines(fig, "reference-2")[0]
    est = lines(fig, "estimate-2")[0]
    assert ref.get_linewidth() > 3 * est.get_linewidth()  # the reference shows around the estimate


def test_each_robot_has_one_colour_in_every_figure(truth: FigureData) -> None:
    for r in (1, 2):
        colour = to_rgba(robot_colour(r))
        traj = _drawer("trajectories")(truth)
        assert to_rgba(lines(traj, f"estimate-{r}")[0].get_color()) == colour
        assert to_rgba(lines(_drawer("formation_link")(truth), f"lost-{r}")[0].get_color()) == colour
        for name in ("probabilities", "theta_zeta", "wheel_speeds"):
            row = _drawer(name)(truth).axes[r - 1]
            assert to_rgba(row.yaxis.label.get_color()) == colour and f"robot {r}" in row.get_ylabel()
    assert robot_colour(1) != robot_colour(2)
    assert {to_rgba(robot_colour(r)) for r in range(1, 9)}.isdisjoint(
        {to_rgba(m["color"]) for m in MARKS.values()})  # no robot is drawn in an event's colour


def test_probabilities_label_the_axis_and_explain_every_line(truth: FigureData) -> None:
    fig = _drawer("probabilities")(truth)
    assert all("probability" in ax.get_ylabel() for ax in fig.axes if ax.get_gid() is None
               and ax.get_ylabel())
    texts = " | ".join(t.get_text() for legend in fig.legends for t in legend.get_texts())
    for what in ("σ0 fault-free", "σR right", "σL left", "detection threshold", "fault onset",
                 "fault detected"):
        assert what in texts
    (threshold,) = {line.get_ydata()[0] for line in lines(fig, "detect-threshold")}
    assert threshold == pytest.approx(0.1)


def test_a_bad_record_is_named_and_nothing_is_drawn(tmp_path: Path) -> None:
    recs = [*records()[:50], ("/team", 0.5, {"k": 1}), *records()[50:]]  # no formation_error
    with pytest.raises(PlotError, match=r"log\.mcap: the /team record at log time 0\.500 s"):
        load_records("log.mcap", recs)


def test_draw_figures_adds_to_the_result_it_is_given(truth: FigureData, tmp_path: Path) -> None:
    result = PlotResult(complete=False, log_end="cut short")
    names = ["formation_link", "consistency"]
    assert draw_figures("log.mcap", truth, tmp_path, result, names=names) is result
    assert [p.name for p in result.written] == ["formation_link.png", "consistency.png"]
    assert result.failed == {} and not result.ok  # incomplete log: kept as given


def test_the_pool_writes_what_drawing_in_process_writes(truth: FigureData, tmp_path: Path) -> None:
    serial = plot_data(truth, tmp_path / "serial", workers=0)
    with FigurePool(2) as pool:
        pooled = plot_data(truth, tmp_path / "pool", pool=pool)
    names = [f"{n}.png" for n in FIGURES]
    assert [p.name for p in pooled.written] == [p.name for p in serial.written] == names
    assert pooled.failed == serial.failed == {}
    assert sorted(p.name for p in (tmp_path / "pool").iterdir()) == sorted(f"{n}.png" for n in FIGURES)


def test_summary_names_the_settling_it_leaves_out() -> None:
    from host.runtime.mission_record import SETTLING_S as RECORDED

    assert RECORDED == SETTLING_S
    assert math.isclose(data_of(records()).settling_s, SETTLING_S)
