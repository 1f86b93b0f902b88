"""LOCE severity classes (docs/model.md §6).

ζ < dead_band: healthy (noise must not raise alarms); dead_band ≤ ζ ≤ severe_threshold: partial;
ζ > severe_threshold: severe.  The paper's threshold is 0.65.
"""

from __future__ import annotations

from enum import IntEnum

from host.estimation.config import SeverityConfig


class Severity(IntEnum):
    HEALTHY = 0
    PARTIAL = 1
    SEVERE = 2


def classify(zeta: float, cfg: SeverityConfig) -> Severity:
    """The severity class of a LOCE factor ζ ∈ [0, 1]."""
    if zeta < cfg.dead_band:
        return Severity.HEALTHY
    if zeta > cfg.severe_threshold:
        return Severity.SEVERE
    return Severity.PARTIAL
