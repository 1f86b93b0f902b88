"""Shared helpers of the sim_robot tests (imported as a plain module from this folder)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import protocol
from sim_robot.faults import Fault, FaultSchedule
from sim_robot.gateway import Gateway
from sim_robot.physics import RobotState
from sim_robot.radio import LinkParams
from sim_robot.robot import FirmwareParams
from sim_robot.world import RobotSpec

ENABLE = int(protocol.CommandFlags.ENABLE)


def team(
    addresses: Sequence[int] = (1, 2, 3, 4),
    link: LinkParams | None = None,
    firmware: FirmwareParams | None = None,
) -> list[RobotSpec]:
    return [
        RobotSpec(
            a,
            RobotState(0.0, 0.5 * i, 0.0, 0.0, 0.0),
            link=link or LinkParams(),
            firmware=firmware or FirmwareParams(),
        )
        for i, a in enumerate(addresses)
    ]


def gateway(
    addresses: Sequence[int] = (1, 2, 3, 4),
    faults: Iterable[Fault] = (),
    seed: int = 7,
    policy: str = "explicit",
    link: LinkParams | None = None,
    firmware: FirmwareParams | None = None,
    configure: bool = True,
) -> Gateway:
    """A gateway with these robots in reach; ``configure``: as a host's handshake left it (CONFIG
    for all of them applied, its answer read; the boot READY waiting to be read)."""
    gw = Gateway(
        team(addresses, link, firmware),
        FaultSchedule(tuple(faults)),
        seed,
        policy=policy,  # type: ignore[arg-type]
    )
    if configure:
        configure_all(gw)
    return gw


def configure_all(gw: Gateway) -> None:
    """Send the CONFIG for every robot in reach, drop its answer, leave the boot READY waiting."""
    gw.read()
    gw.receive(gw.config_frame())
    (ok,) = decode(gw.read())
    assert isinstance(ok, protocol.Error) and ok.code == protocol.ErrorCode.OK, ok
    gw.announce()


def command(
    robot: int, seq: int, left: int = 150, right: int = 150, flags: int = ENABLE, expiry_ms: int = 100
) -> bytes:
    return protocol.encode_frame(
        protocol.Command(
            robot=robot, seq=seq, duty_left=left, duty_right=right, flags=flags, expiry_ms=expiry_ms
        )
    )


def decode(data: bytes) -> list[protocol.Message]:
    dec = protocol.FrameDecoder()
    out = dec.feed(data)
    assert dec.errors == 0, dec.counters  # the emulator only ever sends valid frames
    return out


def of_type(messages: Iterable[object], cls: type) -> list:
    return [m for m in messages if isinstance(m, cls)]
