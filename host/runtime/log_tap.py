"""A run log that also hands every record to a callback, as it is written.

``daftc demo`` and ``daftc run`` give the figures' data (:meth:`host.plots_data.FigureData.tap`)
the records this way, so drawing them needs no second reading of the log.  The callback runs in
the tick: it must be cheap and must not raise (FigureData.tap keeps only a few numbers per record).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from host.runtime.runlog import RunLog

Tap = Callable[[str, float, dict[str, Any]], None]


class TappedLog:
    """``log`` (any :class:`~host.runtime.runlog.RunLog`) whose writes also go to ``tap``."""

    def __init__(self, log: RunLog, tap: Tap) -> None:
        self.log = log
        self.tap = tap

    def write(self, topic: str, t: float, record: dict[str, Any]) -> None:
        self.log.write(topic, t, record)
        self.tap(topic, t, record)

    def sync(self) -> None:
        self.log.sync()

    def close(self) -> None:
        self.log.close()

    def __getattr__(self, name: str) -> Any:  # everything else is the log's
        return getattr(self.log, name)
