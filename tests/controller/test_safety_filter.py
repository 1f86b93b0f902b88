"""The collision-avoidance safety filter (host.control.safety_*; docs/safety.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from host.control.config import RobotModelConfig, SmcConfig, TrackerConfig
from host.control.safety_board import SafetyBoard
from host.control.safety_config import SafetyConfig
from host.control.safety_filter import SafetyFilter
from host.control.safety_qp import solve_closed_form, solve_daqp
from host.errors import ConfigError
from host.team.config import TeamControllerConfig
from sim_robot.physics import RobotParams, RobotState, step_robot

DT = 0.01


def make(n: int, **kw: object) -> SafetyFilter:
    return SafetyFilter(n, SafetyConfig(**kw), RobotModelConfig(), TrackerConfig(), SmcConfig())  # type: ignore[arg-type]


# -- configuration ---------------------------------------------------------------------------------


def test_defaults_are_valid_and_documented_limits_hold() -> None:
    cfg = TeamControllerConfig().safety
    assert not cfg.enabled  # opt-in (docs/safety.md §5)
    assert cfg.d_min >= 2 * cfg.robot_radius
    assert not cfg.has_arena


@pytest.mark.parametrize(("section", "key", "words"), [
    ({"d_min": 0.1}, "controller.safety.d_min", "radius sum"),
    ({"solver": "cvxopt"}, "controller.safety.solver", "closed_form"),
    ({"gamma": 0.0}, "controller.safety.gamma", "> 0"),
    ({"x_min": 1.0, "x_max": 0.0}, "controller.safety.x_min", "below"),
    ({"d_minn": 0.3}, "controller.safety.d_minn", "did you mean d_min"),
    ({"enabled": "yes"}, "controller.safety.enabled", "true or false"),
    ({"gamma": math.nan}, "controller.safety.gamma", "not a number"),
])
def test_bad_values_name_the_key(section: dict[str, object], key: str, words: str) -> None:
    with pytest.raises(ConfigError) as err:
        TeamControllerConfig.from_dict({"safety": section}, where="controller")
    assert err.value.key == key
    assert words in str(err.value)


def test_arena_bounds_take_infinity_only_as_unbounded() -> None:
    cfg = TeamControllerConfig.from_dict({"safety": {"x_min": -2.0, "x_max": math.inf}}, where="controller")
    assert cfg.safety.has_arena and cfg.safety.x_max == math.inf


# -- the QP ----------------------------------------------------------------------------------------


def _random_qp(rng: np.random.Generator) -> tuple[np.ndarray, ...]:
    m = int(rng.integers(1, 7))
    G = rng.standard_normal((m, 2))
    b = rng.standard_normal(m) * 2.0
    hi = rng.uniform(1.0, 9.5, 2)
    return rng.uniform(-12, 12, 2), G, b, -hi, hi


def test_closed_form_and_daqp_agree_on_random_problems() -> None:
    rng = np.random.default_rng(3)
    solved = both_none = 0
    for _ in range(400):
        x0, G, b, lo, hi = _random_qp(rng)
        a = solve_closed_form(x0, G, b, lo, hi)
        d = solve_daqp(x0, G, b, lo, hi)
        if a is None or d is None:
            assert a is None and d is None, (x0, G, b, lo, hi, a, d)
            both_none += 1
            continue
        solved += 1
        assert np.allclose(a, d, atol=1e-5), (a, d)
        assert (G @ a >= b - 1e-7).all() and (a >= lo - 1e-9).all() and (a <= hi + 1e-9).all()
    assert solved > 200 and both_none > 5  # both kinds of problem were drawn


def test_a_feasible_nominal_comes_back_unchanged() -> None:
    x0 = np.array([3.25, -1.5])
    out = solve_closed_form(x0, np.array([[1.0, 0.0]]), np.array([0.0]), np.array([-9.5, -9.5]),
                            np.array([9.5, 9.5]))
    assert out is not None and out[0] == 3.25 and out[1] == -1.5


def test_contradictory_rows_have_no_solution() -> None:
    G = np.array([[1.0, 0.0], [-1.0, 0.0]])
    assert solve_closed_form(np.zeros(2), G, np.array([1.0, 0.0]), -np.ones(2) * 9, np.ones(2) * 9) is None


# -- the board -------------------------------------------------------------------------------------


def test_board_refuses_non_finite_states_and_keeps_the_older_one() -> None:
    b = SafetyBoard(2)
    ones = np.ones(2, dtype=bool)
    b.publish(np.array([[0.0, 0.0], [1.0, 0.0]]), np.zeros((2, 2)), np.ones(2), ones, ones, ones, 0.01)
    b.deliver(0.01)
    b.publish(np.array([[0.5, 0.0], [np.nan, 0.0]]), np.zeros((2, 2)), np.ones(2), ones, ones, ones, 0.02)
    b.deliver(0.02)
    assert b.refused == 1
    assert b.p[0, 0] == 0.5 and b.p[1, 0] == 1.0 and b.t_pub[1] == 0.01


def test_a_lost_state_ages_and_an_unknown_robot_is_no_obstacle() -> None:
    b = SafetyBoard(3)
    b.drop = lambda row: row == 1
    known = np.array([True, True, False])
    yes = np.ones(3, dtype=bool)
    b.publish(np.zeros((3, 2)), np.zeros((3, 2)), np.ones(3), yes, known, yes, 0.01)
    b.deliver(0.01)
    assert b.dropped == 1 and list(b.known) == [True, False, False]


# -- closed loop: two robots, physics from sim_robot -------------------------------------------------


def _fly(filt: SafetyFilter | None, starts: list[tuple[float, float, float]], duty: list[tuple[float, float]],
         seconds: float, coop: list[bool] | None = None, theta: list[tuple[float, float]] | None = None,
         stale: set[int] | None = None) -> tuple[float, int, list[np.ndarray]]:
    """Robots driven by constant nominal duties through the filter (None: unfiltered); returns the
    smallest true centre distance, the ticks the filter changed something, the duties sent."""
    n = len(starts)
    states = [RobotState(x, y, phi, 0.0, 0.0) for x, y, phi in starts]
    params = RobotParams()
    nominal = np.rint(np.array(duty) * 255).astype(np.int64)
    th = np.ones((n, 2)) if theta is None else np.array(theta, dtype=float)
    co = np.ones(n, dtype=bool) if coop is None else np.array(coop)
    if filt is not None and stale:
        filt.board.drop = lambda row: row in stale
    d_min = math.inf
    active_ticks = 0
    sent = []
    for k in range(round(seconds / DT)):
        poses = np.array([[s.x, s.y, s.phi] for s in states])
        eta = np.array([[s.omega_r, s.omega_l] for s in states])
        if filt is None:
            out = nominal.copy()
        else:
            drive = co.copy()  # a non-cooperating robot is not driven by its own filter either
            out = filt.step(poses, eta, th, np.full(n, 6.0), nominal, drive, co, np.ones(n, bool),
                            np.ones(n, bool), DT, (k + 1) * DT)
            active_ticks += bool(filt.last.modified)
        sent.append(out)
        states = [step_robot(s, out[i, 0] / 255, out[i, 1] / 255, params, DT, th[i, 0], th[i, 1])
                  for i, s in enumerate(states)]
        for i in range(n):
            for j in range(i + 1, n):
                d_min = min(d_min, math.hypot(states[i].x - states[j].x, states[i].y - states[j].y))
    return d_min, active_ticks, sent


HEAD_ON = [(0.0, 0.0, 0.0), (1.2, 0.0, math.pi)]
FORWARD = [(0.6, 0.6), (0.6, 0.6)]  # about 0.2 m/s each


def test_head_on_robots_collide_without_the_filter_and_keep_d_min_with_it() -> None:
    raw, _, _ = _fly(None, HEAD_ON, FORWARD, 6.0)
    assert raw < 0.05  # they drive through each other
    filt = make(2)
    safe, active, _ = _fly(filt, HEAD_ON, FORWARD, 6.0)
    assert safe >= filt.cfg.d_min - 0.005
    assert active > 0


def test_head_on_robots_pass_each_other_instead_of_stopping() -> None:
    filt = make(2)
    _, _, sent = _fly(filt, HEAD_ON, FORWARD, 12.0)
    # by the end both drive their nominal again: they slid round each other (swerve), no deadlock
    assert (sent[-1] == np.rint(np.array(FORWARD) * 255)).all()


def test_an_excluded_robot_is_an_obstacle_the_other_avoids_alone() -> None:
    starts = [(0.0, 0.0, 0.0), (1.0, 0.02, 0.0)]
    duty = [(0.6, 0.6), (0.0, 0.0)]  # robot 2 is stopped (excluded: motors off)
    filt = make(2)
    safe, active, _ = _fly(filt, starts, duty, 8.0, coop=[True, False])
    assert safe >= filt.cfg.d_min - 0.005 and active > 0


def test_the_filter_keeps_a_weak_wheel_inside_its_envelope() -> None:
    filt = make(2)
    th = [(0.3, 1.0), (1.0, 1.0)]
    _fly(filt, HEAD_ON, [(0.3, 0.6), FORWARD[1]], 6.0, theta=th)
    assert filt.qp_log is None  # nothing asked to keep them; now record the QPs of a rerun
    filt = make(2)
    filt.qp_log = []
    _fly(filt, HEAD_ON, [(0.3, 0.6), FORWARD[1]], 6.0, theta=th)
    weak = [p for p in filt.qp_log if p[4][0] < 0.5 * filt.wheel_limit]
    assert weak and all(abs(p[4][0] - 0.3 * filt.wheel_limit) < 1e-9 for p in weak)


def test_an_old_state_inflates_the_margin() -> None:
    """The same approach to a parked robot whose states are lost acts earlier (farther away)."""

    def first_active_distance(stale: set[int]) -> float:
        filt = make(2)
        starts = [(0.0, 0.0, 0.0), (1.5, 0.0, math.pi)]
        filt.board.drop = lambda row: row in stale and filt.board.known[row]
        states = [RobotState(x, y, p, 0.0, 0.0) for x, y, p in starts]
        nominal = np.array([[150, 150], [0, 0]], dtype=np.int64)  # robot 2 parked: its old pose is right
        for k in range(600):
            poses = np.array([[s.x, s.y, s.phi] for s in states])
            eta = np.array([[s.omega_r, s.omega_l] for s in states])
            yes = np.ones(2, bool)
            out = filt.step(poses, eta, np.ones((2, 2)), np.full(2, 6.0), nominal, yes, yes, yes, yes, DT,
                            (k + 1) * DT)
            if filt.last.modified:
                return math.hypot(states[0].x - states[1].x, states[0].y - states[1].y)
            states = [step_robot(s, out[i, 0] / 255, out[i, 1] / 255, RobotParams(), DT)
                      for i, s in enumerate(states)]
        return 0.0

    fresh = first_active_distance(set())
    stale = first_active_distance({1})
    assert stale > fresh + 0.01


def test_far_apart_robots_get_their_duties_bit_for_bit() -> None:
    filt = make(3)
    starts = [(0.0, 0.0, 0.0), (0.0, 0.6, 0.0), (0.0, -0.6, 0.0)]
    duty = [(0.4, 0.5), (0.5, 0.5), (0.45, 0.4)]
    _, active, sent = _fly(filt, starts, duty, 3.0)
    nominal = np.rint(np.array(duty) * 255).astype(np.int64)
    assert active == 0 and all((s == nominal).all() for s in sent)


def test_arena_bounds_keep_the_centre_inside() -> None:
    filt = make(1, x_max=1.0)
    states = [RobotState(0.0, 0.0, 0.0, 0.0, 0.0)]
    nominal = np.full((1, 2), 150, dtype=np.int64)
    x_max = -math.inf
    for k in range(800):
        poses = np.array([[s.x, s.y, s.phi] for s in states])
        eta = np.array([[s.omega_r, s.omega_l] for s in states])
        yes = np.ones(1, bool)
        out = filt.step(poses, eta, np.ones((1, 2)), np.full(1, 6.0), nominal, yes, yes, yes, yes, DT,
                        (k + 1) * DT)
        states = [step_robot(states[0], out[0, 0] / 255, out[0, 1] / 255, RobotParams(), DT)]
        x_max = max(x_max, states[0].x)
    assert 0.8 < x_max <= 1.0 + 0.005
