"""The pre-arm checks (`daftc check`, host/check) against the real gateway and robot binaries in
simavr: a healthy team passes answers, versions, battery (the harness puts 6 V on the robots'
ADC7 divider, firmware/simavr/src/harness.c) and the IMU checks through the firmware's own code."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from sim_robot import fil
from sim_robot.scenario import load_scenario

pytestmark = pytest.mark.usefixtures("fil_built")

ROOT = Path(__file__).resolve().parents[2]


def test_the_quick_pre_arm_checks_pass_on_the_firmware(tmp_path: Path) -> None:
    cfg = yaml.safe_load((ROOT / "host" / "demo.yaml").read_text())
    cfg.setdefault("gateway", {})["radio"] = {"address_base": fil.FIRMWARE_ADDRESS_BASE}
    cfg_path = tmp_path / "demo_firmware.yaml"
    cfg_path.write_text(yaml.safe_dump(cfg))
    with fil.Serving(load_scenario("fault_free"), clock="lockstep") as fw:
        run = subprocess.run(
            [sys.executable, "-c", "import sys; from host.cli import main; sys.exit(main())", "check",
             "--config", str(cfg_path), "--port", fw.pty, "--clock", "lockstep",
             "--only", "answers,versions,battery,imu"],
            cwd=ROOT, capture_output=True, text=True, timeout=600, check=False)
    out = run.stdout + run.stderr
    assert run.returncode == 0, out
    for robot in (1, 2, 3, 4):
        assert f"robot {robot}   battery          PASS  6.0" in out, out
    assert "FAIL" not in out, out
