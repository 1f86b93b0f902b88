"""sim_robot.faults and their effect on the emulated robots."""

from __future__ import annotations

import pytest
from sim_helpers import command, gateway

from sim_robot.errors import ParameterError
from sim_robot.faults import Fault, FaultSchedule
from sim_robot.physics import body_velocity


def test_abrupt_loce_is_a_step() -> None:
    f = Fault(robot=2, wheel="right", loce=0.4, start=20.0)
    assert f.effectiveness(19.999) == 1.0
    assert f.effectiveness(20.0) == pytest.approx(0.6)
    assert f.effectiveness(100.0) == pytest.approx(0.6)


def test_incipient_loce_ramps_linearly() -> None:
    f = Fault(robot=1, wheel="left", loce=0.7, start=10.0, ramp=4.0)
    assert f.effectiveness(10.0) == 1.0
    assert f.effectiveness(12.0) == pytest.approx(1.0 - 0.35)
    assert f.effectiveness(14.0) == pytest.approx(0.3)
    assert f.effectiveness(30.0) == pytest.approx(0.3)


def test_dead_stuck_and_end() -> None:
    dead = Fault(robot=1, wheel="left", kind="dead", start=1.0, end=3.0)
    assert dead.effectiveness(2.0) == 0.0
    assert dead.effectiveness(3.0) == 1.0  # intermittent: over at end
    s = FaultSchedule((Fault(robot=1, wheel="right", kind="stuck", duty=0.5, start=1.0),))
    assert s.duties(1, 0.5, 0.1, 0.2) == (0.1, 0.2)
    assert s.duties(1, 1.5, 0.1, 0.2) == (0.5, 0.2)
    assert s.duties(2, 1.5, 0.1, 0.2) == (0.1, 0.2)  # another robot is untouched


def test_several_faults_on_several_robots() -> None:
    s = FaultSchedule(
        (
            Fault(robot=1, wheel="right", loce=0.5, start=1.0),
            Fault(robot=1, wheel="right", loce=0.5, start=2.0),  # effectiveness multiply
            Fault(robot=3, wheel="left", kind="dead", start=0.5),
        )
    )
    assert s.effectiveness(1, 1.5) == (pytest.approx(0.5), 1.0)
    assert s.effectiveness(1, 2.5) == (pytest.approx(0.25), 1.0)
    assert s.effectiveness(3, 1.0) == (1.0, 0.0)
    assert s.effectiveness(2, 9.0) == (1.0, 1.0)
    assert s.breakpoints(1, 0.0, 3.0) == [1.0, 2.0]


@pytest.mark.parametrize(
    "kwargs",
    [{"wheel": "middle"}, {"kind": "broken"}, {"loce": 1.5}, {"start": -1.0}, {"duty": 2.0}, {"end": 0.0}],
)
def test_bad_faults_are_refused(kwargs: dict) -> None:
    base = {"robot": 1, "wheel": "right", "start": 0.5}
    with pytest.raises(ParameterError):
        Fault(**{**base, **kwargs})


def _drive(gw, seconds: float, seq0: int = 1) -> int:
    seq = seq0
    for _ in range(round(seconds / 0.01)):
        gw.receive(b"".join(command(a, seq, 200, 200) for a in gw.team()))
        gw.advance(0.01)
        gw.read()
        seq += 1
    return seq


def test_partial_fault_in_the_emulator_turns_robot_2_right_from_its_time() -> None:
    gw = gateway(faults=[Fault(robot=2, wheel="right", loce=0.4, start=1.005)])
    seq = _drive(gw, 1.0)
    r2, r1 = gw.robots[2], gw.robots[1]
    assert r2.state.phi == r1.state.phi == 0.0  # identical robots, identical commands: straight
    _drive(gw, 2.0, seq)
    assert r1.state.phi == 0.0
    _, phi_dot = body_velocity(r2.state, r2.params)
    assert phi_dot < -0.5  # veering right (clockwise)
    assert r2.state.omega_r / r2.state.omega_l == pytest.approx(0.6, abs=0.02)


def test_stuck_motor_ignores_the_commands() -> None:
    gw = gateway(addresses=(1,), faults=[Fault(robot=1, wheel="left", kind="stuck", duty=-0.5, start=0.0)])
    _drive(gw, 2.0)
    st = gw.robots[1].state
    assert st.omega_l < -4.0  # held reverse although commanded forward
    assert st.omega_r > 6.0
