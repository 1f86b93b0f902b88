"""``daftc flash`` against a fake avrdude on PATH: a stateful stand-in for a board's bootloader.

The fake keeps the board's flash (the written file's bytes) and EEPROM in a state file, answers
only at its bootloader's baud rate, can ignore EEPROM writes (as optiboot before v6 does), and
fails the way avrdude does for a missing port.  No hardware is needed.
"""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

from host.cli import main
from host.flash import FIRMWARE, FlashError, diagnose, plan_flash

FAKE_AVRDUDE = r'''#!PYTHON
import json, os, sys
from pathlib import Path
args = sys.argv[1:]
state_path = Path(os.environ["FAKE_BOARD"])
board = json.loads(state_path.read_text())
with open(os.environ["FAKE_AVRDUDE_LOG"], "a") as log:
    log.write(json.dumps(args) + "\n")
port = args[args.index("-P") + 1]
baud = int(args[args.index("-b") + 1])
if port != board["port"]:
    print(f"avrdude OS error: cannot open port {port}: No such file or directory", file=sys.stderr)
    print("avrdude error: unable to open programmer arduino on port " + port, file=sys.stderr)
    sys.exit(1)
if baud != board["baud"]:
    for i in range(1, 11):
        print(f"avrdude: stk500_getsync() attempt {i} of 10: not in sync: resp=0x00", file=sys.stderr)
    sys.exit(1)
ops = [args[i + 1] for i, a in enumerate(args) if a == "-U"]
for op in ops:
    mem, mode, value, fmt = op.rsplit(":", 3) if op.count(":") == 3 else (*op.split(":", 2), "")
    data = Path(value).read_text() if fmt == "i" else value
    if mode == "w":
        if mem == "eeprom" and board.get("ignores_eeprom"):
            continue
        board[mem] = data
    elif mode == "v":
        if board.get(mem) != data:
            print(f"avrdude: verification error, first mismatch at byte 0x0000 in {mem}", file=sys.stderr)
            print(f"avrdude: verification error; content mismatch", file=sys.stderr)
            sys.exit(1)
state_path.write_text(json.dumps(board))
print("avrdude done.  Thank you.", file=sys.stderr)
'''


@pytest.fixture(scope="module")
def built() -> None:
    for target in ("gateway", "robot"):
        done = subprocess.run(["make", "-s", "-C", str(FIRMWARE), target], capture_output=True, text=True,
                              timeout=900, check=False)
        assert done.returncode == 0, done.stdout + done.stderr


