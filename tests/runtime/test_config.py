"""The lab configuration: the shipped files are valid, configs/lab4.yaml states the defaults that
the dataclasses define, and every bad input gets one error naming file:line:key, never a traceback."""

from __future__ import annotations

import dataclasses
import re
import typing
from pathlib import Path
from typing import Any

import pytest

from host.cli import main
from host.config import LabConfig, LabConfigError, load_lab_config, parse_lab_config
from host.config_yaml import read_yaml
from host.estimation.config_dict import ConfigBase

ROOT = Path(__file__).resolve().parents[2]
LAB4 = ROOT / "configs" / "lab4.yaml"
DEMO = ROOT / "host" / "demo.yaml"
NOT_DEFAULT = re.compile(r"\[not the default: (.*?)\](?=\s|$)")


def test_the_shipped_lab_file_is_valid_and_matches_the_paper() -> None:
    cfg = load_lab_config(LAB4)
    assert cfg.robots == (1, 2, 3, 4)
    assert cfg.gateway.port == "/dev/ttyUSB0"
    assert cfg.loop.period_s == 0.01
    assert cfg.controller.estimator.severity.severe_threshold == 0.65
    assert cfg.controller.graph.edges == ()  # the default ring 1-2-3-4-1
    assert len(cfg.controller.formation.plans) == 4
    assert cfg.radio_settings().tick_us == 10_000


def test_the_demo_file_is_valid_and_runs_on_the_emulator() -> None:
    cfg = load_lab_config(DEMO)
    assert cfg.robots == (1, 2, 3, 4)
    assert cfg.gateway.port.startswith("sim://")
    assert cfg.controller.trajectory.kind == "line"


# --- configs/lab4.yaml states the dataclass defaults ------------------------------------------------

def _plain(value: Any) -> Any:
    """Tuples as lists, as YAML writes them."""
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


def _default(f: dataclasses.Field[Any]) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def _leaves(cls: type, data: dict[str, Any], prefix: str = "") -> list[tuple[str, dataclasses.Field[Any]]]:
    """Every (dotted key, field) that the mapping ``data`` states a value for, under dataclass ``cls``;
    a nested config dataclass is walked into, anything else (numbers, lists ...) is a leaf."""
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    out = []
    for key, value in data.items():
        assert key in fields, f"lab4.yaml: {prefix}{key} names no field of {cls.__name__}"
        hint = hints[key]
        if isinstance(hint, type) and issubclass(hint, ConfigBase):
            out += _leaves(hint, value or {}, f"{prefix}{key}.")
        else:
            out.append((f"{prefix}{key}", fields[key]))
    return out


def _value(cfg: Any, key: str) -> Any:
    for part in key.split("."):
        cfg = getattr(cfg, part)
    return cfg


def test_lab4_states_exactly_the_dataclass_defaults_unless_marked() -> None:
    """Each value lab4.yaml states is the default, or carries ``[not the default: X]`` with X the
    real default and a value that really differs, or ``[required]`` on a field without a default.
    Every failure is listed at once; the counts keep the test from passing on a walk that saw nothing."""
    import yaml

    text = LAB4.read_text(encoding="utf-8")
    rows = text.splitlines()
    data, lines = read_yaml(text, str(LAB4))
    cfg = load_lab_config(LAB4)
    leaves = _leaves(LabConfig, data)
    wrong: list[str] = []
    defaults = choices = required = 0
    for key, f in leaves:
        line = lines[key]
        comment = rows[line - 1].partition(" #")[2]
        stated, default = _value(cfg, key), _default(f)
        where = f"lab4.yaml:{line}: {key}"
        if "[required]" in comment:
            required += 1
            if default is not dataclasses.MISSING:
                wrong.append(f"{where}: marked [required] but the dataclass defaults it to {default!r}")
        elif m := NOT_DEFAULT.search(comment):
            choices += 1
            if default is dataclasses.MISSING:
                wrong.append(f"{where}: marked with a default, but the field is required")
            elif yaml.safe_load(m.group(1)) != _plain(default):
                wrong.append(f"{where}: says the default is {m.group(1)}, the dataclass has {default!r}")
            elif stated == default:
                wrong.append(f"{where}: marked [not the default] but states the default {default!r}")
        else:
            defaults += 1
            if default is dataclasses.MISSING:
                wrong.append(f"{where}: a required key, not marked [required]")
            elif stated != default:
                wrong.append(f"{where}: states {stated!r} as the default, the dataclass has {default!r} "
                             "(fix one side, or mark it [not the default: ...])")
    assert not wrong, "\n".join(wrong)
    # every marker in the file sits on a key's line and was checked above
    values = [row for row in rows if not row.lstrip().startswith("#")]  # not the header's prose
    markers = sum(len(NOT_DEFAULT.findall(row)) + row.count("[required]") for row in values)
    assert markers == choices + required
    # the walk saw every section and a realistic number of values
    assert {k.split(".")[0] for k, _ in leaves} == {f.name for f in dataclasses.fields(LabConfig)}
    assert defaults >= 30 and required == 1 and choices >= 1, (defaults, choices, required)


