"""The delayed fusion horizon's sample buffer: every sample waits here until the horizon reaches it.

The EKF banks run ``horizon_ticks`` behind the present (PX4 EKF2's "fusion time horizon",
docs/estimator.md "Delays").  Time is cut into the controller's tick intervals, each named by the
tick number that integrated it (:class:`host.estimation.latency.Interval`); a sample belongs to the
interval whose *end* is nearest to its sample time (its *slot*), because the banks' state after
predicting through that interval is the state at that instant.  Per robot and slot the buffer holds
one measurement vector in the M = 6 layout (process_model: x, y, φ, ω_R, ω_L, g_z), NaN where
nothing was measured, filled component group by component group (pose from POSE, wheels and gyro
from TELEMETRY), whatever order the samples arrive in.

What happens to a sample (counters per robot, :class:`FusionCounters`):

* its slot is in the window (horizon .. now): stored; fused when the horizon reaches the slot;
* its slot is before the horizon (arrived later than the lag): ``too_old``, dropped, never fused as
  current;
* its time is after now (a clock mapping gone wrong): ``future``, dropped;
* its slot already holds the same group with the same sample time: ``duplicate``, dropped;
* its slot already holds the same group from another sample time (two samples nearer to one
  interval end than to any other): ``superseded`` counts the one dropped, and the kept one is the
  sample whose time is nearer to the slot's end;
* its time bound is wider than ``max_clock_uncertainty_s``: ``unbounded``, dropped.

Two ways in, the same buffer: :meth:`SampleBuffer.add` stores one group of one sample (the plain
reference, one call per group), :meth:`SampleBuffer.add_sample` a whole sample (its TELEMETRY part
and its pose) in one call, with the common case (a fresh slot in the window) on a short path and
anything else handed to :meth:`add` itself; tests/controller/test_tick_glue.py runs both on the
same samples (late, duplicated, out-of-order, unbounded, too old, future) and compares the buffers
and counters.

Pure bookkeeping: no clock is read; the same calls give the same buffer, so replay is bit-exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from host.estimation import process_model as pm

GROUPS = {"pose": pm.POSE, "wheels": pm.WHEELS, "gyro": pm.GYRO}
_GROUP_INDEX = {"pose": 0, "wheels": 1, "gyro": 2}  # where a group's sample time is kept in _Slot.stamps
_W0, _W1 = pm.WHEELS
(_GZ,) = pm.GYRO
_PX, _PY, _PPHI = pm.POSE


@dataclass
class FusionCounters:
    """Per-robot totals of what the buffer did with the samples (all ints)."""

    stored: int = 0
    fused: int = 0  # slots fused (one per robot and step with anything in it)
    too_old: int = 0
    future: int = 0
    duplicate: int = 0
    superseded: int = 0
    unbounded: int = 0

    def as_dict(self) -> dict[str, int]:
        return {k: int(v) for k, v in self.__dict__.items()}


class _Slot:
    """One robot's samples for one interval (a plain class with slots: one is made per robot and tick)."""

    __slots__ = ("stamps", "y")

    def __init__(self) -> None:
        self.y = [math.nan] * pm.DIM_Y  # (6,) as a list, NaN where nothing is stored
        self.stamps: list[float | None] = [None, None, None]  # (3,) sample time of the stored pose,
        # wheels, gyro (None: nothing stored)


