"""Team trajectories p(s) in the plane, parametrised by nominal time s (seconds at full speed).

Every path returns a :class:`PathSample`: position, its first and second derivatives in s, and the
path heading ψ with its rate dψ/ds.  After a finite path's end the sample holds the end point with
zero derivatives and the final heading.  The (1 − ζ) slowdown is applied by the caller as a time
scaling ds/dt = 1 − ζ (:class:`PathClock`), so the path itself never changes.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Protocol

from host.errors import ControlError
from host.estimation.config_dict import ConfigBase, require


@dataclass(slots=True)
class PathSample:
    x: float
    y: float
    dx: float  # dp/ds, m per nominal second
    dy: float
    ddx: float  # d²p/ds²
    ddy: float
    psi: float  # path heading, rad
    psi_rate: float  # dψ/ds, rad per nominal second
    psi_acc: float = 0.0  # d²ψ/ds²


class TeamPath(Protocol):
    duration: float  # nominal seconds; math.inf for a closed loop

    def sample(self, s: float) -> PathSample: ...


def _moving(x: float, y: float, dx: float, dy: float, ddx: float, ddy: float, dddx: float,
            dddy: float) -> PathSample:
    n2 = dx * dx + dy * dy
    cross = dx * ddy - dy * ddx
    rate = cross / n2
    acc = (dx * dddy - dy * dddx) / n2 - cross * 2.0 * (dx * ddx + dy * ddy) / (n2 * n2)
    return PathSample(x, y, dx, dy, ddx, ddy, math.atan2(dy, dx), rate, acc)


@dataclass(frozen=True)
class LinePath:
    x0: float
    y0: float
    heading: float
    speed: float
    length: float = math.inf

    @property
    def duration(self) -> float:
        return self.length / self.speed

    def sample(self, s: float) -> PathSample:
        c, sn = math.cos(self.heading), math.sin(self.heading)
        t = min(max(s, 0.0), self.duration)
        x, y = self.x0 + self.speed * t * c, self.y0 + self.speed * t * sn
        if s >= self.duration:
            return PathSample(x, y, 0.0, 0.0, 0.0, 0.0, self.heading, 0.0)
        return PathSample(x, y, self.speed * c, self.speed * sn, 0.0, 0.0, self.heading, 0.0)


@dataclass(frozen=True)
class CirclePath:
    cx: float
    cy: float
    radius: float
    speed: float
    start_angle: float = -math.pi / 2  # polar angle of the start point around the centre
    ccw: bool = True
    duration: float = math.inf

    def sample(self, s: float) -> PathSample:
        w = (1.0 if self.ccw else -1.0) * self.speed / self.radius
        t = min(max(s, 0.0), self.duration)
        a = self.start_angle + w * t
        R = self.radius
        x, y = self.cx + R * math.cos(a), self.cy + R * math.sin(a)
        dx, dy = -R * w * math.sin(a), R * w * math.cos(a)
        if s >= self.duration:
            return PathSample(x, y, 0.0, 0.0, 0.0, 0.0, math.atan2(dy, dx), 0.0)
        return PathSample(x, y, dx, dy, -R * w * w * math.cos(a), -R * w * w * math.sin(a),
                          math.atan2(dy, dx), w)


class WaypointPath:
    """A C¹ cubic Hermite curve through waypoints, in time (Catmull-Rom tangents; segment k lasts
    chord_k / speed).  End tangents point along the first and last chord at the nominal speed."""

    def __init__(self, points: tuple[tuple[float, float], ...], speed: float) -> None:
        if len(points) < 2:
            raise ControlError("a waypoint path needs at least two points")
        if speed <= 0:
            raise ControlError(f"waypoint speed must be > 0, got {speed}")
        self.points = points
        self.times = [0.0]
        for (x0, y0), (x1, y1) in itertools.pairwise(points):
            chord = math.hypot(x1 - x0, y1 - y0)
            if chord <= 0:
                raise ControlError(f"repeated waypoint {points}")
            self.times.append(self.times[-1] + chord / speed)
        n = len(points)
        self.tangents: list[tuple[float, float]] = []
        for k in range(n):
            a, b = max(k - 1, 0), min(k + 1, n - 1)
            dt = self.times[b] - self.times[a]
            self.tangents.append(((points[b][0] - points[a][0]) / dt, (points[b][1] - points[a][1]) / dt))
        self.duration = self.times[-1]

    def sample(self, s: float) -> PathSample:
        if s >= self.duration:
            x, y = self.points[-1]
            tx, ty = self.tangents[-1]
            return PathSample(x, y, 0.0, 0.0, 0.0, 0.0, math.atan2(ty, tx), 0.0)
        s = max(s, 0.0)
        k = 0
        while self.times[k + 1] <= s:
            k += 1
        t0, t1 = self.times[k], self.times[k + 1]
        h = t1 - t0
        u = (s - t0) / h
        (x0, y0), (x1, y1) = self.points[k], self.points[k + 1]
        (m0x, m0y), (m1x, m1y) = self.tangents[k], self.tangents[k + 1]
        h00, h10, h01, h11 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u, -2 * u**3 + 3 * u**2, u**3 - u**2
        d00, d10, d01, d11 = 6 * u**2 - 6 * u, 3 * u**2 - 4 * u + 1, -6 * u**2 + 6 * u, 3 * u**2 - 2 * u
        e00, e10, e01, e11 = 12 * u - 6, 6 * u - 4, -12 * u + 6, 6 * u - 2
        x = h00 * x0 + h10 * h * m0x + h01 * x1 + h11 * h * m1x
        y = h00 * y0 + h10 * h * m0y + h01 * y1 + h11 * h * m1y
        dx = (d00 * x0 + d10 * h * m0x + d01 * x1 + d11 * h * m1x) / h
        dy = (d00 * y0 + d10 * h * m0y + d01 * y1 + d11 * h * m1y) / h
        ddx = (e00 * x0 + e10 * h * m0x + e01 * x1 + e11 * h * m1x) / h**2
        ddy = (e00 * y0 + e10 * h * m0y + e01 * y1 + e11 * h * m1y) / h**2
        dddx = (12 * x0 + 6 * h * m0x - 12 * x1 + 6 * h * m1x) / h**3
        dddy = (12 * y0 + 6 * h * m0y - 12 * y1 + 6 * h * m1y) / h**3
        return _moving(x, y, dx, dy, ddx, ddy, dddx, dddy)


@dataclass(frozen=True)
class TrajectoryConfig(ConfigBase):
    """Which team path to follow: kind 'line', 'circle' or 'waypoints'."""

    kind: str = "circle"
    speed: float = 0.2  # m/s at full speed
    x0: float = 0.0  # line start / circle centre
    y0: float = 0.0
    heading: float = 0.0  # line heading, rad
    length: float = math.inf  # line length, m
    radius: float = 1.5  # circle radius, m
    start_angle: float = -math.pi / 2
    ccw: bool = True
    duration: float = math.inf  # circle: nominal seconds before it stops
    waypoints: tuple[tuple[float, float], ...] = ()

    def __post_init__(self) -> None:
        require(self.kind in ("line", "circle", "waypoints"), "trajectory.kind",
                f"must be line, circle or waypoints, got {self.kind!r}")
        require(self.speed > 0, "trajectory.speed", "must be > 0")
        require(self.radius > 0, "trajectory.radius", "must be > 0")
        require(self.length > 0, "trajectory.length", "must be > 0")
        require(self.kind != "waypoints" or len(self.waypoints) >= 2, "trajectory.waypoints",
                "needs at least two points")

    def build(self) -> TeamPath:
        path: TeamPath
        if self.kind == "line":
            path = LinePath(self.x0, self.y0, self.heading, self.speed, self.length)
        elif self.kind == "circle":
            path = CirclePath(self.x0, self.y0, self.radius, self.speed, self.start_angle, self.ccw,
                              self.duration)
        else:
            path = WaypointPath(self.waypoints, self.speed)
        return CachedPath(path)


class CachedPath:
    """Memoises the last few samples of a path: every agent samples the shared team path at the
    same s each tick, so this turns N evaluations into one.  Pure: the cache holds only values of
    the (immutable) path's function."""

    def __init__(self, path: TeamPath, size: int = 8) -> None:
        self.path = path
        self.duration = path.duration
        self._cache: dict[float, PathSample] = {}
        self._size = size

    def sample(self, s: float) -> PathSample:
        hit = self._cache.get(s)
        if hit is None:
            if len(self._cache) >= self._size:
                self._cache.pop(next(iter(self._cache)))
            hit = self._cache[s] = self.path.sample(s)
        return hit


class PathClock:
    """The path parameter s with ds/dt = 1 − ζ_team (the partial-fault slowdown as time scaling)."""

    def __init__(self, s0: float = 0.0) -> None:
        self.s = s0
        self.rate = 1.0

    def advance(self, dt: float, zeta_team: float) -> float:
        self.rate = min(max(1.0 - zeta_team, 0.0), 1.0)
        self.s += self.rate * dt
        return self.s
