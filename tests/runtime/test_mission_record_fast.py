"""MissionRecord.tick (the fast path) against MissionRecord.tick_reference (the plain one).

Two records watch the same seeded sequence of diagnostics (detections, isolations, severity
changes, an exclusion, robots without a team status, missing references, poses as arrays and as
tuples): the records they write (topic, time, record, key order included), their events and what
the summary reads must be the same.
"""

from __future__ import annotations

import json
import random
from types import SimpleNamespace
from typing import Any

import numpy as np

import protocol
from host.estimation.severity import Severity
from host.runtime.mission_record import MissionRecord

ROBOTS = [1, 2, 3]


class _Log:
    def __init__(self) -> None:
        self.written: list[tuple[str, float, str]] = []

    def write(self, topic: str, t: float, record: dict[str, Any]) -> None:
        # key order and float bits matter: the run log is JSON of the dict as built
        self.written.append((topic, t, json.dumps(record, allow_nan=True)))

    def sync(self) -> None: ...

    def close(self) -> None: ...


def _diagnostics(rng: random.Random, k: int) -> dict[int, SimpleNamespace]:
    out = {}
    for r in ROBOTS:
        fault = r == 2 and k >= 20
        pose: Any = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-3, 3)])
        if r == 3 and k % 2:
            pose = tuple(float(v) for v in pose)  # not an array: the plain conversion
        sev = Severity.HEALTHY if not fault else (Severity.PARTIAL if k < 40 else Severity.SEVERE)
        diag = SimpleNamespace(
            detected=fault, isolated=(1 if k >= 25 else 0) if fault else 0, p_fault=rng.random(),
            zeta=np.float64(rng.random()) if fault else 0.0, severity=sev, gap_count=k // 7,
            measured=rng.random() > 0.2, probabilities=np.array([rng.random() for _ in range(3)]),
            theta_hat=np.array([rng.random(), -rng.random()]), pose=pose)
        status = None
        if not (r == 3 and k % 5 == 0):
            excluded = r == 2 and k >= 45
            reference = None if r == 1 and k % 3 == 0 else SimpleNamespace(x=np.float64(rng.uniform(-1, 1)),
                                                                           y=rng.uniform(-1, 1))
            status = SimpleNamespace(excluded=excluded, members=tuple(x for x in ROBOTS if x != 2 or k < 45),
                                     reference=reference, wheel_reference=(rng.random(), rng.random()),
                                     zeta_team=rng.random(), path_s=0.01 * k)
        out[r] = SimpleNamespace(diagnosis=diag, status=status, eta_in=(rng.random(), rng.random()))
    return out


def _cmds(k: int) -> list[protocol.Message]:
    return [protocol.Command(robot=r, seq=k + 1, duty_left=-k % 200, duty_right=k % 255, flags=1,
                             expiry_ms=50)
            for r in ROBOTS]


def test_fast_tick_writes_what_the_reference_writes() -> None:
    rng_a, rng_b = random.Random(5), random.Random(5)
    ctl_a, ctl_b = SimpleNamespace(diagnostics={}), SimpleNamespace(diagnostics={})
    fast, plain = MissionRecord(ROBOTS, ctl_a, 0.01), MissionRecord(ROBOTS, ctl_b, 0.01)  # type: ignore[arg-type]
    fast.log, plain.log = _Log(), _Log()
    for k in range(60):
        ctl_a.diagnostics = _diagnostics(rng_a, k)
        ctl_b.diagnostics = _diagnostics(rng_b, k)
        fast.tick(k, 0.01 * k, _cmds(k))
        plain.tick_reference(k, 0.01 * k, _cmds(k))
    assert fast.log.written == plain.log.written  # type: ignore[union-attr]
    assert fast.events == plain.events and fast.formation_errors == plain.formation_errors
    assert {r: vars(x) for r, x in fast.records.items()} == {r: vars(x) for r, x in plain.records.items()}
    kinds = {e["kind"] for e in fast.events}
    assert {"detected", "isolated", "severity", "excluded"} <= kinds  # the sequence did exercise them
    assert any(x > 0 for x in fast.formation_errors)


def test_fast_tick_without_a_log_keeps_the_same_state() -> None:
    rng_a, rng_b = random.Random(9), random.Random(9)
    ctl_a, ctl_b = SimpleNamespace(diagnostics={}), SimpleNamespace(diagnostics={})
    fast, plain = MissionRecord(ROBOTS, ctl_a, 0.01), MissionRecord(ROBOTS, ctl_b, 0.01)  # type: ignore[arg-type]
    for k in range(50):
        ctl_a.diagnostics = _diagnostics(rng_a, k)
        ctl_b.diagnostics = _diagnostics(rng_b, k)
        fast.tick(k, 0.01 * k, [])
        plain.tick_reference(k, 0.01 * k, [])
    assert fast.events == plain.events and fast.formation_errors == plain.formation_errors
    assert {r: vars(x) for r, x in fast.records.items()} == {r: vars(x) for r, x in plain.records.items()}
