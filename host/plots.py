"""``daftc plot LOG``: the paper's figures from a run log, as PNG files.

    trajectories.png    team trajectories (estimated) on their references, a mark every 10 s
    probabilities.png   hypothesis probabilities σ0, σR, σL per robot, with the detection threshold
    theta_zeta.png      θ̂R, θ̂L and the LOCE ζ̂ per robot, against the true ζ
    wheel_speeds.png    measured wheel speeds and their references, before and after reconfiguration
    formation_link.png  formation error (the first second shaded: summary.json leaves it out), and
                        the radio's losses and retries per second from LINK_STATS
    consistency.png     the filters' NIS, innovations and decisions (host/plots_consistency.py)
    separation.png      minimum distance between robots with d_min, the safety filter's activity
                        (host/plots_separation.py; docs/safety.md §6)

Every figure where time matters marks the fault's onset (black, solid) when the log holds the
emulator's ground truth (``/ground_truth/faults``), its detection (red, dashed) and an exclusion
(grey, dash-dot); a log from real robots has no ground truth and the figures say so.  Colours and
styles: host/plots_style.py; what is drawn: host/plots_figures.py.

The whole log is read (every CRC checked) before anything is drawn: a damaged log raises
:class:`~host.runtime.runlog.RunLogCorruptError`, and a log with nothing to draw (no
``/estimate`` record: an empty or header-only log) raises :class:`PlotError`, both before
a file is written.  A log cut short is drawn as far as it goes (:attr:`PlotResult.log_end`
says where it ends).  A figure that cannot be drawn from the records is skipped and named in
:attr:`PlotResult.failed` with the reason; the others are still written.

Speed: only the numbers the figures draw are kept (:class:`~host.plots_data.FigureData`), the
figures are built without pyplot or a layout engine (one draw each when saved), and ``daftc plot``
draws them in parallel worker processes forked from this one (:class:`FigurePool`; ``workers=0``
draws in this process, one after the other).  A process that already holds the records (the run
log's writer) draws them without reading the log back: :func:`load_records`, :func:`draw_figures`.

Every PNG is written atomically: into a temporary file beside it, then ``os.replace``, so a
crash (or a failing figure) never leaves a half-written PNG, nor spoils an older one.
"""

from __future__ import annotations

import contextlib
import multiprocessing
import os
import tempfile
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from host.errors import HostError
from host.plots_consistency import collected_from, figure_from
from host.plots_data import FigureData, RecordError
from host.plots_figures import DRAW
from host.runtime.runlog import RunLogReader

if TYPE_CHECKING:
    from matplotlib.figure import Figure

FIGURES = ("trajectories", "probabilities", "theta_zeta", "wheel_speeds", "formation_link", "consistency",
           "separation")
# what a figure's drawing raises on records that lack what it draws
_DRAW_ERRORS = (KeyError, IndexError, TypeError, ValueError)
DPI = 110
#: the figures from the costliest to draw to the cheapest (CPU s on the 60 s demo, one process:
#: consistency 1.04, wheel_speeds 0.42, probabilities 0.35, theta_zeta 0.33, separation 0.28,
#: formation_link 0.25, trajectories 0.15): the pool hands them out in this order, so that two
#: workers end within ~0.1 s of each other (consistency first alone, then the rest after the others)
_COST_RANK = {name: i for i, name in enumerate(("consistency", "wheel_speeds", "probabilities", "theta_zeta",
                                                 "separation", "formation_link", "trajectories"))}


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


def _consistency(data: FigureData) -> Figure:
    fig = figure_from(collected_from(data))
    if fig is None:
        raise ValueError("the log holds no /consistency record (written by daftc since the fusion horizon)")
    return fig


def _drawer(name: str) -> Callable[[FigureData], Figure]:
    return _consistency if name == "consistency" else DRAW[name]


def save_figure(fig: Figure, path: Path) -> None:
    """Write ``fig`` as a PNG at ``path`` atomically: a temporary file beside it, synced, then
    renamed over ``path``; on any failure the temporary file is removed and ``path`` is untouched."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".png.part")
    try:
        with os.fdopen(fd, "wb") as f:
            # zlib level 1: a quarter less time than the default 6, files ~10 % larger
            fig.savefig(f, format="png", dpi=DPI, pil_kwargs={"compress_level": 1})
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def draw_figure(name: str, data: FigureData, out_dir: Path) -> tuple[str, str | None]:
    """Draw figure ``name`` and write ``out_dir/name.png``: (name, None) or (name, why not)."""
    try:
        fig = _drawer(name)(data)
    except _DRAW_ERRORS as exc:
        return name, f"the records lack what it draws ({type(exc).__name__}: {exc})"
    p = out_dir / f"{name}.png"
    try:
        save_figure(fig, p)
    except OSError as exc:
        return name, f"cannot write {p}: {exc}"
    return name, None


_INHERITED: list[FigureData] = []  # in a pool's worker: the data it was forked with (see FigurePool)


def _inherit(data: FigureData) -> None:
    """A worker's initializer: keep the data it was forked with (fork passes it without pickling)."""
    _INHERITED[:] = [data]


def _draw_inherited(name: str, out_dir: Path) -> tuple[str, str | None]:
    """:func:`draw_figure` of the data this worker was forked with."""
    return draw_figure(name, _INHERITED[0], out_dir)


