"""``daftc sim``: the CLI serves a scenario, prints its endpoint, stops at the end."""

from __future__ import annotations

import argparse
import re
import select
import socket
import subprocess
import sys
import time
from pathlib import Path

import protocol
import protocol.messages
from sim_robot import cli

ROOT = Path(__file__).resolve().parents[2]
TIMEOUT = 30.0  # a bound on start-up under load, not a timing assertion


def test_register_adds_the_sim_subcommand_with_help_on_every_option() -> None:
    parser = argparse.ArgumentParser(prog="daftc")
    cli.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["sim", "--scenario", "fault_free", "--port", "socket://127.0.0.1:0"])
    assert args.func is cli.run and args.realtime is False
    sim = parser._subparsers._group_actions[0].choices["sim"]  # type: ignore[union-attr]
    for action in sim._actions:
        assert action.help, action.dest


def test_lockstep_cli_over_a_socket_runs_to_the_scenario_end(tmp_path: Path) -> None:
    scenario = tmp_path / "short.yaml"
    scenario.write_text("duration: 0.05\nrobots: [{id: 1}, {id: 2}]\n")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "host.cli",
            "sim",
            "--scenario",
            str(scenario),
            "--port",
            "socket://127.0.0.1:0",
            "--exit-at-end",
            "--quiet",
        ],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        ready, _, _ = select.select([proc.stdout], [], [], TIMEOUT)
        assert ready, "no endpoint line"
        line = proc.stdout.readline()
        match = re.search(r"socket://127\.0\.0\.1:(\d+)", line)
        assert match, line
        client = socket.create_connection(("127.0.0.1", int(match.group(1))), timeout=TIMEOUT)
        d = protocol.messages  # the host's CONFIG first: the gateway boots with an empty team
        client.sendall(protocol.encode_frame(protocol.Config(
            channel=d.DEFAULT_CHANNEL, data_rate=d.DEFAULT_DATA_RATE, tick_us=d.DEFAULT_TICK_US,
            retries=d.DEFAULT_RETRIES, retry_delay=d.DEFAULT_RETRY_DELAY, robot_mask=0b110,
            address_base=d.DEFAULT_ADDRESS_BASE)))
        for seq in range(1, 6):  # five lockstep ticks = the 50 ms duration
            client.sendall(
                b"".join(
                    protocol.encode_frame(
                        protocol.Command(
                            robot=a, seq=seq, duty_left=100, duty_right=100, flags=1, expiry_ms=100
                        )
                    )
                    for a in (1, 2)
                )
            )
        dec = protocol.FrameDecoder()
        msgs: list = []
        deadline = time.monotonic() + TIMEOUT
        while time.monotonic() < deadline:
            if not select.select([client], [], [], 0.1)[0]:
                continue
            data = client.recv(65536)
            if not data:
                break
            msgs += dec.feed(data)
        client.close()
        out, err = proc.communicate(timeout=TIMEOUT)
        assert proc.returncode == 0, err
        assert "stopped at t = 0.05 s" in out
        assert sum(isinstance(m, protocol.LinkStats) for m in msgs) == 5
        assert dec.errors == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_a_bad_scenario_is_a_one_line_error() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "host.cli", "sim", "--scenario", "no_such_thing"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=TIMEOUT,
    )
    assert proc.returncode == 2
    assert "no_such_thing" in proc.stderr and "Traceback" not in proc.stderr
