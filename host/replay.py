"""``daftc replay LOG``: re-run the controller on a recorded run and compare its decisions.

The run log holds the lab configuration (as YAML text) and, per tick, the measurements
the controller was given.  Replay builds a fresh :class:`TeamController` from that
configuration, feeds it the same measurements with the same dt, and compares, per tick
and robot, every recorded decision: the hypothesis probabilities, detection, isolation,
ζ̂, severity, exclusion and the commanded duties.  Floats are compared for equality,
not closeness: the controller is deterministic, so a replay is bit-exact or it has found
a difference (a changed estimator, a different numpy, a corrupted log).
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from host.config import parse_lab_config
from host.errors import HostError
from host.runtime.runlog import read_log
from host.team.controller import Measurement, TeamController

WHEELS = {0: None, 1: "right", 2: "left"}


class ReplayError(HostError):
    """The log cannot be replayed (no configuration or measurements in it)."""


@dataclass
class ReplayResult:
    ticks: int = 0
    compared: int = 0  # individual values compared
    mismatches: list[str] = field(default_factory=list)
    tick_seconds: dict[int, float] = field(default_factory=dict)  # tick k -> replayed controller time

    @property
    def exact(self) -> bool:
        return self.ticks > 0 and not self.mismatches


def _decisions(ctl: TeamController, robot: int) -> dict[str, Any]:
    d = ctl.diagnostics[robot]
    diag, status = d.diagnosis, d.status
    return {
        "p": [float(v) for v in diag.probabilities],
        "detected": bool(diag.detected),
        "isolated": WHEELS.get(int(diag.isolated)),
        "zeta": float(diag.zeta),
        "theta_hat": [float(v) for v in diag.theta_hat],
        "excluded": bool(status.excluded) if status else False,
    }


def _measurement(fields: list[Any]) -> Measurement:
    """A Measurement from the log's list: x, y, phi, omega_r, omega_l, stamp[, battery, duty, gyro_z,
    pose_stamp, stamp_uncertainty, pose_dead_reckoned] (the order of Measurement's fields)."""
    values = list(fields)
    if len(values) > 7 and values[7] is not None:
        values[7] = tuple(values[7])
    return Measurement(*values)


def replay(path: str | Path, max_mismatches: int = 20) -> ReplayResult:
    config: dict[str, Any] | None = None
    measurements: dict[int, dict[str, Any]] = {}
    restarts: dict[int, list[int]] = {}
    estimates: dict[int, dict[int, dict[str, Any]]] = defaultdict(dict)
    commands: dict[int, dict[int, tuple[int, int]]] = defaultdict(dict)
    tick_of_time: dict[float, int] = {}
    for topic, t, rec in read_log(path):
        if topic == "/config":
            config = rec
        elif topic == "/measurement":
            measurements[rec["k"]] = rec["m"]
            restarts[rec["k"]] = rec.get("restart", [])
            tick_of_time[t] = rec["k"]
        elif topic == "/estimate":
            estimates[rec["k"]][rec["robot"]] = rec
        elif topic == "/command" and t in tick_of_time:
            commands[tick_of_time[t]][rec["robot"]] = (rec["duty_right"], rec["duty_left"])
    if config is None or not config.get("yaml"):
        raise ReplayError(f"{path}: the log holds no configuration; was it written by daftc run/demo?")
    if not measurements:
        raise ReplayError(f"{path}: the log holds no measurements")
    cfg = parse_lab_config(config["yaml"], f"{path}:/config")
    ctl = TeamController(list(cfg.robots), cfg.controller)
    out = ReplayResult()
    dt = cfg.loop.period_s
    for k in sorted(measurements):
        raw = measurements[k]
        meas = {int(r): None if v is None else _measurement(v) for r, v in raw.items()}
        for r in restarts.get(k, []):  # the input gate restarted these filters live
            if meas.get(int(r)) is None:
                raise ReplayError(f"{path}: tick {k} restarts robot {r}'s filters without a measurement")
            ctl.restart_filters(int(r))
        t0 = time.perf_counter()
        cmds = ctl.tick(meas, dt)
        out.tick_seconds[k] = time.perf_counter() - t0
        out.ticks += 1
        for r, rec in estimates.get(k, {}).items():
            got = _decisions(ctl, r)
            for key, value in got.items():
                out.compared += 1
                if rec.get(key) != value and len(out.mismatches) < max_mismatches:
                    out.mismatches.append(
                        f"tick {k} robot {r} {key}: recorded {rec.get(key)!r}, replayed {value!r}"
                    )
        for r, duties in commands.get(k, {}).items():
            c = cmds[r]
            replayed = (int(c.duty_right), int(c.duty_left)) if c.enable else (0, 0)
            out.compared += 1
            if replayed != tuple(duties) and len(out.mismatches) < max_mismatches:
                out.mismatches.append(f"tick {k} robot {r} duties: recorded {duties}, replayed {replayed}")
    return out
