"""How much a neighbour's message still counts: its age, and whether its sender went silent.

Two pieces, both on the controller's time scale (s; host.team.messages: every message carries the
``sample_time`` of the state it was computed from):

* :func:`age_weight` / :class:`NeighbourWeights` - the factor w(τ) on a_ij in the SMC coupling
  γ_i = Σ_j a_ij w(τ_ij) (e_i − e_j) (docs/model.md §7, "Delayed neighbour information"), where
  τ_ij is the age of the newest e_j robot i holds::

      w(τ) = 1                                  τ ≤ full          (fresh: one tick + transport)
      w(τ) = (max − τ) / (max − full)           full < τ < max    (ages linearly out)
      w(τ) = 0                                  τ ≥ max           (left out of γ_i)

  A message without a sample time (a bus without a clock) keeps the tick rule instead: weight 1
  if it is at most ``team.message_max_age`` ticks old, else 0.  With the lockstep's nominal age
  (one tick, 10 ms ≤ full) every weight is exactly 1.0 and a_ij · 1.0 is a_ij bit for bit, so a
  mission without delays computes exactly what it did before this module existed.

* :class:`SilenceWatch` - the team bus's liveliness verdict: a sender this process has heard
  nothing from (no message of any kind delivered to any of its receivers) for ``silence_after``
  seconds is reported once, so the bus can hand every other receiver a health answer 0 for it
  (host.team.bus.TeamBus._silence): the health logic (host.team.agent rule 2) then re-forms the
  team without it, exactly as for an unreachable robot, and the sender's next real status (it
  re-sends one every ``team.status_period`` ticks) brings it back.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np


def age_weight(age: float, full: float, max_age: float) -> float:
    """w(τ) of the module docstring for one age τ (s)."""
    if age <= full:
        return 1.0
    if age >= max_age:
        return 0.0
    return (max_age - age) / (max_age - full)


def age_weights(ages: np.ndarray, full: float, max_age: float) -> np.ndarray:
    """w(τ) elementwise; ``ages`` any shape, s (NaN gives NaN)."""
    w = (max_age - ages) / (max_age - full)
    return np.where(ages <= full, 1.0, np.where(ages >= max_age, 0.0, w))


class NeighbourWeights:
    """The weight of every error-mailbox entry of a bus, (n, n) [receiver row, sender row], for the
    SMC coupling (module docstring).  ``bus`` needs ``mailbox_arrays`` and ``mailbox_times``
    (host.team.bus.TeamBus); ``rules`` is the team.* config (TeamRulesConfig).

    :meth:`matrix` computes it once per (tick, now) and delivery and caches it, so the agents of
    a process share one computation per tick."""

    def __init__(self, bus: object, rules: object) -> None:
        self._arrays: Callable[[], tuple[np.ndarray, np.ndarray, np.ndarray]] = bus.mailbox_arrays  # type: ignore[attr-defined]
        self._times: Callable[[], np.ndarray] = bus.mailbox_times  # type: ignore[attr-defined]
        self._bus = bus
        self.full = float(rules.neighbour_age_full)  # type: ignore[attr-defined]
        self.max_age = float(rules.neighbour_age_max)  # type: ignore[attr-defined]
        self.max_ticks = int(rules.message_max_age)  # type: ignore[attr-defined]
        self._key: tuple[int, int, float] | None = None
        self._w = np.zeros((0, 0))
        self._rows: list[list[float]] = []

    def matrix(self, tick_no: int, now: float) -> np.ndarray:
        """(n, n) weights at the reader's tick ``tick_no`` and time ``now`` (0 where nothing was
        delivered)."""
        key = (getattr(self._bus, "deliveries", 0), tick_no, now)
        if key != self._key:
            _, ticks, has = self._arrays()
            times = self._times()
            stamped = ~np.isnan(times)
            w = age_weights(now - np.where(stamped, times, 0.0), self.full, self.max_age)
            by_tick = (ticks >= tick_no - 1 - self.max_ticks).astype(float)
            self._w = np.where(has, np.where(stamped, w, by_tick), 0.0)
            self._rows = self._w.tolist()
            self._key = key
        return self._w

    def row(self, k: int, tick_no: int, now: float) -> list[float]:
        """Receiver row k of :meth:`matrix`, as a list indexed by sender row."""
        self.matrix(tick_no, now)
        return self._rows[k]


def message_weight(sample_time: float | None, tick: int, tick_no: int, now: float, rules: object) -> float:
    """The weight of one ErrorMessage (sample time, tick) read at tick ``tick_no``, time ``now``:
    :class:`NeighbourWeights` for a reader of single messages (the Bus protocol alone)."""
    if sample_time is None:
        return 1.0 if tick >= tick_no - 1 - rules.message_max_age else 0.0  # type: ignore[attr-defined]
    return age_weight(now - sample_time, rules.neighbour_age_full, rules.neighbour_age_max)  # type: ignore[attr-defined]


class SilenceWatch:
    """When this process last heard each sender (module docstring); senders by row 0..n−1, times in s.

    :meth:`update` after each delivery, with the newest sample time heard from each sender (NaN:
    nothing yet), returns the rows silent for more than ``silence_after`` s that were not reported
    since they were last heard (a sender never heard counts from the first update)."""

    def __init__(self, n: int, silence_after: float) -> None:
        if not (silence_after > 0 and math.isfinite(silence_after)):
            raise ValueError(f"silence_after must be a positive number of seconds, got {silence_after!r}")
        self.silence_after = float(silence_after)
        self.last = np.full(n, np.nan)  # (n,) newest sample time heard per sender (NaN: none yet)
        self.silent = np.zeros(n, dtype=bool)  # (n,) reported and not heard since
        self.reported = 0  # verdicts given in all
        self._start: float | None = None
        self._all_heard = False  # every sender heard at least once (then last holds no NaN)

    def update(self, heard: np.ndarray, now: float) -> list[int]:
        """heard (n,): the newest sample time of anything delivered from each sender (NaN: none)."""
        if self._start is None:
            self._start = now
        any_silent = bool(np.count_nonzero(self.silent))
        if any_silent:  # only a reported sender can be heard again
            newer = heard > self.last
            newer |= np.isnan(self.last) & ~np.isnan(heard)
            self.silent &= ~newer
            any_silent = bool(np.count_nonzero(self.silent))
        self.last = np.fmax(self.last, heard)
        if self._all_heard:  # last has no NaN (fmax keeps it so): since is last itself
            since = self.last
        else:
            never = np.isnan(self.last)
            since = np.where(never, self._start, self.last)
            self._all_heard = not np.count_nonzero(never)
        new = now - since > self.silence_after
        if any_silent:
            new &= ~self.silent
        if not np.count_nonzero(new):
            return []
        self.silent |= new
        out = np.nonzero(new)[0].tolist()
        self.reported += len(out)
        return out