def test_the_defaults_check_catches_a_disagreement(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The check above, planted with each kind of lie, fails."""
    text = LAB4.read_text(encoding="utf-8")
    lies = [
        text.replace("retries: 2 ", "retries: 4 ", 1),  # a changed value still presented as the default
        text.replace("[not the default: circle]", "[not the default: line]", 1),  # a wrong stated default
        text.replace("# 2476 MHz", "# [not the default: 76] 2476 MHz", 1),  # a default marked as a choice
        text.replace("# [required] team", "# team", 1),  # required but unmarked
    ]
    for lie in lies:
        assert lie != text
        fake = tmp_path / "lab4.yaml"
        fake.write_text(lie, encoding="utf-8")
        monkeypatch.setitem(globals(), "LAB4", fake)
        with pytest.raises(AssertionError):
            test_lab4_states_exactly_the_dataclass_defaults_unless_marked()


def test_the_radio_defaults_are_the_ones_the_robot_firmware_is_built_with() -> None:
    """A robot has no serial link: its channel, data rate and address are fixed when it is built
    (firmware/src/logic/fw_config.h), so the host's defaults must be those values."""
    from host.config import DATA_RATES, GatewayConfig, LoopConfig, RadioConfig

    # fw_config.h takes the shared ones from protocol/definition.yaml, generated into
    # daftc_protocol.h as DAFTC_DEFAULT_<name>
    text = (ROOT / "firmware" / "src" / "logic" / "fw_config.h").read_text()
    text += (ROOT / "protocol" / "cpp" / "daftc_protocol.h").read_text().replace("DAFTC_DEFAULT_", "DAFTC_")
    fw = {m[1]: int(m[2], 0) for m in re.finditer(r"#define (DAFTC_\w+) (0x[0-9a-fA-F]+|\d+)", text)}
    radio, gateway, loop = RadioConfig(), GatewayConfig(), LoopConfig()
    assert radio.channel == fw["DAFTC_RF_CHANNEL"]
    assert DATA_RATES[radio.data_rate] == fw["DAFTC_RF_DATA_RATE"]
    assert radio.address_base.encode() == bytes(fw[f"DAFTC_ADDRESS_BASE{i}"] for i in range(4))
    assert gateway.baudrate == fw["DAFTC_SERIAL_BAUD"]
    assert round(loop.period_s * 1e6) == fw["DAFTC_TICK_US"]
    assert (radio.retries, radio.retry_delay) == (fw["DAFTC_RF_RETRIES"], fw["DAFTC_RF_RETRY_DELAY"])


# --- every bad input: file:line:key -----------------------------------------------------------------

BAD = [
    # (text, line, key, words in the message)
    ("", 1, "(file)", "holds no settings"),
    ("# only a comment\n\n", 1, "(file)", "at least `robots`"),
    ("gateway:\n  baudrate: 1000000\n", 1, "robots", "required"),
    ("robots: [1, 2]\nloop:\n  period_s: 5\n", 3, "loop.period_s", "must lie in"),
    ("robots: [1]\nloop:\n  period_s: -0.01\n", 3, "loop.period_s", "must lie in"),
    ("robots: [1]\nloop:\n  periods: 0.01\n", 3, "loop.periods", "did you mean period_s"),
    ("robots: [1]\nloop: [1, 2]\n", 2, "loop", "expected a mapping"),
    ("robots: [1]\nloop:\n\tperiod_s: 0.01\n", 3, "(file)", "YAML indents with spaces"),
    ("robots: [1]\nloop:\n  period_s: 0.01\nloop:\n  duration_s: 5\n", 4, "loop", "duplicate key"),
    ("robots: [1]\nloop:\n  period_s: 0.01\n  period_s: 0.02\n", 4, "loop.period_s", "already set at line 3"),
    ("robots: [1]\nrobots: [2]\n", 2, "robots", "duplicate key"),
    ("robots: [1]\nloop:\n  duration_s: .inf\n", 3, "loop.duration_s", "finite"),
    ("robots: [1]\nloop:\n  duration_s: -.inf\n", 3, "loop.duration_s", "finite"),
    ("robots: [1]\nloop:\n  duration_s: .nan\n", 3, "loop.duration_s", "not a number"),
    ("robots: [1]\nloop:\n  duration_s: 0.001\n", 3, "loop.duration_s", "at least one tick"),
    ("robots: [1]\nloop:\n  command_expiry_ms: 5\n", 3, "loop.command_expiry_ms", "two ticks"),
    ("robots: [1]\ngateway:\n  handshake_timeout_s: .inf\n", 3, "gateway.handshake_timeout_s", "finite"),
    ("robots: [1]\ngateway:\n  baudrate: 1e20\n", 3, "gateway.baudrate", "expected an integer"),
    ("robots: [1]\ngateway:\n  baudrate: 1.0e+20\n", 3, "gateway.baudrate", "expected an integer"),
    ("robots: [1]\ngateway:\n  baudrate: 100000000000000000000\n", 3, "gateway.baudrate", "absurdly large"),
    ("robots: [1]\ngateway:\n  baudrate: 20000000\n", 3, "gateway.baudrate", "300..12000000"),
    ("robots: [1]\ngateway:\n  baudrate: 1M\n", 3, "gateway.baudrate", "got the text '1M'"),
    ("robots: [1]\ngateway:\n  port: ''\n", 3, "gateway.port", "empty"),
    ("robots: [1]\ngateway:\n  port: 3\n", 3, "gateway.port", "write it in quotes"),
    ("robots: [1]\ngateway:\n  radio:\n    channel: 200\n", 4, "gateway.radio.channel", "0..125"),
    ("robots: [1]\ngateway:\n  radio:\n    address_base: dä\n", 4, "gateway.radio.address_base", "ASCII"),
    ("robots: [1]\ngateway:\n  radio:\n    addresses: {7: e7e7e7e7e7}\n", 4, "gateway.radio.addresses[0]",
     "robot 7 is not in the team"),
    ("robots: [1]\nodometry:\n  ticks_per_rev: 1440.5\n", 3, "odometry.ticks_per_rev", "expected an integer"),
    ("robots: [1]\nodometry:\n  use_pose: 1\n", 3, "odometry.use_pose", "true or false"),
    ("robots: [1]\nloop:\n  period_s: fast\n", 3, "loop.period_s", "expected a number"),
    ("robots: [1]\nloop:\n  period_s: true\n", 3, "loop.period_s", "expected a number"),
    ("robots: [1]\nloop:\n  period_s:\n", 3, "loop.period_s", "the value is empty"),
    ("robots: [1]\ncontroller:\n  smc:\n    K: 20\n    bogus: 2\n", 5, "controller.smc.bogus", "unknown key"),
    ("robots: [1]\ncontroller:\n  smc:\n    K: -1\n", 4, "controller.smc.K", "must be > 0"),
    ("robots: [1]\ncontroller:\n  estimator:\n    hypothesis:\n      detect_probability: 2\n", 5,
     "controller.estimator.hypothesis.detect_probability", "[0.5, 1)"),
    ("robots: [1]\ncontroller:\n  trajectory:\n    speed: .inf\n", 4, "controller.trajectory.speed",
     "finite"),
    ("robots: [1, 2]\ncontroller:\n  graph:\n    edges:\n      - [1, 2, 1.0]\n      - [2, 5, 1.0]\n", 6,
     "controller.graph.edges[1]", "robot 5 is not in the team"),
    ("robots: [1, 2, 3]\ncontroller:\n  graph:\n    edges: [[1, 2, 1.0]]\n", 4, "controller.graph.edges",
     "robots [3] are not connected"),
    ("robots: [1, 2]\ncontroller:\n  graph:\n    edges: [[1, 2, 1.0], [2, 1, 1.0]]\n", 4,
     "controller.graph.edges[1]", "repeats edges[0]"),
    ("robots: [1, 2]\ncontroller:\n  graph:\n    edges: [[1, 2]]\n", 4, "controller.graph.edges[0]",
     "list of 3 items"),
    ("robots: [1, 2, 3]\ncontroller:\n  formation:\n    plans: [[[0, 0]], [[0, 1], [0, -1]]]\n", 4,
     "controller.formation.plans", "the team has 3"),
    ("robots: [1, 1]\n", 1, "robots", "distinct"),
    ("robots: []\n", 1, "robots", "at least one robot"),
    ("robots: 4\n", 1, "robots", "expected a list"),
    ("robots: [1, 40]\n", 1, "robots[1]", "outside 0..31"),
    ("robots: [1]\nloop:\n  realtime:\n    priority: 120\n", 4, "loop.realtime.priority", "0..99"),
    ("robots: [1]\nloop:\n  realtime:\n    cpus: 0\n", 4, "loop.realtime.cpus", "expected a list"),
    ("robots: [1]\nloop:\n  realtime:\n    cpus: [99999999999999999999]\n", 4, "loop.realtime.cpus[0]",
     "absurdly large"),
    ("robots: [1]\nspeed: 3\n", 2, "speed", "unknown key"),
    ("robots: [1\n", 2, "(file)", "not valid YAML"),
    ("robots: [1]\nloop: {period_s: 0.01\n", 3, "(file)", "not valid YAML"),
    ("robots: [1]\n\x00\n", 2, "(file)", "not allowed"),
    ("- 1\n- 2\n", 1, "(file)", "mapping"),
    ("just words\n", 1, "(file)", "mapping"),
    ("a: &a [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a, *a]\n"
     "c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b, *b]\nd: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c, *c]\n"
     "e: [*d, *d, *d, *d, *d, *d, *d, *d, *d, *d]\n", 5, "e",
     "more than 100000 values"),
    ("robots: [1]\nloop: &r {realtime: *r}\n", 2, "loop", "recursive alias"),
    ("robots: " + "[" * 3000 + "]" * 3000 + "\n", 1, "(file)", "nested too deeply"),
]


@pytest.mark.parametrize(("text", "line", "key", "words"), BAD, ids=[f"{k}:{w}" for _, _, k, w in BAD])
def test_errors_name_the_file_the_line_and_the_key(text: str, line: int, key: str, words: str) -> None:
    with pytest.raises(LabConfigError) as info:
        parse_lab_config(text, "lab.yaml")
    err = info.value
    assert (err.line, err.key) == (line, key), str(err)
    where = f"lab.yaml:{line}" if line else "lab.yaml"
    assert str(err).startswith(f"{where}: {key}: ") and words in str(err), str(err)
    assert "\n" not in str(err)


def test_what_a_new_user_writes_that_is_fine() -> None:
    cfg = parse_lab_config(
        "robots: [3, 1]\n"
        "loop:\n"  # an empty section (every key commented out) means all defaults
        "  # period_s: 0.02\n"
        "odometry:\n  max_pose_age_s: 5e-2\n"  # YAML 1.2 / JSON exponents are numbers
        "gateway:\n  baudrate: 1_000_000\n  radio:\n    addresses: {3: e7e7e7e7e7}\n"
        "controller:\n  trajectory: {kind: line, length: .inf}\n"  # .inf where the default is infinite
        "  graph: {edges: [[1, 3, 0.5]]}\n",
        "lab.yaml",
    )
    assert cfg.loop == LabConfig(robots=(1,)).loop
    assert cfg.odometry.max_pose_age_s == 0.05
    assert cfg.gateway.baudrate == 1_000_000
    assert cfg.controller.trajectory.length == float("inf")
    assert cfg.radio_settings().robot_addresses == {3: bytes.fromhex("e7e7e7e7e7")}


def test_an_absent_port_is_the_usb_gateway_never_the_emulator() -> None:
    assert parse_lab_config("robots: [1]\n").gateway.port == "/dev/ttyUSB0"


def test_file_problems_are_errors_with_the_file_and_line(tmp_path: Path) -> None:
    latin = tmp_path / "latin1.yaml"
    latin.write_bytes("robots: [1]\n# caf\xe9 au lait\n".encode("latin-1"))
    with pytest.raises(LabConfigError, match=r"latin1\.yaml:2: \(file\): not UTF-8 text: byte 0xe9 at col"):
        load_lab_config(latin)
    with pytest.raises(LabConfigError, match=r"missing\.yaml: \(file\): no such file"):
        load_lab_config(tmp_path / "missing.yaml")
    with pytest.raises(LabConfigError, match=r": \(file\): is a directory"):
        load_lab_config(tmp_path)
    ok = tmp_path / "bom.yaml"
    ok.write_bytes(b"\xef\xbb\xbfrobots: [2]\n")  # a UTF-8 byte-order mark, as some editors write
    assert load_lab_config(ok).robots == (2,)


def test_config_check_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "check", str(LAB4)]) == 0
    assert "OK" in capsys.readouterr().out
    bad = tmp_path / "bad.yaml"
    bad.write_text("robots: [1]\nloop:\n  command_expiry_ms: 0\n")
    assert main(["config", "check", str(bad)]) == 2
    assert f"{bad}:3: loop.command_expiry_ms: must lie in 1..1000" in capsys.readouterr().err
    assert main(["config", "check", str(tmp_path / "missing.yaml")]) == 2
    assert "no such file" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["check", "run"])
