"""``daftc sim`` in a separate process, for benchmarks and tests that need a real pty or socket.

    with SimProcess("partial_fault", port="pty") as sim:        # or port="socket://127.0.0.1:0"
        run_against(sim.endpoint)                             # /dev/pts/N or socket://HOST:PORT

The endpoint is read from the first line ``daftc sim`` prints; the process is terminated on exit.
"""

from __future__ import annotations

import re
import select
import subprocess
import sys
from pathlib import Path
from types import TracebackType

from sim_robot.errors import EndpointError

ROOT = Path(__file__).resolve().parent.parent
_ENDPOINT = re.compile(r"(/dev/pts/\d+|socket://[\w.:\[\]\-]+)")


class SimProcess:
    def __init__(self, scenario: str, port: str = "pty", *extra: str, timeout_s: float = 30.0) -> None:
        self.args = [
            sys.executable,
            "-m",
            "host.cli",
            "sim",
            "--scenario",
            scenario,
            "--port",
            port,
            "--quiet",
            *extra,
        ]
        self.timeout_s = timeout_s
        self.proc: subprocess.Popen[str] | None = None
        self.endpoint = ""

    def __enter__(self) -> SimProcess:
        self.proc = subprocess.Popen(
            self.args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
        )
        assert self.proc.stdout is not None
        if not select.select([self.proc.stdout], [], [], self.timeout_s)[0]:
            self.close()
            raise EndpointError(f"daftc sim printed no endpoint within {self.timeout_s:g} s")
        line = self.proc.stdout.readline()
        match = _ENDPOINT.search(line)
        if not match:
            self.close()
            raise EndpointError(f"no pty path or socket URL in daftc sim's first line: {line!r}")
        self.endpoint = match.group(1)
        return self

    def close(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=10)

    def __exit__(
        self, t: type[BaseException] | None, v: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
