"""The log writer's figures' data: records fed as the mission built them (the fast path) give
exactly what the same records decoded back from the log's JSON give (the plain reference)."""

from __future__ import annotations

import copy
import dataclasses
import math
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from runlog_samples import DEMO_CONFIG, TEXT

import host.runtime.mission as mission_module
from host.config import LogConfig, parse_lab_config
from host.plots_data import ConsistencySeries, FigureData
from host.runtime.mission import Mission, MissionOptions
from host.runtime.runlog import encode_record
from host.runtime.runlog_process import _AS_BUILT, _Kept

Batch = list[tuple[str, int, dict[str, Any]]]


class _Recorder:
    """Stands in for the log writer's process: keeps every synced batch as the child would get it
    (pickled and unpickled)."""

    def __init__(self, path: Path, flush_every_s: float, metadata: dict[str, str] | None = None,
                 figures: bool = False, ahead: object = None) -> None:
        self.batches: list[Batch] = []
        self._batch: Batch = []
        _Recorder.last = self

    last: _Recorder

    def write(self, topic: str, t: float, record: dict[str, Any]) -> None:
        self._batch.append((topic, round(t * 1e9), record))

    def sync(self) -> None:
        if self._batch:
            self.batches.append(pickle.loads(pickle.dumps(self._batch, protocol=pickle.HIGHEST_PROTOCOL)))
            self._batch = []

    def close(self) -> None:
        self.sync()


@pytest.fixture(scope="module")
def batches(tmp_path_factory: pytest.TempPathFactory) -> list[Batch]:
    """The batches of two short missions (a clean link and a lossy one: measurement gaps, NaNs)."""
    out: list[Batch] = []
    cfg = dataclasses.replace(parse_lab_config(TEXT, str(DEMO_CONFIG)), log=LogConfig(0.2))
    mp = pytest.MonkeyPatch()
    try:
        mp.setattr(mission_module, "RunLogProcess", _Recorder)
        for scenario in ("partial_fault", "lossy_link"):
            Mission(MissionOptions(cfg, f"sim://{scenario}", config_text=TEXT, duration_s=0.5,
                                   log_path=tmp_path_factory.mktemp("rec") / "log.mcap",
                                   scenario=scenario)).run()
            out += _Recorder.last.batches
    finally:
        mp.undo()
    return out


def _fed(batches: list[Batch], as_built: bool) -> FigureData:
    kept = _Kept(as_built=as_built)
    for batch in batches:
        kept.add(copy.deepcopy(batch), [encode_record(rec) for _, _, rec in batch])
    assert kept.error is None
    return kept.data.finish()


def _same(a: Any, b: Any, where: str = "data") -> None:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        assert isinstance(a, np.ndarray) and isinstance(b, np.ndarray), where
        assert a.dtype == b.dtype and a.shape == b.shape, where
        assert np.array_equal(a, b, equal_nan=True), where
        # bit for bit, -0.0 and NaN payloads included
        assert a.tobytes() == b.tobytes(), where
    elif isinstance(a, ConsistencySeries):
        assert isinstance(b, ConsistencySeries), where
        for i, (x, y) in enumerate(zip(a.arrays(), b.arrays(), strict=True)):
            _same(x, y, f"{where}.arrays()[{i}]")
    elif isinstance(a, dict):
        assert isinstance(b, dict) and list(a) == list(b), where
        for k in a:
            _same(a[k], b[k], f"{where}[{k!r}]")
    elif isinstance(a, list | tuple):
        assert type(a) is type(b) and len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            _same(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b), where
    else:
        assert type(a) is type(b) and a == b, f"{where}: {a!r} != {b!r}"


def test_records_as_built_give_the_figures_exactly_what_the_log_decodes_to(batches: list[Batch]) -> None:
    topics = {topic for batch in batches for topic, _, _ in batch}
    assert topics >= _AS_BUILT  # every fast-path topic is exercised
    fast, plain = _fed(batches, True), _fed(batches, False)
    assert fast.robots == plain.robots == [1, 2, 3, 4]
    assert len(fast.est[1]["t"]) > 10 and len(fast.consistency[1].arrays()[0]) > 10
    _same(vars(fast), vars(plain))


def test_records_kept_as_dicts_are_still_decoded_from_the_json() -> None:
    """A /config record's int keys become strings in the log: the figures see the log's form (this
    fails if /config went the as-built way)."""
    rec = {"yaml": "", "duration_s": 2.0, "lab": {"robots": {1: "a"}, "controller": {}}}
    kept = _Kept()
    kept.add([("/config", 0, rec)], [encode_record(rec)])
    assert kept.data.config["lab"]["robots"] == {"1": "a"}
    assert kept.data.duration_s == 2.0


def test_a_bad_record_is_reported_on_either_path() -> None:
    for as_built in (True, False):
        kept = _Kept(as_built=as_built)
        bad = {"robot": "one", "measured": True}
        kept.add([("/estimate", 10**9, bad)], [encode_record(bad)])
        assert kept.error is not None and "/estimate" in str(kept.error)