class FigurePool:
    """Worker processes that draw the figures in parallel, forked from this process (which has
    matplotlib imported with this module, so they import nothing; fork, not spawn or forkserver,
    so no worker imports the caller's ``__main__`` again).

    The workers are forked by the first :meth:`draw`, holding its data (each job then names only
    its figure: the data, ~7 MB for the 60 s demo, is not pickled into every job); a later draw of
    other data sends it with each job."""

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers if workers is not None else min(len(FIGURES), max(1, os.cpu_count() or 1))
        self._executor: ProcessPoolExecutor | None = None
        self._forked_with: FigureData | None = None

    def start(self, data: FigureData | None = None) -> FigurePool:
        if self._executor is None and self.workers > 0:
            extra: dict[str, Any] = {} if data is None else {"initializer": _inherit, "initargs": (data,)}
            self._executor = ProcessPoolExecutor(self.workers, mp_context=multiprocessing.get_context("fork"),
                                                 **extra)
            self._forked_with = data
        return self

    def draw(self, data: FigureData, out_dir: Path,
             names: tuple[str, ...] = FIGURES) -> dict[str, str | None]:
        """Every figure of ``names``: name -> None (written) or why not, in the order of ``names``."""
        if self.workers <= 0:
            return dict(draw_figure(n, data, out_dir) for n in names)
        self.start(data)
        assert self._executor is not None
        # the costliest first (longest-processing-time order), so that the cheap ones fill in last
        order = sorted(names, key=lambda n: _COST_RANK.get(n, len(_COST_RANK)))
        executor, inherited = self._executor, self._forked_with is data
        jobs = {n: executor.submit(_draw_inherited, n, out_dir) if inherited
                else executor.submit(draw_figure, n, data, out_dir) for n in order}
        try:
            return {n: jobs[n].result()[1] for n in names}
        except BaseException:
            for job in jobs.values():
                job.cancel()
            raise

    def close(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None
            self._forked_with = None

    def __enter__(self) -> FigurePool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def load_records(path: str | Path, records: Iterable[tuple[str, float, dict[str, Any]]]) -> FigureData:
    """What the figures draw, from records ``(topic, log time s, record)`` in log order, exactly as
    :class:`RunLogReader` yields them (``path`` names the log in errors).  Raises :class:`PlotError`
    for a record that is not what daftc writes."""
    data = FigureData()
    try:
        for topic, t, rec in records:
            data.add(topic, t, rec)
    except RecordError as exc:
        raise PlotError(f"{path}: {exc}") from exc
    return data.finish()


def read_figure_data(path: str | Path, reader: RunLogReader | None = None) -> FigureData:
    """The figures' data from the log at ``path`` (every record read, every CRC checked)."""
    return load_records(path, reader if reader is not None else RunLogReader(path))


def draw_figures(path: str | Path, data: FigureData, out_dir: str | Path, result: PlotResult,
                 names: Sequence[str] = FIGURES, workers: int = 0) -> PlotResult:
    """Draw the figures ``names`` (of :data:`FIGURES`) from :func:`load_records`' ``data`` into
    ``out_dir`` (in this process; ``workers`` > 0: a pool of that many), adding to ``result``
    what was written and what failed; returns ``result``.  Raises :class:`PlotError` when there
    is nothing to plot or ``out_dir`` cannot be created."""
    done = plot_data(data, out_dir, workers=workers, source=str(path), names=tuple(names))
    result.written += done.written
    result.failed.update(done.failed)
    return result


def plot_data(data: FigureData, out_dir: str | Path, pool: FigurePool | None = None,
              workers: int | None = None, source: str = "the mission",
              names: tuple[str, ...] = FIGURES) -> PlotResult:
    """Write the figures ``names`` for ``data`` (finished here) into ``out_dir``, drawn by
    ``pool`` (or a pool of ``workers`` made for it; 0: in this process)."""
    data.finish()
    result = PlotResult()
    if not data.robots:
        raise PlotError(f"{source}: nothing to plot, no figure written: the log holds no /estimate record "
                        "of a measured robot")
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise PlotError(f"{out}: cannot create the output directory: {exc}") from exc
    own = pool is None
    pool = pool if pool is not None else FigurePool(workers)
    try:
        done = pool.draw(data, out, names)
    finally:
        if own:
            pool.close()
    for name in names:
        why = done.get(name)
        if why is None:
            result.written.append(out / f"{name}.png")
        else:
            result.failed[name] = why
    return result


def plot_log(path: str | Path, out_dir: str | Path, workers: int | None = None,
             pool: FigurePool | None = None) -> PlotResult:
    """Write the figures of :data:`FIGURES` for the log at ``path`` into ``out_dir``."""
    reader = RunLogReader(path)
    data = read_figure_data(path, reader)
    end = reader.describe_end()
    if not data.robots:
        raise PlotError(
            f"{path}: nothing to plot, no figure written: the log holds no /estimate record of a "
            f"measured robot; {end}"
        )
    result = plot_data(data, out_dir, pool=pool, workers=workers, source=str(path))
    result.complete, result.log_end, result.last_time_s = reader.finished, end, reader.last_time_s
    return result
