"""``daftc sim --gateway K``: each gateway of a multi-gateway scenario in its own process on its own
socket; a mission drives both over the stream lockstep and completes with every robot heard."""

from __future__ import annotations

import re
import select
import subprocess
import sys
from pathlib import Path

from host.cli_mission import DEMO_CONFIG
from host.config import parse_lab_config
from host.runtime.mission import Mission, MissionOptions

ROOT = Path(__file__).resolve().parents[2]
TIMEOUT = 120.0


def _serve(k: int) -> tuple[subprocess.Popen[str], str]:
    proc = subprocess.Popen([sys.executable, "-m", "host.cli", "sim", "--scenario", "two_gateways",
                             "--gateway", str(k), "--port", "socket://127.0.0.1:0", "--quiet"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], TIMEOUT)
    assert ready, "no endpoint line"
    line = proc.stdout.readline()
    match = re.search(r"socket://127\.0\.0\.1:\d+", line)
    assert match and "two_gateways.gateway" + str(k) in line, line
    return proc, match.group(0)


def test_two_daftc_sim_gateways_drive_one_mission() -> None:
    procs: list[subprocess.Popen[str]] = []
    try:
        ports = []
        for k in (0, 1):
            proc, port = _serve(k)
            procs.append(proc)
            ports.append(port)
        text = (f"gateways:\n  - {{port: \"{ports[0]}\", channel: 76, robots: [1, 2]}}\n"
                f"  - {{port: \"{ports[1]}\", channel: 90, robots: [3, 4], radio_ids: [1, 2]}}\n"
                + DEMO_CONFIG.read_text())
        m = Mission(MissionOptions(parse_lab_config(text, "lab.yaml"), "", config_text=text,
                                   clock="lockstep", duration_s=1.0))
        assert m.stream_lockstep and len(m.links) == 2
        s = m.run().summary
        assert s["outcome"] == "completed", s["reasons"]
        assert all(r["telemetry_received"] >= 95 for r in s["robots"]), s["robots"]
    finally:
        for proc in procs:
            proc.terminate()
            proc.wait(timeout=TIMEOUT)
