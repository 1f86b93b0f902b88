"""Team paths, formation offsets, the Kanayama tracker, inverse kinematics and the time scaling."""

from __future__ import annotations

import math

import pytest

from host.control.config import TrackerConfig
from host.control.formation import FormationConfig, RobotReference, assign_offset, robot_reference
from host.control.tracker import kanayama, wheel_speeds
from host.control.trajectory import CirclePath, LinePath, PathClock, TrajectoryConfig, WaypointPath
from host.errors import ConfigError, ControlError

PATHS = [
    LinePath(0.0, 0.0, 0.3, 0.2, 5.0),
    CirclePath(1.0, -1.0, 1.5, 0.2),
    WaypointPath(((0.0, 0.0), (2.0, 0.0), (3.0, 1.5), (1.0, 3.0)), 0.2),
]


@pytest.mark.parametrize("path", PATHS)
def test_derivatives_match_finite_differences(path) -> None:
    h = 1e-5
    for s in (0.3, 4.1, 11.7, 17.2):
        if s + h >= path.duration:
            continue
        a, b, p = path.sample(s - h), path.sample(s + h), path.sample(s)
        assert p.dx == pytest.approx((b.x - a.x) / (2 * h), abs=1e-6)
        assert p.dy == pytest.approx((b.y - a.y) / (2 * h), abs=1e-6)
        assert p.ddx == pytest.approx((b.dx - a.dx) / (2 * h), abs=1e-4)
        assert p.ddy == pytest.approx((b.dy - a.dy) / (2 * h), abs=1e-4)
        assert p.psi == pytest.approx(math.atan2(p.dy, p.dx))
        assert p.psi_rate == pytest.approx(math.remainder(b.psi - a.psi, 2 * math.pi) / (2 * h), abs=1e-4)
        assert p.psi_acc == pytest.approx((b.psi_rate - a.psi_rate) / (2 * h), abs=1e-3)


@pytest.mark.parametrize("path", PATHS)
@pytest.mark.parametrize("offset", [(0.3, 0.0), (0.0, -0.3), (-0.2, 0.25)])
def test_offset_reference_heading_speed_and_turn_rate_match_finite_differences(path, offset) -> None:
    h, rate = 1e-5, 0.7
    for s in (0.3, 4.1, 11.7):
        if s + h >= path.duration:
            continue
        a, b, r = (robot_reference(path, s + d, rate, offset) for d in (-h, h, 0.0))
        vx, vy = (b.x - a.x) / (2 * h), (b.y - a.y) / (2 * h)
        assert r.v == pytest.approx(math.hypot(vx, vy) * rate, rel=1e-5)
        assert r.phi == pytest.approx(math.atan2(vy, vx), abs=1e-6)
        assert r.omega == pytest.approx(math.remainder(b.phi - a.phi, 2 * math.pi) / (2 * h) * rate, abs=1e-4)


def test_waypoints_pass_through_their_points_and_stop_at_the_end() -> None:
    pts = ((0.0, 0.0), (2.0, 0.0), (3.0, 1.5))
    path = WaypointPath(pts, 0.25)
    for t, pt in zip(path.times, pts, strict=True):
        smp = path.sample(t - 1e-12 if t == path.duration else t)
        assert (smp.x, smp.y) == pytest.approx(pt, abs=1e-9)
    end = path.sample(path.duration + 5)
    assert (end.x, end.y, end.dx, end.dy) == (3.0, 1.5, 0.0, 0.0)
    with pytest.raises(ControlError):
        WaypointPath(((0.0, 0.0),), 0.2)


def test_circle_offsets_change_speed_with_the_radius() -> None:
    path = CirclePath(0.0, 0.0, 1.5, 0.2, ccw=True)
    inner = robot_reference(path, 3.0, 1.0, (0.0, 0.3))  # left of a ccw circle: inside
    outer = robot_reference(path, 3.0, 1.0, (0.0, -0.3))
    assert inner.v == pytest.approx(0.2 * 1.2 / 1.5, rel=1e-9)
    assert outer.v == pytest.approx(0.2 * 1.8 / 1.5, rel=1e-9)
    assert inner.omega == pytest.approx(0.2 / 1.5, rel=1e-4)
    assert math.hypot(inner.x, inner.y) == pytest.approx(1.2)