@pytest.fixture
def board(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> dict[str, object]:
    bindir = tmp_path / "bin"
    bindir.mkdir()
    fake = bindir / "avrdude"
    fake.write_text(FAKE_AVRDUDE.replace("PYTHON", sys.executable))
    fake.chmod(fake.stat().st_mode | stat.S_IXUSR)
    state = {"port": "/dev/ttyFAKE0", "baud": 115200, "flash": None, "eeprom": "0xff"}
    (tmp_path / "board.json").write_text(json.dumps(state))
    monkeypatch.setenv("PATH", f"{bindir}{os.pathsep}{os.environ['PATH']}")
    monkeypatch.setenv("FAKE_BOARD", str(tmp_path / "board.json"))
    monkeypatch.setenv("FAKE_AVRDUDE_LOG", str(tmp_path / "avrdude.log"))
    return {"dir": tmp_path}


def _state(board: dict[str, object]) -> dict[str, object]:
    return json.loads((Path(str(board["dir"])) / "board.json").read_text())


def _set(board: dict[str, object], **changes: object) -> None:
    path = Path(str(board["dir"])) / "board.json"
    path.write_text(json.dumps({**json.loads(path.read_text()), **changes}))


def _calls(board: dict[str, object]) -> list[list[str]]:
    log = Path(str(board["dir"])) / "avrdude.log"
    return [json.loads(ln) for ln in log.read_text().splitlines()] if log.exists() else []


def test_flash_a_robot_builds_writes_the_id_and_verifies(
    built: None, board: dict[str, object], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["flash", "robot", "--port", "/dev/ttyFAKE0", "--id", "3"]) == 0
    out = capsys.readouterr().out
    assert "make -s -C" in out and "robot on /dev/ttyFAKE0 flashed and verified, robot id 3" in out
    st = _state(board)
    assert st["flash"] == (FIRMWARE / "build" / "robot.hex").read_text() and st["eeprom"] == "0x03"
    write, verify = _calls(board)
    assert "flash:w:" + str(FIRMWARE / "build" / "robot.hex") + ":i" in write and "eeprom:w:0x03:m" in write
    assert "eeprom:v:0x03:m" in verify and any(a.startswith("flash:v:") for a in verify)


def test_flash_the_gateway_writes_no_eeprom(built: None, board: dict[str, object]) -> None:
    assert main(["flash", "gateway", "--port", "/dev/ttyFAKE0", "--no-build"]) == 0
    assert _state(board)["flash"] == (FIRMWARE / "build" / "gateway.hex").read_text()
    assert _state(board)["eeprom"] == "0xff"
    assert not any(a.startswith("eeprom") for call in _calls(board) for a in call)


def test_dry_run_prints_the_commands_and_runs_nothing(
    board: dict[str, object], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["flash", "robot", "--port", "/dev/ttyUSB1", "--id", "12", "--dry-run"]) == 0
    lines = capsys.readouterr().out.splitlines()
    commands = [ln for ln in lines if not ln.startswith("#")]
    assert commands[0] == f"make -s -C {FIRMWARE} robot"
    assert commands[1].startswith("avrdude -p m328p -c arduino -P /dev/ttyUSB1 -b 115200 -D -U flash:w:")
    assert commands[1].endswith("-U eeprom:w:0x0c:m") and commands[2].endswith("-U eeprom:v:0x0c:m")
    assert _calls(board) == []


def test_wrong_port_is_named(
    built: None, board: dict[str, object], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["flash", "robot", "--port", "/dev/ttyUSB7", "--id", "1", "--no-build"]) == 2
    err = capsys.readouterr().err
    assert "failed on /dev/ttyUSB7" in err and "wrong port" in err and "cannot open port" in err
    assert _state(board)["flash"] is None


def test_an_old_bootloader_baud_is_named_and_57600_works(
    built: None, board: dict[str, object], capsys: pytest.CaptureFixture[str]
) -> None:
    _set(board, baud=57600)
    assert main(["flash", "robot", "--port", "/dev/ttyFAKE0", "--id", "2", "--no-build"]) == 2
    err = capsys.readouterr().err
    assert "no bootloader answered" in err and "try --baud 57600" in err and "not in sync" in err
    assert _state(board)["flash"] is None
    argv = ["flash", "robot", "--port", "/dev/ttyFAKE0", "--id", "2", "--baud", "57600", "--no-build"]
    assert main(argv) == 0
    assert _state(board)["eeprom"] == "0x02"


def test_a_bootloader_that_ignores_eeprom_writes_fails_verification(
    built: None, board: dict[str, object], capsys: pytest.CaptureFixture[str]
) -> None:
    _set(board, ignores_eeprom=True)
    assert main(["flash", "robot", "--port", "/dev/ttyFAKE0", "--id", "5", "--no-build"]) == 2
    err = capsys.readouterr().err
    assert "verify the flash and the id failed" in err and "ignores EEPROM writes" in err
    assert "flashed and verified" not in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["flash", "gateway", "--port", "/dev/ttyUSB0", "--id", "3"], "the gateway has no robot id"),
        (["flash", "robot", "--port", "/dev/ttyUSB0", "--id", "32"], "a robot id is 0..31"),
        (["flash", "robot", "--port", "/dev/ttyUSB0", "--id", "-1"], "a robot id is 0..31"),
        (["flash", "robot", "--port", "/dev/ttyUSB0", "--baud", "0"], "not a bootloader baud rate"),
        (["flash", "robot", "--port", ""], "--port is required"),
    ],
)
def test_bad_input_is_refused_before_anything_runs(
    argv: list[str], says: str, board: dict[str, object], capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(argv) == 2
    assert says in capsys.readouterr().err
    assert _calls(board) == []


def test_no_avrdude_installed_says_how_to_get_it(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("PATH", str(tmp_path))  # neither make nor avrdude on it
    plan = plan_flash("gateway", "/dev/ttyUSB0", build=False)
    from host.flash import execute

    with pytest.raises(FlashError, match="avrdude is not installed"):
        execute(plan)


def test_diagnose_names_each_usual_cause() -> None:
    denied = "avrdude: ser_open(): can't open device \"/dev/ttyUSB0\": Permission denied"
    assert "dialout" in diagnose(denied)[0]
    assert "57600" in diagnose("avrdude: stk500_recv(): programmer is not responding")[0]
    assert "ATmega328P" in diagnose("avrdude: Expected signature for ATmega328P is 1E 95 0F")[0]
    assert diagnose("something entirely new") == []


def test_a_failed_build_is_named_and_nothing_is_flashed(
    board: dict[str, object], capsys: pytest.CaptureFixture[str]
) -> None:
    fake_make = Path(str(board["dir"])) / "bin" / "make"
    fake_make.write_text("#!/bin/sh\necho 'src/hw/robot_main.cpp:12: error: expected ;' >&2\nexit 2\n")
    fake_make.chmod(0o755)
    assert main(["flash", "robot", "--port", "/dev/ttyFAKE0", "--id", "3"]) == 2
    err = capsys.readouterr().err
    assert "build firmware/build/robot.hex" in err and "failed (exit 2)" in err and "expected ;" in err
    assert _calls(board) == []
