"""A small real run log for the log tests: a short lockstep mission on the in-process emulator.

Imported by the run-log tests (pytest puts this folder on ``sys.path``)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from host.cli_mission import DEMO_CONFIG
from host.config import LogConfig, parse_lab_config
from host.runtime.mission import Mission, MissionOptions

TEXT = DEMO_CONFIG.read_text()


def mission_log(path: Path, scenario: str = "fault_free", duration_s: float = 0.6,
                flush_every_s: float = 0.2, safety: bool = False) -> Path:
    """Run ``scenario`` for ``duration_s`` of simulated time (lockstep, in-process emulator) and
    log it to ``path``, a chunk every ``flush_every_s``: a few chunks, their message indexes, the
    metadata and the summary, like any run's log, in well under a second of simulation."""
    cfg = dataclasses.replace(parse_lab_config(TEXT, str(DEMO_CONFIG)), log=LogConfig(flush_every_s))
    if safety:  # the collision-avoidance filter on (opt-in), so the log has /safety records
        ctl = cfg.controller
        cfg = dataclasses.replace(cfg, controller=dataclasses.replace(
            ctl, safety=dataclasses.replace(ctl.safety, enabled=True)))
    Mission(MissionOptions(cfg, f"sim://{scenario}", config_text=TEXT, duration_s=duration_s,
                           log_path=path, scenario=scenario)).run()
    return path