def test_time_scaling_slows_the_reference_and_the_clock() -> None:
    path = LinePath(0.0, 0.0, 0.0, 0.2)
    clock = PathClock()
    for _ in range(100):
        clock.advance(0.01, zeta_team=0.4)
    assert clock.s == pytest.approx(0.6)
    ref = robot_reference(path, clock.s, clock.rate, (0.0, 0.0))
    assert ref.v == pytest.approx(0.2 * 0.6) and ref.x == pytest.approx(0.12)


def test_formation_slots_and_assignment() -> None:
    cfg = FormationConfig(radius=0.3)
    square = cfg.slots(4)
    assert square[0] == pytest.approx((0.3, 0.0)) and square[1] == pytest.approx((0.0, 0.3), abs=1e-12)
    # robot 2 excluded: 1, 3, 4 take the three slots of the triangle in id order
    tri = cfg.slots(3)
    assert assign_offset(cfg, [4, 1, 3], 3) == tri[1]
    planned = FormationConfig(plans=(((0.0, 0.0),), ((0.0, 0.2), (0.0, -0.2))))
    assert assign_offset(planned, [3, 1], 3) == (0.0, -0.2)
    with pytest.raises(ConfigError, match=r"plans\[1\]"):
        FormationConfig(plans=(((0.0, 0.0),), ((0.0, 0.2),)))


def test_kanayama_with_zero_error_passes_the_reference_through() -> None:
    ref = RobotReference(1.0, 2.0, 0.5, 0.2, 0.1)
    assert kanayama(ref, 1.0, 2.0, 0.5, TrackerConfig()) == pytest.approx((0.2, 0.1))


def test_kanayama_by_hand() -> None:
    cfg = TrackerConfig(k_x=3.0, k_y=40.0, k_phi=12.0, v_max=1.0)
    ref = RobotReference(0.1, 0.05, 0.2, 0.2, 0.1)
    v, w = kanayama(ref, 0.0, 0.0, 0.0, cfg)
    ex, ey, ephi = 0.1, 0.05, 0.2  # heading 0: the robot frame is the world frame
    assert v == pytest.approx(0.2 * math.cos(ephi) + 3.0 * ex)
    assert w == pytest.approx(0.1 + 0.2 * (40.0 * ey + 12.0 * math.sin(ephi)))


def test_inverse_kinematics_and_saturation_keep_the_curvature() -> None:
    r, L = 0.033, 0.07
    wr, wl = wheel_speeds(0.2, 0.5, r, L, 100.0)
    assert r / 2 * (wr + wl) == pytest.approx(0.2) and r / (2 * L) * (wr - wl) == pytest.approx(0.5)
    wr2, wl2 = wheel_speeds(0.4, 1.0, r, L, 9.5)
    assert max(abs(wr2), abs(wl2)) == pytest.approx(9.5)
    assert wr2 / wl2 == pytest.approx(wr / wl)


def test_trajectory_config_from_dict_names_bad_keys() -> None:
    cfg = TrajectoryConfig.from_dict({"kind": "waypoints", "waypoints": [[0, 0], [1, 0]], "speed": 0.1})
    assert cfg.waypoints == ((0.0, 0.0), (1.0, 0.0))
    assert cfg.build().sample(5.0).x == pytest.approx(0.5)
    assert TrajectoryConfig.from_dict({"kind": "line", "length": float("inf")}).build().duration == math.inf
    with pytest.raises(ConfigError, match=r"TrajectoryConfig\.sped"):
        TrajectoryConfig.from_dict({"sped": 0.1})
    with pytest.raises(ConfigError, match=r"trajectory\.kind"):
        TrajectoryConfig.from_dict({"kind": "spiral"})
    with pytest.raises(ConfigError, match=r"TrajectoryConfig\.speed"):
        TrajectoryConfig.from_dict({"speed": "fast"})
