"""The safety filter's state board: what every robot tells the others about where it is.

Same semantics as the team bus (host.team.bus; docs/architecture.md principle 5): a robot
publishes its state during tick k, :meth:`SafetyBoard.deliver` at the end of the tick makes
every state published since the previous delivery visible at once, and the board keeps the
newest state per sender (a retained topic), so robot i's filter at tick k + 1 sees robot j's
state of tick k, or an older one when that was lost.  One state per robot, as arrays over the
B robots (row = the robot's row in the team):

    p      (B, 2)  the point ahead of the axle, m (host.control.safety_filter)
    u      (B, 2)  its velocity from the measured wheel speeds, m/s
    cap    (B,)    capability: the smaller θ̂ of its wheels (1 healthy, 0 cannot move)
    coop   (B,)    it cooperates (a member of the formation that is driven)
    known  (B,)    it has a pose at all (an estimator without a first measurement has none)
    t_pub  (B,)    when it published, s on the controller's time scale
    age    (B,)    how old its pose estimate was then: time since its last measurement, s

A state with a non-finite number is refused (counted in ``refused``), the older one stays; so
does a lost one (``drop(row)`` returns True: tests lose states deterministically).  A robot that
never published is unknown (``known`` False, never an obstacle: there is nothing to avoid).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


class SafetyBoard:
    """The retained state of B robots; see the module docstring."""

    def __init__(self, n: int) -> None:
        self.n = n
        self.p = np.zeros((n, 2))
        self.u = np.zeros((n, 2))
        self.cap = np.ones(n)
        self.coop = np.zeros(n, dtype=bool)
        self.known = np.zeros(n, dtype=bool)
        self.t_pub = np.zeros(n)
        self.age = np.zeros(n)
        self.t_measured = np.full(n, -np.inf)  # (B,) each robot's last measured estimate, s
        self.refused = 0
        self.dropped = 0
        self.drop: Callable[[int], bool] | None = None
        self._pending: tuple[np.ndarray, ...] | None = None

    def publish(self, p: np.ndarray, u: np.ndarray, cap: np.ndarray, coop: np.ndarray, known: np.ndarray,
                measured: np.ndarray, t: float) -> None:
        """Every robot's state of this tick (shapes as in the module docstring; measured (B,) its
        estimate had a measurement this tick).  Visible after :meth:`deliver`."""
        self.t_measured = np.where(measured, t, self.t_measured)
        age = np.where(np.isfinite(self.t_measured), t - self.t_measured, np.inf)
        self._pending = (p.copy(), u.copy(), cap.copy(), coop.copy(), known.copy(), age)

    def deliver(self, t: float) -> None:
        """Make the states published since the last delivery visible (end of the tick at ``t``)."""
        if self._pending is None:
            return
        p, u, cap, coop, known, age = self._pending
        self._pending = None
        ok = known & np.isfinite(p).all(axis=1) & np.isfinite(u).all(axis=1) & np.isfinite(cap)
        every = np.count_nonzero(ok) == self.n
        if not every:
            self.refused += int((known & ~ok).sum())
        if self.drop is not None:
            lost = np.array([bool(ok[r]) and self.drop(r) for r in range(self.n)], dtype=bool)
            self.dropped += int(lost.sum())
            ok &= ~lost
            every = np.count_nonzero(ok) == self.n
        if every:  # every state taken (the usual tick): whole-array writes, the masked writes' values
            self.p[...] = p
            self.u[...] = u
            self.cap[...] = cap
            self.coop[...] = coop
            self.known[...] = True
            self.t_pub[...] = t
            self.age[...] = age
            return
        self.p[ok] = p[ok]
        self.u[ok] = u[ok]
        self.cap[ok] = cap[ok]
        self.coop[ok] = coop[ok]
        self.known[ok] = True
        self.t_pub[ok] = t
        self.age[ok] = age[ok]
