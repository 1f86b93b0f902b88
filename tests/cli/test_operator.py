"""What an operator sees: the live status on a terminal and in a pipe, the loop's timing in
lockstep, and the errors of the usual mistakes (a misspelled scenario, no gateway attached)."""

from __future__ import annotations

import argparse
import os
import pty
import select
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from host.cli import build_parser, main
from host.cli_mission import _loop_timing_lines, _print_summary, _Status

ROOT = Path(__file__).resolve().parents[2]
STATUS = "  1.0/3 s  link up, reconnects 0, serial errors 0 in/0 out | R1 link 100% P(f) 0.00 zeta - healthy"


def _read_all(fd: int) -> bytes:
    out = b""
    while True:
        ready, _, _ = select.select([fd], [], [], 0)
        if not ready:
            return out
        try:
            chunk = os.read(fd, 65536)
        except OSError:  # EIO: the other side is closed
            return out
        if not chunk:
            return out
        out += chunk


def test_status_on_a_pty_redraws_in_place() -> None:
    master, slave = pty.openpty()
    with open(slave, "w", encoding="utf-8", closefd=True) as tty:
        status = _Status(tty)  # detects the terminal from the stream it writes to
        assert status.tty
        status(1.0, STATUS)
        status(2.0, STATUS.replace("1.0/3", "2.0/3"))
        text = _read_all(master).decode()
    os.close(master)
    first, _, second = text.partition("\x1b[2F")  # the second frame moves up over the first's 2 rows
    assert "\x1b[2Kmission   1.0/3 s" in first and "\x1b[2KR1 link 100%" in first
    assert second.startswith("\x1b[2Kmission   2.0/3 s"), repr(text)


def test_status_in_a_pipe_prints_plain_lines() -> None:
    r, w = os.pipe()
    with open(w, "w", encoding="utf-8") as pipe:
        status = _Status(pipe)
        assert not status.tty
        status(1.0, STATUS)
        status(2.0, STATUS)
    with open(r, encoding="utf-8") as got:
        text = got.read()
    assert "\x1b" not in text
    assert text.splitlines() == ["[1.0/3 s  link up, reconnects 0, serial errors 0 in/0 out] "
                                 "R1 link 100% P(f) 0.00 zeta - healthy"] * 2


def _demo_argv(out: Path) -> list[str]:
    return [sys.executable, "-m", "host.cli", "demo", "--scenario", "fault_free", "--duration", "2.5",
            "--no-plots", "--out", str(out)]


def test_demo_under_a_real_pty_redraws_and_piped_prints_lines(tmp_path: Path) -> None:
    master, slave = pty.openpty()
    proc = subprocess.Popen(_demo_argv(tmp_path / "tty"), stdin=slave, stdout=slave, stderr=slave, cwd=ROOT)
    os.close(slave)
    raw = b""
    while True:  # read until the child closes the terminal (EIO), or the child's own timeout
        ready, _, _ = select.select([master], [], [], 300)
        if not ready:
            proc.kill()
            pytest.fail("no output from daftc demo under a pty for 300 s")
        try:
            chunk = os.read(master, 65536)
        except OSError:
            break
        if not chunk:
            break
        raw += chunk
    os.close(master)
    assert proc.wait(timeout=60) == 0, raw.decode(errors="replace")
    text = raw.decode()
    assert text.count("\x1b[2Kmission ") == 3  # t = 0, 1, 2 s
    assert text.count("\x1b[5F") == 2  # each later frame moves up over the 5 rows of the one before
    piped = subprocess.run(_demo_argv(tmp_path / "pipe"), capture_output=True, text=True, timeout=300,
                           cwd=ROOT, check=False)
    assert piped.returncode == 0, piped.stderr
    assert "\x1b" not in piped.stdout
    lines = [ln for ln in piped.stdout.splitlines() if ln.startswith("[")]
    head = "/2.5 s  link up, reconnects 0, serial errors 0 in/0 out"
    assert [ln.split("]")[0] for ln in lines] == [f"[{t}{head}" for t in ("0.0", "1.0", "2.0")]


