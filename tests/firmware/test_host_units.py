"""The firmware's host-testable logic: C++ unit tests (firmware/tests/*.cpp) run one by one.

Each TEST(name) declared in the C++ sources becomes one pytest case; the binary prints
"PASS name" or "FAIL name: ..." and exits non-zero on failure.  The full-traffic run's serial
output is also decoded by the Python codec, so both codecs agree on every gateway frame.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
from fw_build import declared_tests, parse_metrics

import protocol

NAMES = declared_tests()


def run(binary: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(binary), *args], capture_output=True, text=True, timeout=300, check=False
    )


def test_every_declared_test_is_registered(host_tests: Path) -> None:
    proc = run(host_tests, "--list")
    assert proc.returncode == 0
    assert proc.stdout.split() == NAMES
    assert len(NAMES) >= 30


@pytest.mark.parametrize("name", NAMES)
def test_cpp(host_tests: Path, name: str) -> None:
    proc = run(host_tests, name)
    assert f"PASS {name}" in proc.stdout, proc.stdout + proc.stderr
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "RESULT ran=1 failed=0" in proc.stdout


def test_unknown_test_name_fails(host_tests: Path) -> None:
    proc = run(host_tests, "no_such_test")
    assert proc.returncode != 0
    assert "FAIL no_such_test" in proc.stdout


def test_full_traffic_loses_no_byte(host_tests: Path) -> None:
    """12 robots at 100 Hz, radio blocking for the worst case: zero overruns at every phase."""
    names = [n for n in NAMES if n.startswith("traffic_12_robots_radio_blocks_worst_case")]
    assert len(names) == 3
    proc = run(host_tests, *names)
    assert proc.returncode == 0, proc.stdout
    metrics = parse_metrics(proc.stdout)
    for n in names:
        assert metrics[n]["overruns"] == 0
        assert metrics[n]["frames_in"] == 12 * 200 + 2 + 1  # commands, HELLOs, CONFIG
        assert 0 < metrics[n]["ring_max_bytes"] < 255
        assert metrics[n]["max_transaction_us"] >= 1000  # the radio really blocked


@pytest.mark.parametrize("dump", ["gateway_out_4", "gateway_out_12"])
def test_gateway_output_decodes_in_python(host_tests: Path, tmp_path: Path, dump: str) -> None:
    test = {"gateway_out_4": "traffic_4_robots_100hz_every_tick",
            "gateway_out_12": "traffic_12_robots_100hz_modelled_radio"}[dump]
    proc = run(host_tests, "--dump", str(tmp_path), test)
    assert proc.returncode == 0, proc.stdout
    data = (tmp_path / f"{dump}.bin").read_bytes()
    expected = dict(
        (k, int(v)) for k, v in (line.split() for line in (tmp_path / f"{dump}.txt").read_text().splitlines())
    )
    dec = protocol.FrameDecoder()
    msgs = dec.feed(data)
    counts: dict[str, int] = {}
    for m in msgs:
        counts[m.NAME] = counts.get(m.NAME, 0) + 1
    errors = {k: v for k, v in dec.counters.items() if k != "frames" and v}
    assert errors == {}
    assert counts.get("TELEMETRY", 0) == expected["telemetry"] > 0
    assert counts.get("LINK_STATS", 0) == expected["link_stats"] > 0
    assert counts.get("READY", 0) == expected["ready"] >= 3  # boot + two HELLOs
    assert counts.get("ERROR", 0) == expected["error"] >= 1  # CONFIG acknowledged
    robots = {m.robot for m in msgs if m.NAME == "TELEMETRY"}
    assert robots == set(range(4 if dump.endswith("_4") else 12))
