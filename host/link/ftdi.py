"""FTDI USB-serial adapters buffer received bytes for up to their latency timer (16 ms by
default), which delays every telemetry frame by more than a control tick.  On Linux the timer
is ``/sys/bus/usb-serial/devices/<tty>/latency_timer`` (milliseconds)."""

from __future__ import annotations

import os
from pathlib import Path

SYSFS = Path("/sys/bus/usb-serial/devices")


def latency_timer_ms(device: str, sysfs: Path = SYSFS) -> int | None:
    """The FTDI latency timer of ``device`` (e.g. /dev/ttyUSB0), or None if it has none."""
    name = os.path.basename(os.path.realpath(device))
    path = sysfs / name / "latency_timer"
    try:
        return int(path.read_text().strip())
    except (OSError, ValueError):
        return None


def latency_warning(device: str, sysfs: Path = SYSFS) -> str | None:
    """A warning with the fix when the latency timer is above 1 ms, else None."""
    ms = latency_timer_ms(device, sysfs)
    if ms is None or ms <= 1:
        return None
    name = os.path.basename(os.path.realpath(device))
    return (
        f"{device}: FTDI latency timer is {ms} ms, which delays telemetry by up to {ms} ms; "
        f"set it to 1 ms: echo 1 | sudo tee {sysfs / name / 'latency_timer'} "
        f"(or persistently with a udev rule: ATTR{{latency_timer}}=\"1\")"
    )
