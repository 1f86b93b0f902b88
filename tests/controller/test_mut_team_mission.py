"""A short version of test_batch_equivalence.py's mission, for the mutation run of host/team.

bench/mutation.py (issue 20) runs every mutant of host/team against the tests that execute the
mutated statement; the 2400-tick, 6-robot mission of test_batch_equivalence.py (10-12 CPU-s with
mutmut's trampolines, twice: compiled and numpy law) was most of the cost of every survivor.  This
is the same side-by-side comparison (mission(): the per-agent reference and the batched agents get
the same measurements and calls every tick and must hand out the same bits) with the same kinds
of events, compressed: 4 robots, 900 ticks, a partial fault, a severe one (exclusion, then the
operator's readmission), an unreachable robot that comes back, a held team re-based on release,
foreign status messages with a sender twice in one delivery, 10 % lost messages.  The long
mission stays in the suite; the mutation table runs this one in its place (docs/testing.md).
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from host.team import batch_kernel
from host.team.config import TeamControllerConfig
from tests.controller.test_batch_equivalence import mission


@pytest.mark.parametrize("law", ["compiled", "numpy"])
def test_a_short_mission_with_every_event_is_bit_identical(law: str, monkeypatch: pytest.MonkeyPatch) -> None:
    if law == "numpy":
        monkeypatch.setenv(batch_kernel.ENV, "numpy")
    elif batch_kernel.load() is None:
        pytest.fail("the compiled control law did not build or failed its self check (is there a cc?)")
    ids = [1, 2, 4, 5]
    base = TeamControllerConfig()
    cfg = replace(base, formation=replace(base.formation, radius=0.4))
    events = {
        120: [("set_unreachable", 4, True)],
        220: [("set_unreachable", 4, False)],
        260: [("set_hold", None, True)],
        330: [("rebase_all", None, None), ("set_hold", None, False)],
        400: [("inject", None, [(4, 0.2, 0), (4, 0.25, 1), (1, 0.1, 1)])],
        450: [("inject", None, [(1, 0.3, 1), (1, 0.0, 0)])],
        780: [("readmit", 5, None)],
    }
    seen = mission(cfg, ids, 900, seed=4, faults={2: (2.0, 0.6, 1.0), 5: (3.5, 1.0, 0.3)}, events=events,
                   drop=True, law=law)
    assert 5 in seen["excluded"] and seen["slowed"]
    assert seen["unreachable_status"] >= 90 and seen["held_ticks"] >= 4 * 69
