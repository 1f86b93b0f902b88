"""Messages, the bus, the health vector and the reconfiguration rules, with scripted diagnoses."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from host.errors import BusError, ConfigError
from host.estimation.estimator import NO_FAULT, RIGHT_WHEEL, Diagnosis
from host.estimation.severity import Severity
from host.team.agent import RobotAgent
from host.team.bus import InProcessBus
from host.team.config import TeamControllerConfig
from host.team.graph import TeamGraph
from host.team.health import TeamView
from host.team.messages import ErrorMessage, StatusMessage

IDS = [1, 2, 3, 4]


def diag(zeta: float = 0.0, severity: Severity = Severity.HEALTHY, severe: bool = False,
         pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> Diagnosis:
    iso = RIGHT_WHEEL if zeta > 0 else NO_FAULT
    return Diagnosis(robot=0, initialised=True, measured=True, probabilities=np.array([1.0, 0.0, 0.0]),
                     p_fault=0.0, detected=iso != NO_FAULT, isolated=iso, theta_hat=np.array([1 - zeta, 1.0]),
                     zeta=zeta, severity=severity, severe_confirmed=severe, pose=np.array(pose),
                     pose_cov=np.eye(3), gap_count=0, pose_tuple=pose, theta_tuple=(1 - zeta, 1.0))


class Team:
    """Four agents on one bus, driven with scripted diagnoses."""

    def __init__(self) -> None:
        self.cfg = TeamControllerConfig()
        self.bus = InProcessBus(IDS)
        path = self.cfg.trajectory.build()
        graph = TeamGraph(IDS, self.cfg.graph)
        self.agents = {r: RobotAgent(r, IDS, self.cfg, self.bus, path, graph) for r in IDS}

    def tick(self, diags: dict[int, Diagnosis] | None = None):
        diags = diags or {}
        cmds = {r: a.tick(diags.get(r, diag()), (5.0, 5.0), 0.01) for r, a in self.agents.items()}
        self.bus.deliver()
        return cmds


def test_bus_delivers_only_at_deliver_and_routes_errors_to_subscribers() -> None:
    bus = InProcessBus(IDS)
    bus.subscribe_errors(1, [2])
    bus.publish(ErrorMessage(2, 1, (0.1, 0.2)))
    bus.publish(StatusMessage(3, 1, 0.2, 1))
    assert bus.errors(1) == {} and bus.status(4) == {}
    bus.deliver()
    assert bus.errors(1)[2].error == (0.1, 0.2)
    assert bus.errors(4) == {}
    assert all(bus.status(r)[3].zeta == 0.2 for r in IDS)  # broadcast, sender included
    assert [m.sender for m in bus.status_events(2)] == [3]
    bus.deliver()
    assert bus.status_events(2) == [] and bus.status(2)[3].zeta == 0.2  # retained
    with pytest.raises(BusError):
        bus.publish(ErrorMessage(9, 1, (0.0, 0.0)))
    with pytest.raises(BusError):
        StatusMessage(1, 1, 1.5, 1)
    with pytest.raises(BusError):
        StatusMessage(1, 1, 0.5, 2)


@given(st.lists(st.tuples(st.sampled_from(IDS), st.sampled_from([0.0, 0.1, 0.35, 0.5, 0.9]),
                          st.sampled_from([0, 1])), max_size=40))
def test_team_pace_is_the_max_over_healthy_robots(events: list[tuple[int, float, int]]) -> None:
    view = TeamView(1, IDS)
    latest: dict[int, tuple[float, int]] = {r: (0.0, 1) for r in IDS}
    for k, (s, z, h) in enumerate(events):
        view.apply([StatusMessage(s, k, z, h)])
        latest[s] = (z, h)
        assert view.zeta_team == max((z for z, h in latest.values() if h == 1), default=0.0)


def test_partial_fault_slows_every_clock_identically() -> None:
    team = Team()
    for _ in range(10):
        team.tick()
    team.tick({2: diag(0.4, Severity.PARTIAL)})
    team.tick({2: diag(0.4, Severity.PARTIAL)})
    rates = {r: a.clock.rate for r, a in team.agents.items()}
    assert rates == dict.fromkeys(IDS, pytest.approx(0.6))
    assert len({a.clock.s for a in team.agents.values()}) == 1


def test_severe_fault_excludes_and_the_others_replan() -> None:
    team = Team()
    for _ in range(5):
        team.tick()
    slots4 = {r: a.offset() for r, a in team.agents.items()}
    cmds = team.tick({2: diag(0.7, Severity.SEVERE, severe=True)})
    assert (cmds[2].duty_right, cmds[2].duty_left, cmds[2].enable) == (0, 0, False)
    assert team.agents[1].members == (1, 2, 3, 4)  # it learns only from the message, next tick
    team.tick({2: diag(0.1)})  # even a healthy-looking diagnosis does not readmit robot 2
    assert team.agents[2].excluded
    for r in (1, 3, 4):
        a = team.agents[r]
        assert a.members == (1, 3, 4)
        assert 2 not in a._neighbours
    assert team.agents[1].status.health_vector == (0, 1, 1)  # the paper's [0 1 1]
    for _ in range(400):  # past the 3 s transition
        cmds = team.tick()
        assert not cmds[2].enable
    tri = team.cfg.formation.slots(3)
    assert team.agents[1].offset() == pytest.approx(tri[0])
    assert team.agents[3].offset() == pytest.approx(tri[1])
    assert team.agents[4].offset() == pytest.approx(tri[2])
    assert slots4[3] != pytest.approx(tri[1])
    # an operator readmits robot 2: it answers 1 again and the square comes back
    team.agents[2].readmit()
    team.tick()
    team.tick()
    assert team.agents[1].members == (1, 2, 3, 4)


def test_several_faults_together_and_in_sequence() -> None:
    team = Team()
    team.tick()
    team.tick({2: diag(0.3, Severity.PARTIAL), 4: diag(0.5, Severity.PARTIAL)})
    team.tick({2: diag(0.3, Severity.PARTIAL), 4: diag(0.5, Severity.PARTIAL)})
    assert team.agents[1].clock.rate == pytest.approx(0.5)  # the slowest sets the pace
    team.tick({2: diag(0.3, Severity.PARTIAL), 4: diag(0.0)})  # robot 4 recovers
    team.tick({2: diag(0.3, Severity.PARTIAL)})
    assert team.agents[3].clock.rate == pytest.approx(0.7)
    team.tick({2: diag(0.8, Severity.SEVERE, severe=True)})  # robot 2 gets worse: excluded
    team.tick()
    assert team.agents[1].clock.rate == pytest.approx(1.0)  # an excluded robot's ζ no longer counts
    team.tick({3: diag(0.9, Severity.SEVERE, severe=True)})  # then robot 3 fails too
    team.tick()
    assert team.agents[1].members == (1, 4) and team.agents[4].members == (1, 4)
    assert team.agents[1].status.health_vector == (0, 0, 1)


def test_config_from_dict_nested_and_errors_name_the_key() -> None:
    cfg = TeamControllerConfig.from_dict({
        "smc": {"K": 30.0}, "estimator": {"ekf": {"q_theta": 2e-5}, "backend": "filterpy"},
        "graph": {"edges": [[1, 2, 1.0], [2, 3, 0.5]]}, "formation": {"radius": 0.4},
    })
    assert cfg.smc.K == 30.0 and cfg.estimator.ekf.q_theta == 2e-5 and cfg.graph.edges[1] == (2, 3, 0.5)
    with pytest.raises(ConfigError, match=r"TeamControllerConfig\.smc\.KK"):
        TeamControllerConfig.from_dict({"smc": {"KK": 1.0}})
    with pytest.raises(ConfigError, match=r"estimator\.ekf\.q_theta"):
        TeamControllerConfig.from_dict({"estimator": {"ekf": {"q_theta": "x"}}})
    with pytest.raises(ConfigError, match="severity"):
        TeamControllerConfig.from_dict({"estimator": {"severity": {"dead_band": 0.7}}})
    with pytest.raises(ConfigError, match="backend"):
        TeamControllerConfig.from_dict({"estimator": {"backend": "gpu"}})


def test_an_unreachable_robot_leaves_the_graph_without_a_fault_and_rejoins() -> None:
    team = Team()
    for _ in range(5):
        team.tick()
    team.agents[3].set_unreachable(True)  # the runtime lost robot 3's radio
    cmds = team.tick()
    assert not cmds[3].enable and (cmds[3].duty_right, cmds[3].duty_left) == (0, 0)
    team.tick()
    for r in (1, 2, 4):
        assert team.agents[r].members == (1, 2, 4) and 3 not in team.agents[r]._neighbours
    status = team.agents[3].status
    assert status is not None and status.unreachable and not status.excluded  # not a fault
    assert not team.agents[3].excluded
    team.agents[3].set_unreachable(False)  # reachable again: not latched, it rejoins
    team.tick()
    team.tick()
    assert all(a.members == (1, 2, 3, 4) for a in team.agents.values())
    assert team.tick()[3].enable


def test_hold_stops_the_path_clock_and_the_motors_and_rebase_moves_it() -> None:
    team = Team()
    for _ in range(50):
        team.tick()
    s0 = team.agents[1].clock.s
    for a in team.agents.values():
        a.set_hold(True)
    for _ in range(100):
        cmds = team.tick()
        assert all(c.enable and (c.duty_right, c.duty_left) == (0, 0) for c in cmds.values())
    assert all(a.clock.s == s0 for a in team.agents.values())  # the reference waited
    for a in team.agents.values():
        a.rebase(s0 - 0.2)
        a.set_hold(False)
    team.tick()
    assert all(a.clock.s == pytest.approx(s0 - 0.19) for a in team.agents.values())


def test_duty_rate_limit_bounds_each_step_except_braking() -> None:
    from host.control.smc import duty_bounds

    # (right, left) intervals from the last duty d: [min(0, d - step), max(0, d + step)]
    assert duty_bounds((100, -100), 40, 255) == ((0.0, 140 / 255), (-140 / 255, 0.0))
    assert duty_bounds((30, 0), 40, 255) == ((-10 / 255, 70 / 255), (-40 / 255, 40 / 255))
    assert duty_bounds((250, -250), 40, 255) == ((0.0, 1.0), (-1.0, 0.0))
    assert duty_bounds((100, 0), 510, 255) is None  # off

    def first_duties(step: int, ticks: int) -> list[tuple[int, int]]:
        cfg = TeamControllerConfig.from_dict({"smc": {"max_duty_step": step}})
        bus = InProcessBus(IDS)
        agent = RobotAgent(1, IDS, cfg, bus, cfg.trajectory.build(), TeamGraph(IDS, cfg.graph))
        out = []
        for _ in range(ticks):  # 0.5 m behind its slot, at rest
            c = agent.tick(diag(pose=(-0.5, 0.75, 0.0)), (0.0, 0.0), 0.01)
            bus.deliver()
            out.append((c.duty_right, c.duty_left))
        return out

    assert max(abs(v) for v in first_duties(510, 1)[0]) > 40  # unlimited: a jump from rest
    last = (0, 0)
    limited = first_duties(10, 30)
    for d in limited:
        assert abs(d[0] - last[0]) <= 10 and abs(d[1] - last[1]) <= 10
        last = d
    assert max(abs(v) for v in limited[-1]) > 40  # it still gets there, 10 steps per tick


def test_an_error_batch_is_routed_like_its_single_messages_and_bad_batches_are_refused() -> None:
    from host.team.messages import ErrorBatch

    single, batched = InProcessBus(IDS), InProcessBus(IDS)
    for bus in (single, batched):
        bus.subscribe_errors(1, [2, 3])
        bus.subscribe_errors(4, [3])
        bus.drop = lambda msg, r: msg.sender == 3 and r == 4  # lose 3 -> 4
    errors = np.array([[0.1, 0.2], [0.3, -0.4], [0.5, 0.6]])
    for s, e in zip((2, 3, 4), errors.tolist(), strict=True):
        single.publish(ErrorMessage(s, 7, (e[0], e[1])))
    batched.publish(ErrorBatch((2, 3, 4), 7, errors))
    for bus in (single, batched):
        bus.deliver()
    for r in IDS:
        assert single.errors(r) == batched.errors(r)
    assert batched.errors(1) == {2: ErrorMessage(2, 7, (0.1, 0.2)), 3: ErrorMessage(3, 7, (0.3, -0.4))}
    assert batched.errors(4) == {} and batched.dropped == single.dropped == 1
    assert batched.published == single.published == 3
    with pytest.raises(BusError, match="shape"):
        ErrorBatch((1, 2), 1, np.zeros((3, 2)))
    with pytest.raises(BusError, match="distinct"):
        ErrorBatch((1, 1), 1, np.zeros((2, 2)))
    with pytest.raises(BusError, match="message from 2: error must be two finite numbers"):
        ErrorBatch((1, 2), 1, np.array([[0.0, 0.0], [np.nan, 0.0]]))
    with pytest.raises(BusError, match="robot 9 is not a subscriber"):
        batched.publish(ErrorBatch((1, 9), 1, np.zeros((2, 2))))


def test_status_broadcasts_with_losses_reach_each_receiver_as_single_messages_would() -> None:
    bus = InProcessBus(IDS)
    bus.drop = lambda msg, r: r == 2 and msg.sender == 1
    bus.publish(StatusMessage(1, 1, 0.2, 1))
    bus.publish(StatusMessage(3, 1, 0.0, 0))
    bus.publish(StatusMessage(1, 1, 0.3, 1))  # the same sender twice in one delivery: the newest is kept
    bus.deliver()
    assert [(m.sender, m.zeta) for m in bus.status_events(2)] == [(3, 0.0)]
    assert [(m.sender, m.zeta) for m in bus.status_events(4)] == [(1, 0.2), (3, 0.0), (1, 0.3)]
    assert bus.status(4)[1].zeta == 0.3 and 1 not in bus.status(2) and bus.status(2)[3].health == 0
    assert bus.dropped == 2
    msgs, got = bus.status_round()
    assert len(msgs) == 3 and got is not None and got[:, 1].tolist() == [False, True, False]
    bus.deliver()
    assert bus.status_events(4) == [] and bus.status(4)[1].zeta == 0.3  # retained
