"""The lab configuration: one YAML file for the robots, the gateway, the loop and the controller.

    cfg = load_lab_config("configs/lab4.yaml")        # LabConfig, every value checked
    daftc config check configs/lab4.yaml              # the same from the shell

Top-level sections (all optional except ``robots``; every default is documented in
configs/lab4.yaml)::

    robots:     [1, 2, 3, 4]          team addresses (0..31); docs/model.md's robot i is address i
    gateway:    port, baudrate, handshake_timeout_s, radio: {channel, data_rate, ...}
    loop:       period_s, command_expiry_ms, duration_s,
                realtime: {priority, cpus, lock_memory, required}   (host.runtime.realtime)
    odometry:   ticks_per_rev, use_pose, max_pose_age_s, gyro_weight
    log:        flush_every_s
    controller: the controller's nested configuration (host.team.config.TeamControllerConfig):
                robot, estimator, tracker, smc, trajectory, formation, graph, team

A bad file raises :class:`LabConfigError` naming the file, the line and the dotted key.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

import protocol
from host.errors import ConfigError
from host.estimation.config_dict import ConfigBase, require
from host.link.session import RadioSettings
from host.runtime.realtime import RealtimeRequest
from host.team.config import TeamControllerConfig

DATA_RATES = {"1mbps": protocol.DataRate.RATE_1MBPS, "2mbps": protocol.DataRate.RATE_2MBPS,
              "250kbps": protocol.DataRate.RATE_250KBPS}


class LabConfigError(ConfigError):
    """A lab configuration file is invalid: names the file, the line and the key."""

    def __init__(self, source: str, line: int, key: str, detail: str) -> None:
        self.source = source
        self.line = line
        self.detail = detail
        where = f"{source}:{line}" if line else source
        ConfigError.__init__(self, key, detail)
        self.args = (f"{where}: {key}: {detail}",)

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class RadioConfig(ConfigBase):
    channel: int = 76  # nRF24L01 channel, 2400 + n MHz (0..125)
    data_rate: str = "2mbps"  # 250kbps, 1mbps or 2mbps
    retries: int = 3  # auto-retransmit count (0..15)
    retry_delay: int = 1  # (n + 1) * 250 us (0..15)
    address_base: str = "daft"  # 4 ASCII characters; robot i listens on these + the byte i
    addresses: tuple[tuple[int, str], ...] = ()  # explicit [robot, 10 hex digits] overrides

    def __post_init__(self) -> None:
        require(0 <= self.channel <= 125, "gateway.radio.channel", "must lie in 0..125")
        require(self.data_rate in DATA_RATES, "gateway.radio.data_rate",
                f"must be one of {', '.join(sorted(DATA_RATES))}")
        require(0 <= self.retries <= 15, "gateway.radio.retries", "must lie in 0..15")
        require(0 <= self.retry_delay <= 15, "gateway.radio.retry_delay", "must lie in 0..15")
        require(len(self.address_base.encode()) == 4, "gateway.radio.address_base",
                "must be 4 ASCII characters")
        for robot, hexaddr in self.addresses:
            ok = len(hexaddr) == 10 and all(c in "0123456789abcdefABCDEF" for c in hexaddr)
            require(ok, "gateway.radio.addresses", f"robot {robot}: address must be 10 hex digits")


@dataclass(frozen=True)
class GatewayConfig(ConfigBase):
    port: str = "sim://partial_fault"  # /dev/ttyUSB0, socket://HOST:PORT, or sim://SCENARIO (emulator)
    baudrate: int = 1_000_000  # the gateway firmware's rate, exact at 16 MHz (firmware/README.md)
    handshake_timeout_s: float = 5.0
    radio: RadioConfig = field(default_factory=RadioConfig)

    def __post_init__(self) -> None:
        require(self.baudrate > 0, "gateway.baudrate", "must be > 0")
        require(self.handshake_timeout_s > 0, "gateway.handshake_timeout_s", "must be > 0")


@dataclass(frozen=True)
class LoopConfig(ConfigBase):
    period_s: float = 0.01  # the control tick
    command_expiry_ms: int = 100  # how long a robot may keep applying one command
    duration_s: float = 60.0  # mission length in mission time
    realtime: RealtimeRequest = field(default_factory=RealtimeRequest)  # wall-clock runs only

    def __post_init__(self) -> None:
        require(0.001 <= self.period_s <= 0.06, "loop.period_s", "must lie in [0.001, 0.06]")
        require(1 <= self.command_expiry_ms <= 1000, "loop.command_expiry_ms", "must lie in 1..1000")
        require(self.duration_s > 0, "loop.duration_s", "must be > 0")


@dataclass(frozen=True)
class OdometryConfig(ConfigBase):
    ticks_per_rev: int = 1440  # encoder counts per wheel revolution
    use_pose: bool = True  # use POSE messages (external localisation) when they arrive
    max_pose_age_s: float = 0.05  # an older POSE is ignored and dead reckoning is used
    gyro_weight: float = 0.0  # heading rate = (1 - w) * encoders + w * gyro

    def __post_init__(self) -> None:
        require(self.ticks_per_rev > 0, "odometry.ticks_per_rev", "must be > 0")
        require(self.max_pose_age_s > 0, "odometry.max_pose_age_s", "must be > 0")
        require(0.0 <= self.gyro_weight <= 1.0, "odometry.gyro_weight", "must lie in [0, 1]")


@dataclass(frozen=True)
class LogConfig(ConfigBase):
    flush_every_s: float = 1.0  # a crash loses at most this much of the log

    def __post_init__(self) -> None:
        require(0 < self.flush_every_s <= 10, "log.flush_every_s", "must lie in (0, 10]")


@dataclass(frozen=True)
class LabConfig(ConfigBase):
    robots: tuple[int, ...] = (1, 2, 3, 4)
    gateway: GatewayConfig = field(default_factory=GatewayConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)
    odometry: OdometryConfig = field(default_factory=OdometryConfig)
    log: LogConfig = field(default_factory=LogConfig)
    controller: TeamControllerConfig = field(default_factory=TeamControllerConfig)

    def __post_init__(self) -> None:
        require(len(self.robots) >= 1, "robots", "needs at least one robot")
        require(len(set(self.robots)) == len(self.robots), "robots", "robot addresses must be distinct")
        for r in self.robots:
            require(0 <= r <= 31, "robots", f"address {r} outside 0..31")

    def radio_settings(self) -> RadioSettings:
        radio = self.gateway.radio
        return RadioSettings(
            channel=radio.channel,
            data_rate=DATA_RATES[radio.data_rate],
            tick_us=round(self.loop.period_s * 1e6),
            retries=radio.retries,
            retry_delay=radio.retry_delay,
            address_base=radio.address_base.encode(),
            robot_addresses={r: bytes.fromhex(a) for r, a in radio.addresses},
        )


def _key_lines(node: yaml.Node, prefix: str = "", out: dict[str, int] | None = None) -> dict[str, int]:
    """Dotted key -> 1-based line, for every mapping key and list item in ``node``."""
    out = {} if out is None else out
    if isinstance(node, yaml.MappingNode):
        for k, v in node.value:
            key = f"{prefix}.{k.value}" if prefix else str(k.value)
            out[key] = k.start_mark.line + 1
            _key_lines(v, key, out)
    elif isinstance(node, yaml.SequenceNode):
        for i, v in enumerate(node.value):
            key = f"{prefix}[{i}]"
            out[key] = v.start_mark.line + 1
            _key_lines(v, key, out)
    return out


def _line_of(key: str, lines: Mapping[str, int]) -> int:
    """The line of ``key``; else of a key it is the tail of (checks inside the controller name
    keys relative to their section); else of the nearest enclosing key; 0 if none."""
    probe = key
    while probe:
        if probe in lines:
            return lines[probe]
        for k, line in lines.items():
            if k.endswith("." + probe):
                return line
        probe = probe.rpartition(".")[0]
    return 0


def parse_lab_config(text: str, source: str = "<config>") -> LabConfig:
    """Check and build a LabConfig from YAML text."""
    try:
        node = yaml.compose(text)
        data: Any = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        line = mark.line + 1 if mark is not None else 0
        problem = getattr(exc, "problem", None) or exc
        raise LabConfigError(source, line, "(file)", f"not valid YAML: {problem}") from exc
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise LabConfigError(source, 1, "(file)", "the top level must be a mapping of sections")
    lines = _key_lines(node) if node is not None else {}
    data = dict(data)
    radio = data.get("gateway", {}).get("radio") if isinstance(data.get("gateway"), dict) else None
    if isinstance(radio, dict) and isinstance(radio.get("addresses"), dict):  # {robot: hex} is friendlier
        radio["addresses"] = [[k, v] for k, v in radio["addresses"].items()]
    try:
        return LabConfig.from_dict(data, where="")
    except ConfigError as exc:
        key = exc.key.removeprefix("LabConfig").lstrip(".")
        detail = str(exc).partition(": ")[2] or str(exc)
        raise LabConfigError(source, _line_of(key, lines), key, detail) from exc


def load_lab_config(path: str | Path) -> LabConfig:
    """Read and check the lab configuration file at ``path``."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise LabConfigError(str(p), 0, "(file)", f"cannot read: {exc.strerror or exc}") from exc
    return parse_lab_config(text, str(p))