def _loop(clock: str, overruns: int) -> dict[str, object]:
    return {"ticks": 400, "overruns": overruns, "tick_compute_p50_ms": 10.3, "tick_compute_p99_ms": 22.0,
            "clock": clock, "skipped_slots": 0,
            "realtime": {"priority": 0, "cpus": [], "memory_locked": False, "warnings": []},
            "slow_ticks": [{"k": 3, "ms": 11.2, "missed": 0}]}


def test_lockstep_compute_over_budget_is_not_reported_as_overruns(capsys: pytest.CaptureFixture[str]) -> None:
    team = {"formation_error_rms_m": 0.002, "formation_error_max_m": 0.004}
    _print_summary({"scenario": "x", "outcome": "completed", "robots": [], "team": team,
                    "loop": _loop("lockstep", 154)}, None, period_s=0.01)
    out = capsys.readouterr().out
    assert "overrun" not in out and "slow tick" not in out
    assert "compute over the 10 ms period on 154 of 400 ticks: not a missed deadline" in out
    assert "A first run after set-up is slower" in out


def test_lockstep_within_budget_and_wall_clock_overruns() -> None:
    assert _loop_timing_lines(_loop("lockstep", 0), 0.01) == [
        "compute within the 10 ms period on every tick (lockstep: simulated time, no deadline to miss)"]
    assert _loop_timing_lines(_loop("wall", 2), 0.01) == [
        "2 overruns (ticks whose compute took longer than the 10 ms period)"]
    assert _loop_timing_lines(_loop("wall", 0), 0.01) == []


def test_a_misspelled_scenario_gets_did_you_mean(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["demo", "--scenario", "partial_falt", "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert "did you mean 'partial_fault'?" in err and "shipped: fault_free, lossy_link" in err
    assert main(["run", "--config", "host/demo.yaml", "--port", "sim://sever_fault", "--no-plots"]) == 2
    assert "did you mean 'severe_fault'?" in capsys.readouterr().err
    assert main(["demo", "--scenario", "zzzzqqq", "--no-plots"]) == 2
    err = capsys.readouterr().err
    assert "did you mean" not in err and "not a shipped scenario" in err


def test_run_without_a_gateway_says_how_to_run_without_hardware(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["run", "--config", "configs/lab4.yaml", "--port", str(tmp_path / "ttyUSB9")]) == 2
    err = capsys.readouterr().err
    assert "cannot open" in err and "--port sim://partial_fault" in err and "daftc sim" in err
    assert not (tmp_path / "out").exists()


def test_a_silent_gateway_says_how_to_run_without_hardware(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "lab.yaml"
    text = (ROOT / "configs" / "lab4.yaml").read_text(encoding="utf-8")
    cfg.write_text(text.replace("handshake_timeout_s: 5.0", "handshake_timeout_s: 0.3"), encoding="utf-8")
    master, slave = pty.openpty()  # a port that opens and never answers: nothing flashed on it
    try:
        assert main(["run", "--config", str(cfg), "--port", os.ttyname(slave)]) == 2
    finally:
        os.close(slave)
        os.close(master)
    err = capsys.readouterr().err
    assert "READY" in err and "--port sim://partial_fault" in err and "daftc flash gateway" in err


def _parsers() -> Iterator[tuple[str, argparse.ArgumentParser]]:
    def walk(p: argparse.ArgumentParser, name: str) -> Iterator[tuple[str, argparse.ArgumentParser]]:
        yield name, p
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub, sp in action.choices.items():
                    yield from walk(sp, f"{name} {sub}")

    return walk(build_parser(), "daftc")


def test_every_help_text_is_plain_text() -> None:
    names = []
    for name, parser in _parsers():
        names.append(name)
        text = parser.format_help()
        assert "`" not in text, f"{name} --help shows reStructuredText markup:\n{text}"
        assert ":func:" not in text and ":class:" not in text, name
    assert {"daftc run", "daftc demo", "daftc sim", "daftc protocol info", "daftc config check"} <= set(names)


def test_sim_help_explains_the_status_flags() -> None:
    text = dict(_parsers())["daftc sim"].format_help()
    for flag in ("D  driving", "F  failsafe", "E  E-STOP latched", "-  idle"):
        assert flag in text, text
