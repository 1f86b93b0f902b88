"""The safety filter inside the team controller (host.team.safety_hook; docs/safety.md §5, §7)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from host.cli_mission import scenario_config_text
from host.config import parse_lab_config
from host.control.formation import robot_reference
from host.team.config import TeamControllerConfig
from host.team.controller import Measurement, TeamController
from sim_robot.errors import ScenarioError
from sim_robot.faults import Fault, FaultSchedule
from sim_robot.physics import RobotParams, RobotState, step_robot
from sim_robot.scenario import load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "host" / "demo.yaml"


def demo_config(safety: bool, **controller: Any) -> TeamControllerConfig:
    data = yaml.safe_load(DEMO.read_text(encoding="utf-8"))["controller"]
    data.update(controller)
    data["safety"] = {"enabled": safety}
    return TeamControllerConfig.from_dict(data, where="controller")


def fly(cfg: TeamControllerConfig, ids: list[int], faults: tuple[Fault, ...], seconds: float,
        seed: int = 4, agents: str = "auto"
        ) -> tuple[list[dict[int, tuple[int, int, bool]]], float, TeamController]:
    """Closed loop with sim_robot's physics and seeded POSE/encoder noise: every tick's commands,
    the smallest TRUE centre distance, the controller."""
    ctl = TeamController(ids, cfg, agents=agents)  # type: ignore[arg-type]
    rng = np.random.default_rng(seed)
    sched = FaultSchedule(faults)
    params = RobotParams()
    states = {}
    for r in ids:
        ref = robot_reference(ctl.path, 0.0, 1.0, ctl.agents[r].offset())
        states[r] = RobotState(ref.x, ref.y, ref.phi, 0.0, 0.0)
    sent = []
    closest = math.inf
    for k in range(round(seconds / 0.01)):
        t = (k + 1) * 0.01
        meas = {}
        for r in ids:
            s, nz = states[r], rng.standard_normal(5)
            meas[r] = Measurement(s.x + 0.005 * nz[0], s.y + 0.005 * nz[1], s.phi + 0.01 * nz[2],
                                  s.omega_r + 0.1 * nz[3], s.omega_l + 0.1 * nz[4], t)
        cmds = ctl.tick(meas, 0.01)
        sent.append({r: (c.duty_right, c.duty_left, c.enable) for r, c in cmds.items()})
        for r in ids:
            c = cmds[r]
            d = (c.duty_right / 255, c.duty_left / 255) if c.enable else (0.0, 0.0)
            states[r] = step_robot(states[r], *sched.duties(r, t, *d), params, 0.01,
                                   *sched.effectiveness(r, t))
        for a in ids:
            for b in ids:
                if a < b:
                    closest = min(closest, math.hypot(states[a].x - states[b].x, states[a].y - states[b].y))
    return sent, closest, ctl


def test_the_paper_team_gets_the_same_commands_with_the_filter_on() -> None:
    """The paper's four abreast 0.5 m apart, a severe fault excluding robot 2 and the re-forming:
    the filter checks every pair every tick, never needs to act, and every COMMAND is the same as
    with the filter off, bit for bit."""
    faults = (Fault(robot=2, wheel="left", kind="loce", loce=0.7, start=2.0),)
    on, d_on, ctl = fly(demo_config(True), [1, 2, 3, 4], faults, 9.0)
    off, d_off, _ = fly(demo_config(False), [1, 2, 3, 4], faults, 9.0)
    assert ctl.agents[2].excluded  # the re-forming happened inside the window
    assert ctl.safety is not None and ctl.safety.last.min_distance < 0.6  # it saw the team
    assert on == off
    assert d_on == d_off


COLUMN = {"trajectory": {"kind": "line", "speed": 0.15},
          "formation": {"plans": [[[1.0, 0.0]], [[1.0, 0.0], [0.5, 0.0]],
                                  [[1.0, 0.0], [0.5, 0.0], [0.0, 0.0]]]}}


def test_a_column_drives_into_its_excluded_leader_without_the_filter_and_round_it_with() -> None:
    faults = (Fault(robot=1, wheel="left", kind="loce", loce=0.9, start=2.0),)
    _, d_off, _ = fly(demo_config(False, **COLUMN), [1, 2, 3], faults, 14.0)
    _, d_on, ctl = fly(demo_config(True, **COLUMN), [1, 2, 3], faults, 14.0)
    assert d_off < 0.16  # contact: closer than the radius sum
    assert d_on >= ctl.cfg.safety.d_min - 0.005


def test_the_filter_gives_the_same_commands_to_batched_and_per_agent_agents() -> None:
    """Where the filter acts (the column round its excluded leader), the batched agents
    (host/team/batch.py) and the per-agent reference get the same COMMANDs bit for bit, which also
    pins the SMC-integral hold on the filtered rows (TeamController._hold_smc_integrals) for both."""
    faults = (Fault(robot=1, wheel="left", kind="loce", loce=0.9, start=2.0),)
    per, _, ctl_p = fly(demo_config(True, **COLUMN), [1, 2, 3], faults, 14.0, agents="per-agent")
    bat, _, ctl_b = fly(demo_config(True, **COLUMN), [1, 2, 3], faults, 14.0, agents="batched")
    assert ctl_p.batch is None and ctl_b.batch is not None
    assert per == bat


def test_a_filtered_wheel_keeps_its_smc_integrals() -> None:
    """The tick's SMC integration is undone on the rows the filter changed (as for a saturated
    wheel): with the hold removed, the commands of the column differ."""
    faults = (Fault(robot=1, wheel="left", kind="loce", loce=0.9, start=2.0),)
    held, _, _ = fly(demo_config(True, **COLUMN), [1, 2, 3], faults, 14.0, agents="per-agent")
    saved = TeamController._hold_smc_integrals
    try:
        TeamController._hold_smc_integrals = lambda self, held, rows: None  # type: ignore[method-assign]
        free, _, _ = fly(demo_config(True, **COLUMN), [1, 2, 3], faults, 14.0, agents="per-agent")
    finally:
        TeamController._hold_smc_integrals = saved  # type: ignore[method-assign]
    assert held != free


# -- the scenario format's controller section ----------------------------------------------------------


def test_a_scenario_controller_section_is_merged_over_the_demo_configuration() -> None:
    sc = load_scenario("excluded_in_path")
    assert sc.controller is not None and sc.controller["formation"]["plans"][0] == [[1.5, 0.0]]
    ids = [r.address for r in sc.robots]
    text = scenario_config_text(DEMO.read_text(encoding="utf-8"), sc.controller, ids)
    cfg = parse_lab_config(text, "merged")
    assert list(cfg.robots) == [1, 2, 3, 4]
    assert cfg.controller.formation.plans[3][0] == (1.5, 0.0)
    assert cfg.controller.trajectory.kind == "line"
    demo = parse_lab_config(DEMO.read_text(encoding="utf-8"), "demo")
    assert cfg.controller.estimator == demo.controller.estimator  # the demo's own keys stay


@pytest.mark.parametrize("name", ["excluded_in_path", "formations_crossing", "partial_fault_turn",
                                  "dead_motor_spin"])
def test_the_shipped_safety_scenarios_give_valid_configurations(name: str) -> None:
    sc = load_scenario(name)
    text = scenario_config_text(DEMO.read_text(encoding="utf-8"), sc.controller or {},
                                [r.address for r in sc.robots])
    cfg = parse_lab_config(text, name)
    assert len(cfg.controller.formation.plans) >= len(sc.robots)


def test_a_controller_section_that_is_not_a_mapping_names_its_line() -> None:
    text = "robots:\n  - {id: 1}\ncontroller: [1, 2]\n"
    with pytest.raises(ScenarioError) as err:
        parse_scenario(text, "x.yaml")
    assert "controller" in str(err.value) and "3" in str(err.value)


def test_a_bad_key_in_a_scenario_controller_section_is_refused_by_the_host() -> None:
    from host.config import LabConfigError

    text = scenario_config_text(DEMO.read_text(encoding="utf-8"), {"safety": {"d_mim": 0.3}}, [1, 2])
    with pytest.raises(LabConfigError) as err:
        parse_lab_config(text, "merged")
    assert "controller.safety.d_mim" in str(err.value)
