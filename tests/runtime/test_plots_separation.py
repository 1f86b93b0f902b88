"""``separation.png`` and the run log's ``/safety`` topic (docs/safety.md §6)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from runlog_samples import mission_log

from host.plots import plot_log
from host.plots_separation import min_distance_series, separation_figure
from host.runtime.runlog import read_log

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def records(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[tuple[str, float, dict[str, Any]]]]:
    path = mission_log(tmp_path_factory.mktemp("sep") / "log.mcap", duration_s=0.3, flush_every_s=0.1,
                       safety=True)
    return path, list(read_log(path))


def test_the_log_has_one_safety_record_per_tick(records: tuple[Path, list[Any]]) -> None:
    _, recs = records
    ticks = [r for topic, _, r in recs if topic == "/tick"]
    safety = [r for topic, _, r in recs if topic == "/safety"]
    assert len(safety) == len(ticks) >= 25
    assert [r["k"] for r in safety] == [r["k"] for r in ticks]
    first = safety[-1]
    assert set(first) == {"k", "modified", "infeasible", "constraints", "min_distance_m", "min_pair",
                          "d_min_m"}
    assert first["modified"] == [] and first["d_min_m"] == 0.2
    assert first["min_distance_m"] == pytest.approx(0.5, abs=0.05)  # the demo's abreast team
    assert first["min_pair"] in ([1, 2], [2, 3], [3, 4])


def test_plot_draws_separation_png(records: tuple[Path, list[Any]], tmp_path: Path) -> None:
    path, _ = records
    result = plot_log(path, tmp_path)
    assert "separation" not in result.failed
    png = tmp_path / "separation.png"
    assert png.read_bytes()[:8] == PNG and png.stat().st_size > 10_000


def test_the_minimum_distance_series_is_per_tick_over_every_pair() -> None:
    est = {1: [(0.0, {"pose": [0.0, 0.0, 0.0]}), (0.01, {"pose": [0.0, 0.0, 0.0]})],
           2: [(0.0, {"pose": [0.3, 0.4, 0.0]}), (0.01, {"pose": [0.0, 0.25, 0.0]})],
           3: [(0.0, {"pose": [5.0, 0.0, 0.0]})]}
    t, d = min_distance_series(est)
    assert list(t) == [0.0, 0.01]
    assert d[0] == pytest.approx(0.5) and d[1] == pytest.approx(0.25)


def test_a_log_with_one_robot_has_no_distance_to_draw() -> None:
    with pytest.raises(ValueError, match="two robots"):
        separation_figure({1: [(0.0, {"pose": [0.0, 0.0, 0.0]})]}, [], None)


def test_without_safety_records_the_figure_says_the_filter_was_off() -> None:
    est = {1: [(0.0, {"pose": [0.0, 0.0, 0.0]})], 2: [(0.0, {"pose": [0.5, 0.0, 0.0]})]}
    fig = separation_figure(est, [], {"lab": {"controller": {"safety": {"d_min": 0.3, "robot_radius": 0.1}}}})
    texts = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert any("filter was off" in t for t in texts)
    labels = [line.get_label() for line in fig.axes[0].lines]
    assert "d_min = 0.300 m" in labels and "contact (radius sum) = 0.200 m" in labels


def test_the_figure_also_draws_from_per_robot_arrays(tmp_path: Path) -> None:
    """The figures' array layout (est[r]["t"], ["x"], ["y"]), as host/plots.py's FigureData holds it."""
    from types import SimpleNamespace

    import numpy as np

    from host.plots import save_figure
    from host.plots_separation import separation_from_data

    data = SimpleNamespace(
        est={1: {"t": np.array([0.0, 0.01]), "x": np.zeros(2), "y": np.zeros(2)},
             2: {"t": np.array([0.0, 0.01]), "x": np.array([0.5, 0.21]), "y": np.zeros(2)}},
        safety=[(0.0, {"modified": [], "infeasible": []}), (0.01, {"modified": [2], "infeasible": [2]})],
        config=None)
    fig = separation_from_data(data)
    assert "active on 50.0 %" in fig.axes[1].get_title()
    save_figure(fig, tmp_path / "separation.png")
    assert (tmp_path / "separation.png").read_bytes()[:8] == PNG
