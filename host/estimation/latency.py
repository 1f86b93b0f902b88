"""The fusion horizon's inputs: run the EKF banks ``lag`` ticks behind now, control at the present.

:class:`DelayedInputs` keeps the healthy-motor twin's inputs for the last lag + 1 intervals (the
fusion horizon, host.estimation.fusion): the oldest feeds the EKF prediction, so the model and the
samples fused there refer to the same instant; the newer ones carry the estimate forward to the
present for the controller (:func:`predict_pose`, the output predictor).  Each interval is named
by the tick that integrated it and knows its end time (controller time), which is how a sample's
time finds its interval.  Where a robot reports the duty it really applied since some time
(host.runtime.input_gate.AppliedDuty), the intervals from then up to the report's sample are
corrected and the twin re-integrated from the oldest one (:meth:`DelayedInputs.apply_reports`).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from host.control.motor_model import HealthyMotorTwin
from host.estimation import est_kernel


@dataclass(slots=True)
class Interval:
    omega0: np.ndarray  # (B, 2) twin speeds at the start
    duty: np.ndarray  # (B, 2) duties applied, fractions in [−1, 1]
    dt: float  # s
    supply: np.ndarray | None  # (B,) battery voltages (None: nominal)
    mean: np.ndarray  # (B, 2) twin speeds averaged over the interval
    end: np.ndarray  # (B, 2) twin speeds at the end
    drive0: np.ndarray  # (B, 2) drive-induced part of omega0 (θ scales only this part)
    drive_mean: np.ndarray  # (B, 2) drive-induced part of mean
    drive_end: np.ndarray  # (B, 2) drive-induced part of end
    tick: int = 0  # the controller tick that integrated this interval
    t_end: float = 0.0  # s, controller time at its end


class DelayedInputs:
    def __init__(self, twin: HealthyMotorTwin, n_robots: int, lag: int, history: int = 0) -> None:
        self.twin = twin
        self.lag = lag
        self.n = n_robots
        # the fusion window (lag + 1 intervals) and, before it, ``history`` intervals already fused
        # that a late report of the applied duty may still correct (the twin is re-integrated over
        # them; a burst of lost exchanges is longer than the fusion window)
        self.window: deque[Interval] = deque(maxlen=lag + 1 + history)
        self._now = np.zeros((n_robots, 2))  # (B, 2) twin speeds at the present
        self._now_drive = np.zeros((n_robots, 2))  # (B, 2) their drive-induced part
        # queued by report(): (robot, duty, stamp, span)
        self._reports: list[tuple[int, tuple[float, float], float, tuple[float, float] | None]] = []
        self._report_tick = [-1] * n_robots  # per robot, the tick of its newest report's sample
        self._ordered = True  # every push's tick >= the previous one's (the controller's): the window's
        # ticks then increase, and apply_reports walks only the intervals a report covers
        self._twin_lib = est_kernel.twin_lib(twin)  # the twin's step compiled (the same floats), or None
        self._twin_of_lib = twin
        self._twin_params = est_kernel._motor_params(twin) if self._twin_lib is not None else None

    def _step_parts(self, w0: np.ndarray, wd0: np.ndarray, duty: np.ndarray, dt: float,
                    supply: np.ndarray | None) -> tuple[np.ndarray, ...]:
        """The twin's step_parts (compiled, host.estimation.est_kernel, when it reproduces them)."""
        if self._twin_lib is not None and self.twin is self._twin_of_lib:
            return est_kernel.twin_step(self._twin_lib, self.twin, w0, wd0, duty, dt, supply,
                                        self._twin_params)
        return self.twin.step_parts(w0, wd0, duty, dt, supply)

    def push(self, duty: np.ndarray, dt: float, supply: np.ndarray | None = None, tick: int = 0,
             t_end: float = 0.0) -> None:
        """A new interval, ending now (controller time t_end, integrated by tick), with the duties
        commanded at its start (B, 2) and the battery voltages (B,) (None: nominal)."""
        if self.window and tick <= self.window[-1].tick:
            self._ordered = False
        sup = None if supply is None else supply.copy()
        mean, end, d_mean, d_end = self._step_parts(self._now, self._now_drive, duty, dt, sup)
        self.window.append(Interval(self._now, duty.copy(), dt, sup, mean, end, self._now_drive, d_mean,
                                    d_end, tick, t_end))
        self._now, self._now_drive = end, d_end

    def sampled(self) -> Interval | None:
        """The interval ending at the newest sample's time (None while fewer than lag + 1 exist)."""
        return self.window[-self.lag - 1] if len(self.window) >= self.lag + 1 else None

    def newer(self) -> list[Interval]:
        """The intervals after the sampled one, oldest first (lag of them once the window is full)."""
        w = list(self.window)
        if len(w) < self.lag + 1:
            return w
        return w[len(w) - self.lag:]

    def fusion_window(self) -> list[Interval]:
        """The sampled interval and the newer ones, oldest first (up to lag + 1)."""
        w = list(self.window)
        return w[max(len(w) - self.lag - 1, 0):]

    def tick_at(self, stamp: float) -> int | None:
        """The tick of the interval (history included) whose end is nearest to stamp; None when stamp
        lies more than half an interval after the newest end; the oldest interval's tick − 1 when
        it lies more than half an interval before the oldest end (before the window)."""
        w = self.window
        if not w or stamp > w[-1].t_end + 0.5 * w[-1].dt:
            return None
        if stamp < w[0].t_end - 0.5 * w[0].dt:
            return w[0].tick - 1
        best, best_d = w[-1].tick, abs(w[-1].t_end - stamp)
        for iv in reversed(w):  # the usual stamp is recent: search from the newest
            d = abs(iv.t_end - stamp)
            if d > best_d:
                break
            best, best_d = iv.tick, d
        return best

    def report(self, robot: int, duty: tuple[float, float], stamp: float,
               span: tuple[float, float] | None = None) -> None:
        """A robot's sample taken at stamp says it applied duty from span[0] to span[1], then nothing
        (its command expired) up to stamp (None: duty since its previous report, up to stamp);
        queued for :meth:`apply_reports`."""
        self._reports.append((robot, duty, stamp, span))

    def report_rows(self, rows: Sequence[int], duties: np.ndarray, stamps: Sequence[float],
                    spans: Sequence[tuple[float, float] | None] | None = None) -> None:
        """:meth:`report` for several samples at once, in order: rows (P,) robot rows, duties (P, 2),
        stamps (P,), spans (P,) (None: every span None)."""
        duty_list = np.asarray(duties, dtype=float).reshape(len(rows), 2).tolist()
        span_list = [None] * len(rows) if spans is None else spans
        for robot, duty, stamp, span in zip(rows, duty_list, stamps, span_list, strict=True):
            self._reports.append((int(robot), (duty[0], duty[1]), float(stamp), span))

    def apply_reports(self) -> bool:
        """Put the queued reports on the intervals they cover, in arrival order: the duty on the
        intervals after the one ending at span's since, up to the one ending at its until, (0, 0)
        on those after, up to the sample's.  True if any interval changed (then the twin has been
        re-integrated).  A report covers intervals whether or not its sample is still young enough
        to be fused: a sample too old for the fusion window still says what the robot applied."""
        changed = False
        first = len(self.window)  # the oldest interval changed (window index), when the ticks are ordered
        last = self._report_tick
        off = (0.0, 0.0)
        memo: dict[float, int | None] = {}  # stamp -> tick_at(stamp): pure here, the team's stamps repeat

        def tick_at(stamp: float) -> int | None:
            if stamp in memo:
                return memo[stamp]
            got = memo[stamp] = self.tick_at(stamp)
            return got

        for robot, duty, stamp, span in self._reports:
            end = tick_at(stamp)
            if end is None or (span is None and end <= last[robot]):
                continue
            if span is None:
                start, until = last[robot], end
            else:
                start, until = tick_at(span[0]), tick_at(span[1])
                if start is None or until is None:
                    continue
            if self._ordered:  # newest first, down to the first interval the report does not cover
                w = self.window
                for i in range(len(w) - 1, -1, -1):
                    iv = w[i]
                    if iv.tick <= start:
                        break
                    if iv.tick <= end and _override(iv, robot, duty if iv.tick <= until else off):
                        changed = True
                        first = min(first, i)
            else:
                for iv in self.window:
                    if start < iv.tick <= end:
                        changed = self.override(robot, duty if iv.tick <= until else off, iv.tick) or changed
            last[robot] = max(last[robot], end)
        self._reports.clear()
        if changed:
            # from the oldest interval changed: the twin is pure, so the intervals before it come out
            # the same (what reintegrate() from the window's start computes, bit for bit)
            self.reintegrate(first if self._ordered else 0)
        return changed

    def override(self, robot: int, duty: tuple[float, float], tick: int | None = None) -> bool:
        """The robot says it applied duty over the interval of tick (None: the sampled one); True if
        that changed anything (then call :meth:`reintegrate`)."""
        iv = self.sampled() if tick is None else next((w for w in self.window if w.tick == tick), None)
        return iv is not None and _override(iv, robot, duty)

    def reintegrate(self, first: int = 0) -> None:
        """Recompute the twin over the window (history included) from interval ``first`` on (0: from
        its oldest start; a later one when the intervals before it are unchanged)."""
        w = self.window
        omega, drive = w[first].omega0, w[first].drive0
        for i in range(first, len(w)):
            iv = w[i]
            iv.omega0, iv.drive0 = omega, drive
            iv.mean, iv.end, iv.drive_mean, iv.drive_end = self._step_parts(omega, drive, iv.duty, iv.dt,
                                                                           iv.supply)
            omega, drive = iv.end, iv.drive_end
        self._now, self._now_drive = omega, drive

    @property
    def now(self) -> np.ndarray:
        """Twin wheel speeds at the present, (B, 2)."""
        return self._now

    @property
    def now_drive(self) -> np.ndarray:
        """Their drive-induced part, (B, 2)."""
        return self._now_drive


