"""Scenarios: a team, its faults and its radio conditions, in one YAML file.

Format (every key except ``robots`` is optional; units SI unless the key says ms/us)::

    name: partial_fault               # defaults to the file name
    description: free text
    seed: 1                           # every random stream of the run derives from it
    duration: 60.0                    # s the mission lasts (hosts, benchmarks and
                                      #   `daftc sim --exit-at-end` read it); null = open-ended
    tick_ms: 10                       # radio tick until the host's CONFIG sets tick_us
    pose: true                        # emit POSE (the lab's localisation) every tick
    arrival_jitter: {max_ms: 8, fraction: 0.3}   # optional (default none: frames reach the host
                                      #   at their tick's end); a fraction of the gateway -> host
                                      #   frames arrives U(0, max_ms] ms late (sim_robot.arrival)
    defaults:                         # for every robot; a robot's own sections override
      params:                         #   key by key (sim_robot.physics.RobotParams)
        r: 0.033
        L: 0.07
        motor: {v_supply: 6.0, k_e: 0.5614, k_t: 0.5614, r_a: 22.456, b_viscous: 1.0e-4,
                tau_coulomb: 2.0e-3, tau_max: 0.15, omega_max: 10.47}
        motor_left: {b_viscous: 1.2e-4}   # optional, per wheel (motor_right too): that wheel's motor
                                      #   = motor with these keys over it (friction, k_e, k_t, r_a,
                                      #   v_supply; tau_max/omega_max are the robot's)
      sensors:                        # sim_robot.sensors
        imu: {accel_noise: 0.026, gyro_noise: 5.8e-4, accel_bias: [0, 0, 0], gyro_bias: [0, 0, 0],
              accel_bias_std: 0.05, gyro_bias_std: 0.002, gravity: 9.80665}
        encoders: {ticks_per_rev: 1440}
        pose: {noise_xy: 0.005, noise_heading: 0.01, enabled: true}
      link:                           # sim_robot.radio.LinkParams
        loss: 0.0                     #   attempt failure probability, good state
        burst: {fraction: 0.2, mean_ms: 50, loss: 1.0}   # Gilbert–Elliott bad state (or null)
        retries: 3                    #   ARC; CONFIG overrides          } gateway-wide: taken
        retry_delay: 1                #   ARD code, (n+1)*250 us         } from the first robot
        data_rate: 2mbps              #   1mbps | 2mbps | 250kbps        } (set them in defaults)
        processing_us: 100
      firmware: {failsafe_ms: 100, battery_v: 6.0}
      wiring: {swap_motors: false, reverse_motor_left: true, ...}   # sim_robot.wiring: per-wheel
                                      #   motor gain and radius, swapped/reversed leads and
                                      #   encoders, IMU mounting rotation (default: as built)
    robots:
      - id: 1                         # the protocol address (COMMAND.robot), 0..31
        pose: [0.0, 0.0, 0.0]         # initial x (m), y (m), phi (rad) of the axle middle
        params: {...}                 # optional, same sections as `defaults`
    controller:                       # optional: host controller settings this scenario needs
      formation: {plans: [...]}       #   (a mapping, checked by the host, not here); `daftc demo`
                                      #   merges it over host/demo.yaml's controller section and
                                      #   flies the scenario's robots
    faults:
      - robot: 2                      # a robot id
        wheel: right                  # right | left
        kind: loce                    # loce | dead | stuck   (sim_robot.faults)
        loce: 0.4                     # ζ for loce (θ = 1 − ζ)
        at: 20.0                      # s, when it starts
        ramp: 0.0                     # s; 0 abrupt, > 0 incipient (linear)
        duty: 0.0                     # for stuck: the duty the motor holds
        end: null                     # s, optional end
    auth: {keys: generate}            # optional (issue 15): the robots are keyed (generate: fresh
                                      #   random keys per run; or a key file of `daftc keys`)
    rogue_transmitter:                # optional, needs auth: an attacker on the channel
      rate_hz: 50                     #   (sim_robot/security.py, sim_robot/rogue.py)
      kinds: [forged, replayed, reordered, bitflip]
      uplink_rate_hz: 20              #   forged robot UPLINKs toward the gateway/host (default 0)

Robot numbering: the paper's robots 1..4 are protocol addresses 1..4 (``id`` is the
address; nothing is renumbered), so "robot 2" in the paper, a scenario, a COMMAND and a
log line is the same robot.

Errors: a malformed file raises :class:`~sim_robot.errors.ScenarioError` naming the dotted
key (``robots[1].link.loss``) and its line.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import yaml

from protocol import DataRate
from sim_robot.arrival import ArrivalJitter, JitteredGateway, arrival_rng
from sim_robot.errors import ParameterError, ScenarioError
from sim_robot.faults import FAULT_KINDS, WHEELS, Fault, FaultSchedule
from sim_robot.physics import MotorParams, RobotParams, RobotState
from sim_robot.radio import BurstParams, LinkParams
from sim_robot.robot import FirmwareParams
from sim_robot.sensors import EncoderParams, ImuParams, PoseParams, SensorParams
from sim_robot.wiring import WiringParams
from sim_robot.world import RobotSpec

SCENARIO_DIR = Path(__file__).with_name("scenarios")
DATA_RATE_NAMES: dict[str, int] = {
    "1mbps": int(DataRate.RATE_1MBPS),
    "2mbps": int(DataRate.RATE_2MBPS),
    "250kbps": int(DataRate.RATE_250KBPS),
}
T = TypeVar("T")


@dataclass(frozen=True)
class Scenario:
    """A parsed scenario file."""

    name: str
    description: str
    seed: int
    duration: float | None  # s
    tick_us: int
    send_pose: bool
    robots: tuple[RobotSpec, ...]
    faults: FaultSchedule
    source: str = "<string>"
    arrival_jitter: ArrivalJitter | None = None  # None: every frame reaches the host at its tick's end
    controller: dict[str, Any] | None = None  # host settings merged over the demo's controller section
    auth: Any = None   # sim_robot.security.AuthSpec: the robots are keyed (issue 15); None: legacy
    rogue: Any = None  # sim_robot.security.RogueSpec: a rogue transmitter on the channel

    def gateway(self, policy: str = "explicit", seed: int | None = None) -> Any:
        """A fresh :class:`~sim_robot.gateway.Gateway` running this scenario.

        With ``arrival_jitter`` it comes wrapped in a :class:`~sim_robot.arrival.JitteredGateway`
        (same interface); without, it is the plain gateway.
        """
        from sim_robot.gateway import Gateway

        run_seed = self.seed if seed is None else seed
        keys = None
        if self.auth is not None:
            from sim_robot.security import load_keys

            base = Path(self.source).parent if self.source != "<string>" else None
            keys = load_keys(self.auth, [r.address for r in self.robots], base)
        gw = Gateway(
            self.robots,
            self.faults,
            run_seed,
            tick_us=self.tick_us,
            policy=policy,  # type: ignore[arg-type]
            send_pose=self.send_pose,
            keys=keys,
            rogue=self.rogue,
        )
        if self.arrival_jitter is None:
            return gw
        return JitteredGateway(gw, self.arrival_jitter, arrival_rng(run_seed))


class _Node:
    """A YAML node with its dotted key path, for errors that name the key and the line."""

    def __init__(self, node: yaml.Node, path: str, source: str, loader: yaml.SafeLoader) -> None:
        self.node = node
        self.path = path
        self.source = source
        self._loader = loader

    @property
    def line(self) -> int:
        return self.node.start_mark.line + 1

    def fail(self, detail: str) -> ScenarioError:
        return ScenarioError(self.source, self.path or "(top level)", self.line, detail)

    def _child(self, node: yaml.Node, key: str) -> _Node:
        path = f"{self.path}{key}" if key.startswith("[") else f"{self.path}.{key}" if self.path else key
        return _Node(node, path, self.source, self._loader)

    def mapping(self, allowed: tuple[str, ...]) -> dict[str, _Node]:
        if not isinstance(self.node, yaml.MappingNode):
            raise self.fail("must be a mapping")
        out: dict[str, _Node] = {}
        for key_node, value_node in self.node.value:
            key = self._loader.construct_object(key_node, deep=True)
            child = self._child(value_node, str(key))
            if not isinstance(key, str) or key not in allowed:
                raise ScenarioError(
                    self.source,
                    child.path,
                    key_node.start_mark.line + 1,
                    f"unknown key; expected one of {', '.join(allowed)}",
                )
            if key in out:
                raise ScenarioError(self.source, child.path, key_node.start_mark.line + 1, "duplicate key")
            out[key] = child
        return out

    def sequence(self) -> list[_Node]:
        if not isinstance(self.node, yaml.SequenceNode):
            raise self.fail("must be a list")
        return [self._child(n, f"[{i}]") for i, n in enumerate(self.node.value)]

    def value(self) -> Any:
        return self._loader.construct_object(self.node, deep=True)

    def is_null(self) -> bool:
        return isinstance(self.node, yaml.ScalarNode) and self.value() is None

    def number(self, lo: float | None = None, hi: float | None = None) -> float:
        v = self.value()
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.fail(f"must be a number, got {v!r}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise self.fail(f"must lie in [{lo}, {hi}], got {v!r}")
        return float(v)

    def integer(self, lo: int | None = None, hi: int | None = None) -> int:
        v = self.value()
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.fail(f"must be an integer, got {v!r}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise self.fail(f"must lie in [{lo}, {hi}], got {v!r}")
        return v

    def boolean(self) -> bool:
        v = self.value()
        if not isinstance(v, bool):
            raise self.fail(f"must be true or false, got {v!r}")
        return v

    def string(self, choices: tuple[str, ...] | None = None) -> str:
        v = self.value()
        if not isinstance(v, str):
            raise self.fail(f"must be a string, got {v!r}")
        if choices is not None and v not in choices:
            raise self.fail(f"must be one of {', '.join(choices)}, got {v!r}")
        return v

    def numbers(self, count: int) -> tuple[float, ...]:
        items = self.sequence()
        if len(items) != count:
            raise self.fail(f"needs exactly {count} numbers, got {len(items)}")
        return tuple(item.number() for item in items)


# -- sections ---------------------------------------------------------------------------------------
_SECTIONS = ("params", "sensors", "link", "firmware", "wiring")


def _merge(base: dict[str, _Node] | None, override: dict[str, _Node] | None) -> dict[str, _Node]:
    out = dict(base or {})
    out.update(override or {})
    return out


def _fields_of(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


def _build(cls: Callable[..., T], where: _Node | None, kwargs: dict[str, Any], source: str) -> T:
    try:
        return cls(**kwargs)
    except ParameterError as exc:
        if where is None:
            raise ScenarioError(source, "(defaults)", 0, str(exc)) from exc
        raise where.fail(str(exc)) from exc


def _scalars(entries: dict[str, _Node], cls: type, skip: tuple[str, ...] = ()) -> dict[str, Any]:
    """Numbers, integers and booleans of a parameter dataclass, typed by its defaults."""
    defaults = cls()
    out: dict[str, Any] = {}
    for key, node in entries.items():
        if key in skip:
            continue
        default = getattr(defaults, key)
        if isinstance(default, bool):
            out[key] = node.boolean()
        elif isinstance(default, int):
            out[key] = node.integer()
        elif isinstance(default, tuple):
            out[key] = node.numbers(len(default))
        else:
            out[key] = node.number()
    return out


_MOTORS = ("motor", "motor_right", "motor_left")


def _params(sec: list[_Node], source: str) -> RobotParams:
    entries: dict[str, _Node] = {}
    motor_entries: dict[str, dict[str, _Node]] = {k: {} for k in _MOTORS}
    for node in sec:
        m = node.mapping(_fields_of(RobotParams))
        for key in _MOTORS:
            if key in m:
                motor_entries[key] = _merge(motor_entries[key], m.pop(key).mapping(_fields_of(MotorParams)))
        entries = _merge(entries, m)
    where = sec[-1] if sec else None
    motor = _build(MotorParams, where, _scalars(motor_entries["motor"], MotorParams), source)
    # a wheel's own motor: the robot's motor with that wheel's keys over it (None: no keys)
    wheels = {key: _build(MotorParams, where, _scalars({**motor_entries["motor"], **motor_entries[key]},
                                                       MotorParams), source)
              if motor_entries[key] else None for key in _MOTORS[1:]}
    return _build(
        RobotParams, where, {**_scalars(entries, RobotParams, skip=_MOTORS), "motor": motor, **wheels}, source
    )


def _sensors(sec: list[_Node], source: str) -> SensorParams:
    parts: dict[str, dict[str, _Node]] = {"imu": {}, "encoders": {}, "pose": {}}
    for node in sec:
        for key, child in node.mapping(("imu", "encoders", "pose")).items():
            cls = {"imu": ImuParams, "encoders": EncoderParams, "pose": PoseParams}[key]
            parts[key] = _merge(parts[key], child.mapping(_fields_of(cls)))
    where = sec[-1] if sec else None
    return SensorParams(
        imu=_build(ImuParams, where, _scalars(parts["imu"], ImuParams), source),
        encoders=_build(EncoderParams, where, _scalars(parts["encoders"], EncoderParams), source),
        pose=_build(PoseParams, where, _scalars(parts["pose"], PoseParams), source),
    )


def _link(sec: list[_Node], source: str) -> LinkParams:
    entries: dict[str, _Node] = {}
    for node in sec:
        entries = _merge(entries, node.mapping(_fields_of(LinkParams)))
    kwargs: dict[str, Any] = {}
    for key, node in entries.items():
        if key == "burst":
            if node.is_null():
                kwargs["burst"] = None
            else:
                b = node.mapping(("fraction", "mean_ms", "loss"))
                for need in ("fraction", "mean_ms"):
                    if need not in b:
                        raise node.fail(f"needs '{need}'")
                kwargs["burst"] = _build(BurstParams, node, {k: v.number() for k, v in b.items()}, source)
        elif key == "data_rate":
            v = node.value()
            if isinstance(v, str):
                kwargs["data_rate"] = DATA_RATE_NAMES.get(v.lower(), -1)
                if kwargs["data_rate"] < 0:
                    raise node.fail(f"must be one of {', '.join(DATA_RATE_NAMES)}, got {v!r}")
            else:
                kwargs["data_rate"] = node.integer(0, 2)
        elif key == "loss":
            kwargs["loss"] = node.number(0.0, 1.0)
        else:
            kwargs[key] = node.integer()
    return _build(LinkParams, sec[-1] if sec else None, kwargs, source)


def _firmware(sec: list[_Node], source: str) -> FirmwareParams:
    entries: dict[str, _Node] = {}
    for node in sec:
        entries = _merge(entries, node.mapping(_fields_of(FirmwareParams)))
    return _build(FirmwareParams, sec[-1] if sec else None, _scalars(entries, FirmwareParams), source)


def _wiring(sec: list[_Node], source: str) -> WiringParams:
    entries: dict[str, _Node] = {}
    for node in sec:
        entries = _merge(entries, node.mapping(_fields_of(WiringParams)))
    return _build(WiringParams, sec[-1] if sec else None, _scalars(entries, WiringParams), source)


def _fault(node: _Node, ids: set[int]) -> Fault:
    m = node.mapping(("robot", "wheel", "kind", "loce", "at", "ramp", "duty", "end"))
    for need in ("robot", "wheel"):
        if need not in m:
            raise node.fail(f"needs '{need}'")
    robot = m["robot"].integer()
    if robot not in ids:
        raise m["robot"].fail(f"no robot with id {robot} (robots: {sorted(ids)})")
    kind = m["kind"].string(FAULT_KINDS) if "kind" in m else "loce"
    if kind == "loce" and "loce" not in m:
        raise node.fail("a loce fault needs 'loce' (the LOCE factor in [0, 1])")
    if kind == "stuck" and "duty" not in m:
        raise node.fail("a stuck fault needs 'duty' (in [-1, 1])")
    kwargs: dict[str, Any] = {"robot": robot, "wheel": m["wheel"].string(WHEELS), "kind": kind}
    if "loce" in m:
        kwargs["loce"] = m["loce"].number(0.0, 1.0)
    if "at" in m:
        kwargs["start"] = m["at"].number(0.0)
    if "ramp" in m:
        kwargs["ramp"] = m["ramp"].number(0.0)
    if "duty" in m:
        kwargs["duty"] = m["duty"].number(-1.0, 1.0)
    if "end" in m and not m["end"].is_null():
        kwargs["end"] = m["end"].number(0.0)
    try:
        return Fault(**kwargs)
    except ParameterError as exc:
        raise node.fail(str(exc)) from exc


def _arrival_jitter(node: _Node, source: str) -> ArrivalJitter | None:
    if node.is_null():
        return None
    m = node.mapping(("max_ms", "fraction"))
    if "max_ms" not in m:
        raise node.fail("needs 'max_ms' (the largest extra delay of a frame, ms)")
    kwargs: dict[str, Any] = {"max_ms": m["max_ms"].number()}
    if "fraction" in m:
        kwargs["fraction"] = m["fraction"].number(0.0, 1.0)
    return _build(ArrivalJitter, node, kwargs, source)


_TOP = ("name", "description", "seed", "duration", "tick_ms", "pose", "arrival_jitter", "defaults", "robots",
        "faults", "controller", "auth", "rogue_transmitter")


def _auth(node: _Node, source: str) -> Any:
    from sim_robot.security import AuthSpec

    m = node.mapping(("keys",))
    if "keys" not in m:
        raise node.fail("needs 'keys' (generate, or a key file of daftc keys)")
    return _build(AuthSpec, node, {"keys": m["keys"].string()}, source)


def _rogue(node: _Node, ids: set[int], source: str) -> Any:
    from sim_robot.rogue import KINDS
    from sim_robot.security import RogueSpec

    m = node.mapping(("rate_hz", "kinds", "robots", "start_s", "seed", "uplink_rate_hz"))
    kwargs: dict[str, Any] = {}
    if "rate_hz" in m:
        kwargs["rate_hz"] = m["rate_hz"].number(0.0, 10_000.0)
    if "kinds" in m:
        kinds = tuple(k.string(KINDS) for k in m["kinds"].sequence())
        if not kinds:
            raise m["kinds"].fail(f"needs at least one of {list(KINDS)}")
        kwargs["kinds"] = kinds
    if "robots" in m:
        robots = []
        for k in m["robots"].sequence():
            r = k.integer(0, 31)
            if r not in ids:
                raise k.fail(f"robot {r} is not in the scenario's robots")
            robots.append(r)
        kwargs["robots"] = tuple(robots)
    if "start_s" in m:
        kwargs["start_s"] = m["start_s"].number(0.0)
    if "seed" in m:
        kwargs["seed"] = m["seed"].integer(0)
    if "uplink_rate_hz" in m:
        kwargs["uplink_rate_hz"] = m["uplink_rate_hz"].number(0.0, 10_000.0)
    return _build(RogueSpec, node, kwargs, source)
_ROBOT = ("id", "pose", *_SECTIONS)


def parse_scenario(text: str, source: str = "<string>", default_name: str = "scenario") -> Scenario:
    """Parse a scenario from YAML text; raises ScenarioError naming the key and line."""
    loader = yaml.SafeLoader(text)
    try:
        root = loader.get_single_node()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark is not None else 0
        raise ScenarioError(source, "(syntax)", line, f"not valid YAML: {exc.problem or exc}") from exc
    except yaml.YAMLError as exc:
        raise ScenarioError(source, "(syntax)", 0, f"not valid YAML: {exc}") from exc
    finally:
        loader.dispose()
    if root is None:
        raise ScenarioError(source, "(top level)", 1, "the file is empty")
    top = _Node(root, "", source, loader).mapping(_TOP)
    name = top["name"].string() if "name" in top else default_name
    description = top["description"].string() if "description" in top else ""
    seed = top["seed"].integer(0) if "seed" in top else 0
    duration = None
    if "duration" in top and not top["duration"].is_null():
        duration = top["duration"].number(0.0)
    tick_us = round(top["tick_ms"].number(1.0, 60.0) * 1000) if "tick_ms" in top else 10000
    send_pose = top["pose"].boolean() if "pose" in top else True
    jitter = _arrival_jitter(top["arrival_jitter"], source) if "arrival_jitter" in top else None
    defaults = top["defaults"].mapping(_SECTIONS) if "defaults" in top else {}
    if "robots" not in top:
        raise ScenarioError(source, "robots", 1, "a scenario needs a list of robots")
    robot_nodes = top["robots"].sequence()
    if not robot_nodes:
        raise top["robots"].fail("needs at least one robot")
    specs: list[RobotSpec] = []
    seen: dict[int, _Node] = {}
    for rn in robot_nodes:
        r = rn.mapping(_ROBOT)
        if "id" not in r:
            raise rn.fail("needs 'id' (the robot's protocol address, 0..31)")
        rid = r["id"].integer(0, 31)
        if rid in seen:
            raise r["id"].fail(f"robot id {rid} already used on line {seen[rid].line}")
        seen[rid] = r["id"]
        pose = r["pose"].numbers(3) if "pose" in r else (0.0, 0.0, 0.0)

        def sections(key: str, r: dict[str, _Node] = r) -> list[_Node]:
            return [n for n in (defaults.get(key), r.get(key)) if n is not None]

        specs.append(
            RobotSpec(
                address=rid,
                initial=RobotState(pose[0], pose[1], pose[2], 0.0, 0.0),
                params=_params(sections("params"), source),
                sensors=_sensors(sections("sensors"), source),
                link=_link(sections("link"), source),
                firmware=_firmware(sections("firmware"), source),
                wiring=_wiring(sections("wiring"), source),
            )
        )
    faults = tuple(_fault(fn, set(seen)) for fn in top["faults"].sequence()) if "faults" in top else ()
    controller = None
    if "controller" in top:
        value = top["controller"].value()
        if not isinstance(value, dict):
            raise top["controller"].fail("must be a mapping (host controller settings)")
        controller = value
    auth = _auth(top["auth"], source) if "auth" in top else None
    rogue = _rogue(top["rogue_transmitter"], set(seen), source) if "rogue_transmitter" in top else None
    if rogue is not None and auth is None:
        raise top["rogue_transmitter"].fail(
            "a rogue transmitter needs keyed robots: add 'auth: {keys: generate}' "
            "(unkeyed robots obey anyone on the channel)")
    return Scenario(
        name=name,
        description=description,
        seed=seed,
        duration=duration,
        tick_us=tick_us,
        send_pose=send_pose,
        robots=tuple(specs),
        faults=FaultSchedule(faults),
        source=source,
        arrival_jitter=jitter,
        controller=controller,
        auth=auth,
        rogue=rogue,
    )


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped in sim_robot/scenarios/."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a scenario file, or a shipped scenario by name (e.g. ``partial_fault``)."""
    path = Path(name_or_path)
    if not path.is_file():
        candidate = SCENARIO_DIR / f"{name_or_path}.yaml"
        if not candidate.is_file():
            shipped = builtin_scenarios()
            close = difflib.get_close_matches(path.stem, shipped, n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise ScenarioError(
                str(name_or_path),
                "(file)",
                0,
                f"no such file, and not a shipped scenario; {hint}shipped: {', '.join(shipped)}",
            )
        path = candidate
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(str(path), "(file)", 0, f"cannot read: {exc}") from exc
    return parse_scenario(text, str(path), default_name=path.stem)
