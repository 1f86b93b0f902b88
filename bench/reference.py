"""A fixed reference workload (pure Python plus small numpy), timed in the same run as a benchmark.

Every bench prints how long this workload took beside its own figures, so a figure measured on
a loaded or slower machine can be read against the machine's speed at that moment: divide by
``reference_ms`` to compare runs taken on different machines or under different load.

The workload never changes (changing it breaks comparisons with older figures): a pure-Python
loop over floats and a dict (the host's scalar bookkeeping) and a batch of small numpy
3x3 products and solves (the shape of the EKF bank's work).  It is timed ``repeats`` times;
the median and the minimum are reported in ms.
"""

from __future__ import annotations

import statistics
import time

import numpy as np

_PY_ITERATIONS = 200_000
_NP_ITERATIONS = 2_000


def _python_part() -> float:
    acc = 0.0
    table: dict[int, float] = {}
    for i in range(_PY_ITERATIONS):
        x = (i % 97) * 0.5
        acc += x * x - acc * 1e-6
        table[i & 1023] = acc
    return acc + sum(table.values())


def _numpy_part() -> float:
    rng = np.random.default_rng(0)
    a = rng.standard_normal((3, 3))  # shape (3, 3)
    s = a @ a.T + 3.0 * np.eye(3)  # shape (3, 3), symmetric positive definite
    v = rng.standard_normal(3)  # shape (3,)
    acc = 0.0
    for _ in range(_NP_ITERATIONS):
        p = a @ s @ a.T + np.eye(3)  # shape (3, 3)
        x = np.linalg.solve(p, v)  # shape (3,)
        acc += float(x @ v)
    return acc


def reference_workload(repeats: int = 5) -> dict[str, float]:
    """Time the reference workload ``repeats`` times: {"reference_ms", "reference_min_ms", "repeats"}."""
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        _python_part()
        _numpy_part()
        times.append((time.perf_counter() - t0) * 1e3)
    return {"reference_ms": statistics.median(times), "reference_min_ms": min(times), "repeats": repeats}
