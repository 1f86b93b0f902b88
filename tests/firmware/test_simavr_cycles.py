"""The cycle benchmark (tools/cycle_bench.cpp) runs in simavr and reports every figure.

This is a functional check of the measurement tool (README.md quotes its figures); it asserts
no speed, only that each figure is present and consistent (a tick of 12 robots costs more CPU
than one of 4; the stack canary was still intact).
"""

from __future__ import annotations

import re

from fw_build import make

LINE = re.compile(r"(\w+) robots=(\d+) cycles=(\d+)")


def test_cycle_bench_reports_all_figures() -> None:
    proc = make("cycles", timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    figures = {(m.group(1), int(m.group(2))): int(m.group(3)) for m in LINE.finditer(proc.stdout)}
    for key in [("drain", 4), ("drain", 12), ("tick", 4), ("tick", 12), ("uart_write_30", 0),
                ("frame_encode_telemetry", 0), ("stack_unused_bytes", 0),
                ("stack_bytes_below_poll", 0)]:
        assert key in figures, proc.stdout
    assert figures[("tick", 12)] > figures[("tick", 4)] > 0
    assert figures[("drain", 12)] > figures[("drain", 4)] > 0
    assert figures[("stack_unused_bytes", 0)] > 0
    assert 100 < figures[("stack_bytes_below_poll", 0)] < 1024  # the gateway's depth, measured
    assert "done" in proc.stdout
