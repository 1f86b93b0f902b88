"""Fly a shipped scenario through the host's real code path with the safety filter on or off, and
measure the TRUE centre distances of its emulated robots (issue 17's four scenarios).

:func:`run_scenario` builds the configuration exactly as ``daftc demo --scenario NAME`` does
(host/demo.yaml with the scenario's ``controller`` section merged over it, the scenario's robots),
sets ``controller.safety.enabled``, and runs :class:`host.runtime.mission.Mission` on ``sim://NAME``
in lockstep without a run log.  After every tick it reads the emulated robots' states from the
in-process gateway.  Any exception becomes a failed outcome carrying the error.
"""

from __future__ import annotations

import math
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ("excluded_in_path", "formations_crossing", "partial_fault_turn", "dead_motor_spin")


@dataclass
class ScenarioOutcome:
    name: str
    safety: bool
    ok: bool = False
    error: str | None = None
    min_separation_m: float = math.inf
    min_at_s: float = 0.0
    collisions: int = 0  # pairs closer than the radius sum at some tick
    d_min_m: float = 0.0
    active_ticks: int = 0  # ticks on which the filter changed some robot's duties
    ticks: int = 0
    formation_error_rms_m: float = 0.0
    outcome: str = ""
    wall_s: float = 0.0


def scenario_text(name: str, safety: bool) -> str:
    from host.cli_mission import DEMO_CONFIG, scenario_config_text
    from sim_robot.scenario import load_scenario

    sc = load_scenario(name)
    text = DEMO_CONFIG.read_text(encoding="utf-8")
    over: dict[str, Any] = dict(sc.controller or {})
    over["safety"] = {**over.get("safety", {}), "enabled": safety}
    text = scenario_config_text(text, over, [r.address for r in sc.robots])
    return text


def run_scenario(name: str, safety: bool, duration_s: float | None = None) -> ScenarioOutcome:
    """One scenario, filter on or off; never raises."""
    from host.config import parse_lab_config
    from host.runtime.mission import Mission, MissionOptions
    from sim_robot.scenario import load_scenario

    t_wall = time.perf_counter()
    out = ScenarioOutcome(name, safety)
    try:
        sc = load_scenario(name)
        text = scenario_text(name, safety)
        cfg = parse_lab_config(text, f"<scenario {name}>")
        out.d_min_m = cfg.controller.safety.d_min
        radius2 = (2 * cfg.controller.safety.robot_radius) ** 2
        mission = Mission(MissionOptions(config=cfg, config_text=text, port=f"sim://{name}", clock="lockstep",
                                         duration_s=duration_s or sc.duration, scenario=name))
        robots = mission.transport.gateway.robots  # type: ignore[attr-defined]
        ids = sorted(robots)
        iu = np.triu_indices(len(ids), 1)
        touched: set[tuple[int, int]] = set()
        record_tick = mission.record.tick
        ctl = mission.controller

        def traced(k: int, t: float, cmds: list[Any]) -> None:
            record_tick(k, t, cmds)
            xy = np.array([[robots[r].state.x, robots[r].state.y] for r in ids])
            d2 = ((xy[:, None, :] - xy[None, :, :]) ** 2).sum(axis=2)[iu]
            a = int(np.argmin(d2))
            if math.sqrt(float(d2[a])) < out.min_separation_m:
                out.min_separation_m, out.min_at_s = math.sqrt(float(d2[a])), t
            for b in np.flatnonzero(d2 < radius2).tolist():
                touched.add((int(iu[0][b]), int(iu[1][b])))
            out.ticks += 1
            if ctl.safety is not None and ctl.safety.last.modified:
                out.active_ticks += 1

        mission.record.tick = traced  # type: ignore[method-assign]
        summary = mission.run().summary
        out.collisions = len(touched)
        out.formation_error_rms_m = float(summary["team"]["formation_error_rms_m"])
        out.outcome = str(summary["outcome"])
        out.ok = True
    except Exception as exc:  # reported, never a crash of the bench
        out.error = traceback.format_exception_only(type(exc), exc)[-1].strip() + f" (scenario {name})"
    out.wall_s = time.perf_counter() - t_wall
    return out


def _main() -> None:  # python -m bench.collisions_scenarios NAME on|off: one line, for trying a scenario
    import sys

    res = run_scenario(sys.argv[1], sys.argv[2] == "on", float(sys.argv[3]) if len(sys.argv) > 3 else None)
    sys.stdout.write(yaml.safe_dump(res.__dict__, sort_keys=False))


if __name__ == "__main__":
    _main()