def test_an_empty_file_fails_check_and_run_before_anything_starts(
    command: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    out = tmp_path / "out"
    argv = (["config", "check", str(empty)] if command == "check"
            else ["run", "--config", str(empty), "--port", "sim://fault_free", "--out", str(out)])
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert f"{empty}:1: (file): holds no settings" in captured.err
    assert "Traceback" not in captured.err and "robots" not in captured.out
    assert not out.exists()


def test_run_names_the_file_and_line_of_a_bad_graph_edge(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = tmp_path / "lab.yaml"
    cfg.write_text("robots: [1, 2]\ncontroller:\n  graph:\n    edges: [[1, 5, 1.0]]\n")
    assert main(["run", "--config", str(cfg), "--port", "sim://fault_free", "--duration", "0.1"]) == 2
    assert f"{cfg}:4: controller.graph.edges[0]: robot 5 is not in the team" in capsys.readouterr().err


@pytest.mark.parametrize("value", ["inf", "nan", "-1", "0", "soon"])
def test_a_duration_override_must_be_finite_seconds(value: str, capsys: pytest.CaptureFixture[str]) -> None:
    """--duration inf would run forever, like loop.duration_s: .inf; nan and <= 0 ran one tick."""
    with pytest.raises(SystemExit) as info:
        main(["run", "--config", str(DEMO), "--port", "sim://fault_free", f"--duration={value}"])
    assert info.value.code == 2
    assert "--duration" in capsys.readouterr().err
