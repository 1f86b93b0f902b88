"""sim_robot/faults.py edges the full mutation run found open (issue 20).

A tie of two stuck faults on one wheel starting together (the later listed holds it: a scenario's
later line overrides an earlier one); a complete loss of effectiveness given as loce 1.0; a short
incipient ramp (under a second) is a ramp; an infinite ramp is refused; every refusal names its key.
"""

from __future__ import annotations

import math

import pytest

from sim_robot.errors import ParameterError
from sim_robot.faults import Fault, FaultSchedule


def test_of_two_stuck_faults_starting_together_the_later_listed_holds_the_wheel() -> None:
    a = Fault(robot=1, wheel="left", kind="stuck", start=1.0, duty=0.3)
    b = Fault(robot=1, wheel="left", kind="stuck", start=1.0, duty=-0.6)
    assert FaultSchedule((a, b)).duties(1, 2.0, 0.0, 0.0) == (0.0, -0.6)
    assert FaultSchedule((b, a)).duties(1, 2.0, 0.0, 0.0) == (0.0, 0.3)


def test_a_loce_of_one_is_a_complete_loss() -> None:
    f = Fault(robot=1, wheel="right", loce=1.0, start=0.5)
    assert f.effectiveness(1.0) == 0.0


def test_a_ramp_under_a_second_is_a_ramp() -> None:
    f = Fault(robot=1, wheel="right", loce=0.4, start=1.0, ramp=0.5)
    assert f.effectiveness(1.25) == pytest.approx(0.8)
    assert f.effectiveness(1.5) == pytest.approx(0.6)


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"wheel": "middle"}, "fault.wheel must be one of ('right', 'left'), got 'middle'"),
    ({"kind": "broken"}, "fault.kind must be one of ('loce', 'dead', 'stuck'), got 'broken'"),
    ({"start": -1.0}, "fault.start must be >= 0 s, got -1.0"),
    ({"start": math.inf}, "fault.start must be >= 0 s, got inf"),
    ({"ramp": -0.1}, "fault.ramp must be >= 0 s, got -0.1"),
    ({"ramp": math.inf}, "fault.ramp must be >= 0 s, got inf"),
    ({"ramp": math.nan}, "fault.ramp must be >= 0 s, got nan"),
])
def test_each_refusal_names_its_key_and_value(kwargs: dict[str, object], message: str) -> None:
    args: dict[str, object] = {"robot": 1, "wheel": "right", **kwargs}
    with pytest.raises(ParameterError) as info:
        Fault(**args)  # type: ignore[arg-type]
    assert str(info.value) == message
