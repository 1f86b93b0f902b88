"""Scripts shared by the FIL tests: the host side of a session, at cycle numbers."""

from __future__ import annotations

import protocol
from sim_robot import fil

ADDRESS_BASE = bytes([0x64, 0x61, 0x66, 0x74])  # fw_config.h DAFTC_ADDRESS_BASE0..3
TICK_US = 10_000


def hello() -> protocol.Hello:
    return protocol.Hello(protocol_version=protocol.PROTOCOL_VERSION, schema_hash=protocol.SCHEMA_HASH)


def config(robots: list[int], retries: int = 2) -> protocol.Config:
    mask = 0
    for r in robots:
        mask |= 1 << r
    return protocol.Config(
        channel=76,
        data_rate=int(protocol.DataRate.RATE_2MBPS),
        tick_us=TICK_US,
        retries=retries,
        retry_delay=1,
        robot_mask=mask,
        address_base=ADDRESS_BASE,
    )


def session(robots: list[int], at_ms: float = 20.0) -> fil.Script:
    """HELLO then CONFIG for this team."""
    s = fil.Script()
    s.send(fil.ms(at_ms), hello())
    s.send(fil.ms(at_ms + 2), config(robots))
    return s


def command(robot: int, seq: int, left: int, right: int, expiry_ms: int = 200) -> protocol.Command:
    return protocol.Command(
        robot=robot,
        seq=seq,
        duty_left=left,
        duty_right=right,
        flags=int(protocol.CommandFlags.ENABLE),
        expiry_ms=expiry_ms,
    )