def _override(iv: Interval, robot: int, duty: tuple[float, float]) -> bool:
    """Set robot's duty over iv; True if that changed it."""
    row = iv.duty[robot].tolist()  # Python floats: the same comparison, without numpy scalars
    if row[0] == duty[0] and row[1] == duty[1]:
        return False
    iv.duty[robot] = duty
    return True


def predict_pose(pose: np.ndarray, scale: np.ndarray, intervals: list[Interval], r: float,
                 L: float) -> np.ndarray:
    """:func:`predict_pose_reference`, compiled (host.estimation.est_kernel, the same floats) when the
    kernel loads; else the numpy reference."""
    lib = est_kernel.helpers()
    if lib is None:
        return predict_pose_reference(pose, scale, intervals, r, L)
    return est_kernel.predict_pose(lib, pose, scale, [iv.mean for iv in intervals],
                                   [iv.drive_mean for iv in intervals], [iv.dt for iv in intervals], r, L)


def predict_pose_reference(pose: np.ndarray, scale: np.ndarray, intervals: list[Interval], r: float,
                           L: float) -> np.ndarray:
    """Carry poses (B, 3) forward over intervals with wheel speeds mean + (scale − 1) ⊙ drive_mean
    (scale (B, 2) = θ̂ of the isolated wheel, else 1), with the EKF's own kinematic step; (B, 3)."""
    out = pose.copy()
    for iv in intervals:
        u = iv.mean + (scale - 1.0) * iv.drive_mean
        v = 0.5 * r * (u[:, 0] + u[:, 1])
        w = r / (2.0 * L) * (u[:, 0] - u[:, 1])
        out[:, 0] += iv.dt * v * np.cos(out[:, 2])
        out[:, 1] += iv.dt * v * np.sin(out[:, 2])
        out[:, 2] += iv.dt * w
    out[:, 2] = np.remainder(out[:, 2] + np.pi, 2 * np.pi) - np.pi
    return out
