"""Run one campaign mission through the host's real code path and trace its decisions.

:func:`run_one` writes the mission's scenario (:func:`sim_robot.campaign.scenario_yaml`) to a
temporary file, builds the lab configuration (a base YAML, ``--set`` overrides, and the
encoder resolution the scenario uses), and runs :class:`host.runtime.mission.Mission` on
``sim://FILE`` in lockstep, without a run log.  After every tick it reads the controller's
diagnostics (the same values the run log's ``/estimate`` holds) and keeps the rising edges of
``detected`` and the changes of the isolated wheel.  Any exception becomes a failed
:class:`~bench.fdi_stats.RunResult` carrying the error: one broken mission never stops a campaign.
"""

from __future__ import annotations

import tempfile
import time
import traceback
from pathlib import Path
from typing import Any

import yaml

from bench.fdi_stats import RobotTrace, RunResult
from sim_robot.campaign import RunSpec, scenario_yaml

WHEELS = {1: "right", 2: "left"}


def parse_override(text: str) -> tuple[list[str], Any]:
    """``a.b.c=VALUE`` -> (["a", "b", "c"], VALUE parsed as YAML); ValueError when malformed."""
    key, sep, value = text.partition("=")
    parts = key.strip().split(".")
    if not sep or not all(parts):
        raise ValueError(f"--set {text!r}: expected KEY.PATH=VALUE, e.g. "
                         "controller.estimator.ekf.measure_wheel_speeds=true")
    try:
        return parts, yaml.safe_load(value)
    except yaml.YAMLError as exc:
        raise ValueError(f"--set {text!r}: the value is not valid YAML: {exc}") from exc


def apply_override(data: dict[str, Any], path: list[str], value: Any) -> None:
    """Set data[path[0]][path[1]]... = value, creating mappings on the way."""
    node = data
    for i, part in enumerate(path[:-1]):
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        if not isinstance(child, dict):
            raise ValueError(f"--set {'.'.join(path)}: {'.'.join(path[: i + 1])} is not a mapping")
        node = child
    node[path[-1]] = value


def config_text(base_text: str, overrides: list[str], spec: RunSpec) -> str:
    """The lab configuration YAML of one mission."""
    data = yaml.safe_load(base_text) or {}
    for o in overrides:
        apply_override(data, *parse_override(o))
    data["robots"] = list(spec.robots)
    apply_override(data, ["odometry", "ticks_per_rev"], spec.ticks_per_rev)  # the lab knows its encoders
    return yaml.safe_dump(data, sort_keys=False)


def run_one(spec: RunSpec, base_text: str, overrides: list[str]) -> RunResult:
    """Run one mission; never raises (a failure is a RunResult with ok False and the error)."""
    from host.config import parse_lab_config
    from host.runtime.mission import Mission, MissionOptions

    wall0, cpu0 = time.perf_counter(), time.process_time()
    result = RunResult(index=spec.index, kind=spec.kind, ok=False)
    try:
        text = config_text(base_text, overrides, spec)
        cfg = parse_lab_config(text, f"<campaign mission {spec.index}>")
        with tempfile.TemporaryDirectory(prefix="daftc-fdi-") as tmp:
            path = Path(tmp) / f"mission-{spec.index:03d}.yaml"
            path.write_text(scenario_yaml(spec), encoding="utf-8")
            mission = Mission(MissionOptions(config=cfg, config_text=text, port=f"sim://{path}",
                                             clock="lockstep", duration_s=spec.duration_s,
                                             scenario=path.stem))
            traces = {r: RobotTrace(r) for r in mission.robots}
            was_detected = dict.fromkeys(mission.robots, False)
            was_isolated = dict.fromkeys(mission.robots, 0)
            record_tick = mission.record.tick
            diagnostics = mission.controller.diagnostics

            def traced_tick(k: int, t: float, cmds: list[Any]) -> None:
                record_tick(k, t, cmds)
                for r, tr in traces.items():
                    d = diagnostics[r].diagnosis
                    det = bool(d.detected)
                    if det and not was_detected[r]:
                        tr.detections.append(round(t, 6))
                    was_detected[r] = det
                    iso = int(d.isolated)
                    if iso != was_isolated[r] and iso in WHEELS:
                        tr.isolations.append((round(t, 6), WHEELS[iso]))
                    was_isolated[r] = iso

            mission.record.tick = traced_tick  # type: ignore[method-assign]
            summary = mission.run().summary
        for rob in summary["robots"]:
            tr = traces.get(int(rob["id"]))
            if tr is not None:
                tr.zeta_hat = rob["zeta_hat"]
                tr.excluded_at = rob["excluded_at_s"]
        result.robots = traces
        result.completed = bool(summary["completed"])
        result.duration_s = len(mission.formation_errors) * mission.period
        result.ok = True
    except Exception as exc:  # a failed mission is reported, never a crash of the campaign
        tb = traceback.format_exception_only(type(exc), exc)[-1].strip()
        result.error = f"{tb} (mission {spec.index}, {spec.kind})"
    result.wall_s = time.perf_counter() - wall0
    result.cpu_s = time.process_time() - cpu0
    return result