class SampleBuffer:
    """Samples of B robots waiting for the fusion horizon, keyed by (robot row, slot tick)."""

    def __init__(self, n_robots: int, max_clock_uncertainty_s: float) -> None:
        self.n = n_robots
        self.max_uncertainty = max_clock_uncertainty_s
        self._slots: list[dict[int, _Slot]] = [{} for _ in range(n_robots)]
        self.counters = [FusionCounters() for _ in range(n_robots)]

    def slot_of(self, stamp: float, ends: list[tuple[int, float]], now: float, dt: float) -> int | None:
        """The slot (tick id) of a sample taken at stamp, or None if it is outside the window.

        ends: (tick id, end time) of the intervals in the window, oldest (the horizon) first; now is
        the newest end time and dt the nominal tick.  Returns -1 for a sample older than the horizon
        and -2 for one later than now (by more than half a tick).
        """
        if stamp > now + 0.5 * dt:
            return -2
        if not ends or stamp < ends[0][1] - 0.5 * dt:
            return -1
        best, best_d = ends[-1][0], math.inf
        for tick, t_end in reversed(ends):  # the usual sample is recent: search from the newest
            d = abs(t_end - stamp)
            if d >= best_d:
                break  # the end times increase, so the distance only grows from here
            best, best_d = tick, d
        return best

    def add(self, row: int, group: str, values: tuple[float, ...], stamp: float, slot: int,
            slot_end: float, uncertainty: float = 0.0) -> bool:
        """Store a sample's group ("pose", "wheels" or "gyro") in row's slot; False if it was dropped
        (and counted: see the module docstring).  slot is :meth:`slot_of`'s answer."""
        c = self.counters[row]
        if slot == -1:
            c.too_old += 1
            return False
        if slot == -2:
            c.future += 1
            return False
        if not uncertainty <= self.max_uncertainty:
            c.unbounded += 1
            return False
        for v in values:
            if not math.isfinite(v):
                return False
        slots = self._slots[row]
        s = slots.get(slot)
        if s is None:
            s = slots[slot] = _Slot()
        idx = GROUPS[group]
        g = _GROUP_INDEX[group]
        old = s.stamps[g]
        if old is not None:
            if old == stamp:
                c.duplicate += 1
                return False
            c.superseded += 1
            if abs(old - slot_end) <= abs(stamp - slot_end):
                return False
        s.stamps[g] = stamp
        for i, v in zip(idx, values, strict=True):
            s.y[i] = v
        c.stored += 1
        return True

    def add_sample(self, row: int, stamp: float, slot: int, slot_end: float, uncertainty: float,
                   omega_r: float, omega_l: float, gyro: float | None,
                   pose_stamp: float, pose_slot: int, pose_end: float,
                   x: float, y: float, phi: float, telemetry: bool, pose: bool) -> bool:
        """One sample at once, as :meth:`add` would store it group by group: its TELEMETRY part
        (``telemetry``: the wheels (omega_r, omega_l) and, unless ``gyro`` is None, the gyro, taken at
        stamp, in slot) and its pose (``pose``: (x, y, φ) taken at pose_stamp, in pose_slot, with no
        time bound of its own; the caller checked it is finite).  Returns whether the wheels were
        stored.  A group whose place in a slot of the window is free is written here; anything else
        (a slot outside the window, an unbounded or non-finite sample, a group already there) goes
        through :meth:`add`, so the buffer and its counters are the same as with :meth:`add` alone."""
        wheels_ok = False
        slots = self._slots[row]
        if telemetry:
            s = slots.get(slot)
            if (slot >= 0 and uncertainty <= self.max_uncertainty and math.isfinite(omega_r)
                    and math.isfinite(omega_l) and (gyro is None or math.isfinite(gyro))
                    and (s is None or (s.stamps[1] is None and (gyro is None or s.stamps[2] is None)))):
                if s is None:
                    s = slots[slot] = _Slot()
                c = self.counters[row]
                yv = s.y
                s.stamps[1] = stamp
                yv[_W0], yv[_W1] = omega_r, omega_l
                c.stored += 1
                if gyro is not None:
                    s.stamps[2] = stamp
                    yv[_GZ] = gyro
                    c.stored += 1
                wheels_ok = True
            else:
                wheels_ok = self.add(row, "wheels", (omega_r, omega_l), stamp, slot, slot_end, uncertainty)
                if gyro is not None:
                    self.add(row, "gyro", (gyro,), stamp, slot, slot_end, uncertainty)
        if pose:
            s = slots.get(pose_slot)
            if pose_slot >= 0 and (s is None or s.stamps[0] is None):
                if s is None:
                    s = slots[pose_slot] = _Slot()
                s.stamps[0] = pose_stamp
                yv = s.y
                yv[_PX], yv[_PY], yv[_PPHI] = x, y, phi
                self.counters[row].stored += 1
            else:
                self.add(row, "pose", (x, y, phi), pose_stamp, pose_slot, pose_end)
        return wheels_ok

    def take(self, slot: int) -> np.ndarray:
        """The measurement vectors of every robot for slot, (B, 6), NaN where nothing came; removes
        them and anything older (which can only be there if the window moved past it)."""
        empty = [math.nan] * pm.DIM_Y
        rows: list[list[float]] = []
        counters = self.counters
        for row, slots in enumerate(self._slots):
            s = slots.pop(slot, None)
            if s is None:
                rows.append(empty)
            else:
                rows.append(s.y)
                counters[row].fused += 1
            if slots and min(slots) < slot:
                for old in [k for k in slots if k < slot]:
                    del slots[old]
        return np.array(rows, dtype=float).reshape(self.n, pm.DIM_Y)

    def take_flags(self, slot: int) -> tuple[np.ndarray, list[bool]]:
        """:meth:`take` and, per row, whether anything came for slot ((B,) list): a stored group is
        always finite (:meth:`add` and :meth:`add_sample` drop non-finite values), so this is
        ``np.isfinite(y).any(axis=1)`` without the two array calls."""
        present = [slot in slots for slots in self._slots]
        return self.take(slot), present

    def clear(self, row: int) -> None:
        """Forget row's waiting samples (its filters restart)."""
        self._slots[row].clear()
