"""Safe stop and clear errors at the edges of a mission."""

from __future__ import annotations

from pathlib import Path

import pytest

import protocol
from host.cli import main
from host.cli_mission import DEMO_CONFIG
from host.config import parse_lab_config
from host.link import open_transport
from host.link.ftdi import latency_timer_ms, latency_warning
from host.runtime.mission import Mission, MissionOptions

TEXT = DEMO_CONFIG.read_text()
CFG = parse_lab_config(TEXT)


def test_ctrl_c_sends_estop_to_every_robot_before_exit() -> None:
    def interrupt(t: float, _: str) -> None:
        if t >= 1.0:
            raise KeyboardInterrupt

    m = Mission(MissionOptions(CFG, "sim://fault_free", config_text=TEXT, on_progress=interrupt))
    gateway = m.transport.gateway  # type: ignore[attr-defined]
    s = m.run().summary  # Ctrl-C ends the mission; it is not re-raised
    assert s["outcome"] == "aborted" and [r["code"] for r in s["reasons"]] == ["interrupted"]
    assert s["loop"]["ticks"] == 100 and not m.completed  # tick 100 was interrupted in its progress call
    assert gateway.counters["estops"] == 1
    for r in (1, 2, 3, 4):
        fw = gateway.robots[r].firmware
        assert fw.duties() == (0.0, 0.0)
        assert fw.status & protocol.TelemetryStatus.ESTOP_LATCHED


def test_the_end_of_a_mission_also_stops_the_robots() -> None:
    m = Mission(MissionOptions(CFG, "sim://fault_free", config_text=TEXT, duration_s=1.0))
    m.run()
    gateway = m.transport.gateway  # type: ignore[attr-defined]
    assert all(gateway.robots[r].firmware.duties() == (0.0, 0.0) for r in (1, 2, 3, 4))


def _cfg(tmp_path: Path, timeout: float = 0.3) -> Path:
    p = tmp_path / "lab.yaml"
    p.write_text(
        TEXT.replace(
            "gateway:\n  port: sim://partial_fault",
            f"gateway:\n  port: sim://partial_fault\n  handshake_timeout_s: {timeout}",
        )
    )
    return p


def test_no_gateway_is_a_clear_error(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    lonely = open_transport("virtual://nobody-home")  # the other end: nothing answers
    try:
        rc = main(
            [
                "run",
                "--config",
                str(_cfg(tmp_path)),
                "--port",
                "virtual://nobody-home",
                "--clock",
                "lockstep",
                "--duration",
                "1",
            ]
        )
    finally:
        lonely.close()
    assert rc == 2
    err = capsys.readouterr().err
    assert "no READY from a gateway within 0.3 s" in err and "is the gateway flashed" in err


def test_a_gateway_of_another_version_is_refused_naming_both(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    gateway_end = open_transport("virtual://old-gateway")
    ready = protocol.Ready(
        protocol_version=7,
        schema_hash=0x0BADF00D,
        build_id=1,
        role=protocol.Role.GATEWAY,
        capabilities=0,
        max_robots=12,
    )
    gateway_end.write(protocol.encode_frame(ready, version=7))
    try:
        rc = main(
            [
                "run",
                "--config",
                str(_cfg(tmp_path)),
                "--port",
                "virtual://old-gateway",
                "--clock",
                "lockstep",
                "--duration",
                "1",
            ]
        )
    finally:
        gateway_end.close()
    assert rc == 2
    err = capsys.readouterr().err
    assert "gateway speaks protocol v7 (schema 0x0BADF00D)" in err
    assert f"this host speaks v{protocol.PROTOCOL_VERSION}" in err


def test_ftdi_latency_timer_above_1ms_is_reported_with_the_fix(tmp_path: Path) -> None:
    dev = tmp_path / "ttyUSB0"
    dev.write_text("")
    sysfs = tmp_path / "sys"
    (sysfs / "ttyUSB0").mkdir(parents=True)
    (sysfs / "ttyUSB0" / "latency_timer").write_text("16\n")
    assert latency_timer_ms(str(dev), sysfs) == 16
    note = latency_warning(str(dev), sysfs)
    assert note is not None and "16 ms" in note and "echo 1 | sudo tee" in note
    (sysfs / "ttyUSB0" / "latency_timer").write_text("1\n")
    assert latency_warning(str(dev), sysfs) is None
    assert latency_warning(str(tmp_path / "ttyACM0"), sysfs) is None  # not an FTDI device


def test_ctrl_c_in_daftc_demo_writes_an_aborted_summary(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    import host.cli_mission as cli_mission

    class Interrupting:  # the live status, whose call is where Ctrl-C lands
        def __call__(self, t: float, text: str) -> None:
            if t >= 1.0:
                raise KeyboardInterrupt

    monkeypatch.setattr(cli_mission, "_Status", Interrupting)
    out = tmp_path / "demo"
    rc = main(["demo", "--scenario", "fault_free", "--duration", "5", "--out", str(out), "--no-plots"])
    assert rc == 3
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "aborted" and summary["completed"] is False
    assert [r["code"] for r in summary["reasons"]] == ["interrupted"]
    assert summary["loop"]["ticks"] == 100 and summary["link"]["estop_attempts"][-1]["ok"]
    assert (out / "log.mcap").stat().st_size > 0
    assert "outcome aborted (exit 3)" in capsys.readouterr().out


def test_a_failed_start_creates_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out" / "run1"
    lonely = open_transport("virtual://nobody-home-2")
    try:
        rc = main(["run", "--config", str(_cfg(tmp_path)), "--port", "virtual://nobody-home-2",
                   "--clock", "lockstep", "--duration", "1", "--out", str(out)])
    finally:
        lonely.close()
    assert rc == 2 and "no READY" in capsys.readouterr().err
    assert not out.exists() and not out.parent.exists()
