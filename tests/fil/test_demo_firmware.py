"""``daftc demo --firmware``: the demo on the real gateway and robot .elf files in simavr."""

from __future__ import annotations

import json
from pathlib import Path

from host.cli import main


def test_demo_firmware_runs_the_mission_on_the_real_binaries(fil_built: None, tmp_path: Path) -> None:
    out = tmp_path / "fw"
    rc = main(["demo", "--firmware", "--duration", "1.5", "--no-plots", "--out", str(out)])
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["completed"] and summary["loop"]["ticks"] == 150
    assert "firmware in the loop" in summary["scenario"]
    assert all(r["telemetry_received"] > 100 for r in summary["robots"])  # the firmware answered
    assert all(r["fault_detected_at_s"] is None for r in summary["robots"])
    assert summary["link"]["serial_errors"] == 0
