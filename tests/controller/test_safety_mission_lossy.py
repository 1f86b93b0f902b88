"""The safety filter on the product path: a Mission on sim:// (the emulator, the runtime's input gate
and AppliedDuty spans from real telemetry) behind a bursty lossy radio.

The scenario is the shipped ``excluded_in_path`` (robot 1's severe fault at 8 s, the re-forming
team passes the stopped robot, the filter intervenes from about 8.6 s) with the link of the shipped
``lossy_link`` scenario (2 % loss plus 50 ms bursts covering 20 % of the time, 3 retries).

OPEN DEFECT (issue 17, found by these tests): with the filter on, healthy robots are detected in 3
of 3 seeds; with it off, none (their peak P(fault) 0.01-0.05).  The harness fix of
tests/controller/test_safety_lossy_link.py is not the whole story on this path.  What a probe shows
(seed 3, robot 2 at 10.1-10.4 s): the filter makes a healthy robot spin at full duty, (203, −255),
yaw rate about 4 rad/s, with its duties jumping by ~100 between ticks, and the healthy-motor twin
is 0.4-1 rad/s off the emulated wheels there (it neglects the Coriolis term, docs/model.md §10);
the healthy hypothesis falls 0.61 -> 0.002 in one tick.  Widening the twin's input uncertainty
by half the duty change on the filtered rows (TeamController.estimator.widen_input) did not help
(tried, not kept); so did neither ``swerve: 0`` nor ``max_age: 0`` (healthy robots still detected,
seeds 1 and 3).  Without loss the filter's interventions already drive a healthy robot's P(fault)
to 0.999 (no confirmed detection in seeds 1 and 3), and 20 % independent loss (no bursts) detects
one (seed 1): the loss (its filter restarts) only tips it over.  The filtered test below is an
expected failure until that is fixed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from host.cli_mission import DEMO_CONFIG, scenario_config_text
from host.config import parse_lab_config
from host.runtime.mission import Mission, MissionOptions
from sim_robot.scenario import SCENARIO_DIR, load_scenario

SECONDS = 25.0
FAULTY = 1  # excluded_in_path's robot with the severe fault (8 s)


def _fly(tmp_path: Path, seed: int, safety: bool) -> dict[str, Any]:
    data = yaml.safe_load((SCENARIO_DIR / "excluded_in_path.yaml").read_text(encoding="utf-8"))
    lossy = yaml.safe_load((SCENARIO_DIR / "lossy_link.yaml").read_text(encoding="utf-8"))
    data["defaults"] = lossy["defaults"]
    data["name"] = "excluded_in_path_lossy"
    data.setdefault("controller", {})["safety"] = {"enabled": safety}
    path = tmp_path / "excluded_in_path_lossy.yaml"
    path.write_text(yaml.safe_dump(data), encoding="utf-8")
    sc = load_scenario(path)
    text = scenario_config_text(DEMO_CONFIG.read_text(encoding="utf-8"), dict(sc.controller or {}),
                                [r.address for r in sc.robots])
    cfg = parse_lab_config(text, str(path))
    mission = Mission(MissionOptions(config=cfg, config_text=text, port=f"sim://{path}?seed={seed}",
                                     clock="lockstep", duration_s=SECONDS, scenario=data["name"]))
    ctl = mission.controller
    seen: dict[str, Any] = {"detected": set(), "modified": 0}
    record_tick = mission.record.tick

    def traced(k: int, t: float, cmds: list[Any]) -> None:
        record_tick(k, t, cmds)
        if ctl.safety is not None:
            seen["modified"] += len(ctl.safety.last.modified)
        for row in np.flatnonzero(ctl.estimator.detected).tolist():
            seen["detected"].add(ctl.robots[row])

    mission.record.tick = traced  # type: ignore[method-assign]
    mission.run()
    seen["gated"] = sum(mission.gate.gated.values())
    seen["restarts"] = sum(mission.gate.reinitialised.values())
    return seen


@pytest.mark.parametrize("seed", (1, 2, 3))
def test_without_the_filter_the_lossy_mission_has_no_false_alarm(tmp_path: Path, seed: int) -> None:
    """The baseline: the loss alone does not make healthy robots look faulty on this path."""
    got = _fly(tmp_path, seed, safety=False)
    assert got["gated"] > 1000 and got["restarts"] > 50  # the radio really was lossy and bursty
    assert got["detected"] == {FAULTY}  # the real fault found, nobody else


@pytest.mark.xfail(strict=True, reason="issue 17 open defect: with the filter on, healthy robots are "
                   "detected on the lossy product path (see the module docstring)")
@pytest.mark.parametrize("seed", (1, 2, 3))
def test_with_the_filter_the_lossy_mission_has_no_false_alarm(tmp_path: Path, seed: int) -> None:
    got = _fly(tmp_path, seed, safety=True)
    assert got["gated"] > 1000 and got["restarts"] > 50
    assert got["modified"] > 0  # the filter intervened: the test cannot pass vacuously
    assert got["detected"] == {FAULTY}
