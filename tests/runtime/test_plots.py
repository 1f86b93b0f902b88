"""``daftc plot``: every figure from a whole log; nothing from an empty one; the figures it can
from a log that lacks some records (naming the others); PNGs written atomically."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from matplotlib.figure import Figure
from runlog_samples import mission_log

from host.cli import main
from host.plots import FIGURES, PlotError, plot_log
from host.runtime.runlog import RunLogWriter, read_log

Records = list[tuple[str, float, dict[str, Any]]]
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Records]:
    path = mission_log(tmp_path_factory.mktemp("plots") / "log.mcap", duration_s=0.3, flush_every_s=0.1)
    return path, list(read_log(path))


Change = Callable[[str, dict[str, Any]], dict[str, Any] | None]


def _rewrite(records: Records, path: Path, change: Change) -> Path:
    with RunLogWriter(path) as out:
        for topic, t, rec in records:
            new = change(topic, rec)
            if new is not None:
                out.write(topic, t, new)
    return path


def _left_over(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir() if not p.name.endswith(".png") or p.name.startswith("."))


def test_a_whole_log_gives_every_figure(log: tuple[Path, Records], tmp_path: Path) -> None:
    path, _ = log
    result = plot_log(path, tmp_path / "figs")
    assert result.ok and result.failed == {} and result.complete
    assert [p.stem for p in result.written] == list(FIGURES)
    for p in result.written:
        assert p.read_bytes()[:8] == PNG and p.stat().st_size > 10_000
    assert _left_over(tmp_path / "figs") == []  # no temporary file left beside them


def test_a_log_with_no_estimates_writes_nothing(log: tuple[Path, Records], tmp_path: Path) -> None:
    _, records = log
    p = _rewrite(records, tmp_path / "config_only.mcap",
                 lambda topic, rec: rec if topic == "/config" else None)
    with pytest.raises(PlotError, match="nothing to plot, no figure written: the log holds no /estimate"):
        plot_log(p, tmp_path / "figs")
    assert not (tmp_path / "figs").exists()


def test_a_figure_that_cannot_be_drawn_is_named_and_the_others_are_written(
    log: tuple[Path, Records], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, records = log
    def no_pose(topic: str, rec: dict[str, Any]) -> dict[str, Any]:
        return {k: v for k, v in rec.items() if k != "pose"} if topic == "/estimate" else rec

    p = _rewrite(records, tmp_path / "nopose.mcap", no_pose)
    out = tmp_path / "figs"
    assert main(["plot", str(p), "--out", str(out)]) == 1
    captured = capsys.readouterr()
    need_pose = ("trajectories", "separation")  # the figures drawn from the estimated poses
    assert captured.err.splitlines() == [
        "daftc plot: could not draw trajectories.png: the records lack what it draws (KeyError: 'pose')",
        "daftc plot: could not draw separation.png: the records lack what it draws (ValueError: no tick "
        "has estimates of two robots: there is no distance to draw)",
    ]
    assert captured.out.splitlines() == [str(out / f"{n}.png") for n in FIGURES if n not in need_pose]
    assert sorted(f.stem for f in out.iterdir()) == sorted(n for n in FIGURES if n not in need_pose)


def test_records_not_written_by_daftc_are_a_clear_error_before_any_file(
    log: tuple[Path, Records], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, records = log
    p = _rewrite(records, tmp_path / "odd.mcap",
                 lambda topic, rec: {**rec, "sent": "many"} if topic == "/link_stats" else rec)
    assert main(["plot", str(p), "--out", str(tmp_path / "figs")]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"daftc plot: error: {p}: the /link_stats record at log time ")
    assert not (tmp_path / "figs").exists()


def _failing_savefig(exc: BaseException) -> Callable[..., None]:
    def savefig(self: Figure, f: Any, **kw: Any) -> None:
        f.write(PNG + b"half a figure")  # some bytes reach the file, then the write fails
        raise exc

    return savefig


def test_a_failing_write_leaves_the_old_figure_and_no_partial_file(
    log: tuple[Path, Records], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path, _ = log
    out = tmp_path / "figs"
    out.mkdir()
    before = {f"{n}.png": PNG + f"the figure of an earlier run: {n}".encode() for n in FIGURES}
    for name, data in before.items():
        (out / name).write_bytes(data)
    monkeypatch.setattr(Figure, "savefig", _failing_savefig(OSError(28, "No space left on device")))
    result = plot_log(path, out, workers=0)  # in this process, where savefig is patched
    assert result.written == [] and set(result.failed) == set(FIGURES)
    assert "No space left on device" in result.failed["trajectories"]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # untouched, nothing else there


def test_a_crash_while_writing_leaves_no_partial_file(
    log: tuple[Path, Records], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path, _ = log
    out = tmp_path / "figs"
    monkeypatch.setattr(Figure, "savefig", _failing_savefig(KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        plot_log(path, out, workers=0)
    assert list(out.iterdir()) == []  # neither the figure nor its temporary file
