"""``battery``: the median battery voltage at rest is at least ``checks.min_battery_v``."""

from __future__ import annotations

import statistics

from host.check.context import CheckContext
from host.check.result import CheckResult


def check(ctx: CheckContext) -> list[CheckResult]:
    out: list[CheckResult] = []
    floor = ctx.cfg.min_battery_v
    for r in ctx.robots:
        rest = ctx.rest(r)
        if not rest:
            out.append(CheckResult(r, "battery", False, "not heard", "see the answers check"))
            continue
        v = statistics.median(s.battery_v for s in rest)
        if v < floor:
            out.append(CheckResult(r, "battery", False, f"{v:.2f} V, below {floor:.2f} V",
                                   "charge or replace its battery (checks.min_battery_v sets the floor)"))
        else:
            out.append(CheckResult(r, "battery", True, f"{v:.2f} V (floor {floor:.2f} V)"))
    return out
