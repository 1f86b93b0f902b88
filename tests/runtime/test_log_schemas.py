"""Every run-log channel carries a JSON Schema (for Foxglove's typed fields) that validates its messages."""

from __future__ import annotations

import json
import re
from pathlib import Path

import jsonschema
import pytest
from mcap.reader import make_reader

from host.cli import main
from host.runtime.log_schemas import GENERIC, SCHEMAS, schema_for
from host.runtime.runlog import RunLogWriter

ROOT = Path(__file__).resolve().parents[2]
WRITES = re.compile(r"""\.write\(\s*["'](/\w+)["']""")


@pytest.fixture(scope="module")
def demo_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("schemas") / "demo"
    # lossy_link: lost and late frames, so stale-measurement events too (a degraded run, exit 1)
    argv = ["demo", "--scenario", "lossy_link", "--duration", "1.5", "--no-plots", "--out", str(out)]
    assert main(argv) in (0, 1)
    return out / "log.mcap"


def _channels(path: Path) -> dict[str, tuple[str, dict[str, object], list[object]]]:
    """topic -> (schema name, schema, messages) as an MCAP reader (Foxglove's view) sees the file."""
    out: dict[str, tuple[str, dict[str, object], list[object]]] = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            assert schema is not None, f"{channel.topic} has no schema"
            assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
            entry = out.setdefault(channel.topic, (schema.name, json.loads(schema.data), []))
            # strict JSON, as Foxglove parses it: NaN and Infinity are not JSON
            entry[2].append(json.loads(message.data, parse_constant=_not_json(channel.topic)))
    return out


def _not_json(topic: str):
    def refuse(name: str) -> object:
        raise AssertionError(f"{topic}: {name} in a record (not JSON: Foxglove cannot decode it)")
    return refuse


def test_every_channel_has_its_own_schema_and_it_validates_every_message(demo_log: Path) -> None:
    channels = _channels(demo_log)
    expected = {"/config", "/tick", "/telemetry", "/pose", "/link_stats", "/measurement", "/estimate",
                "/command", "/team", "/event", "/summary", "/consistency"}
    assert expected <= set(channels), sorted(channels)
    for topic, (name, schema, messages) in channels.items():
        assert name != GENERIC["title"], f"{topic} is logged without a schema of its own"
        assert schema == SCHEMAS[topic]
        jsonschema.Draft202012Validator.check_schema(schema)
        validator = jsonschema.Draft202012Validator(schema)
        for msg in messages:
            errors = [e.message for e in validator.iter_errors(msg)]
            assert not errors, f"{topic}: {errors[:3]} in {json.dumps(msg)[:300]}"


def test_every_topic_the_code_writes_has_a_schema() -> None:
    written = set()
    for src in [*(ROOT / "host").rglob("*.py"), *(ROOT / "sim_robot").rglob("*.py")]:
        written.update(WRITES.findall(src.read_text(encoding="utf-8")))
    assert {"/estimate", "/tick", "/summary"} <= written  # the scan finds the writes
    missing = written - set(SCHEMAS)
    assert not missing, f"topics written without a JSON Schema in host/runtime/log_schemas.py: {missing}"


@pytest.mark.parametrize(
    ("topic", "record"),
    [
        ("/tick", {"k": "7", "link_up": True}),
        ("/tick", {"k": 7}),
        ("/pose", {"robot": 40, "x": 0.0, "y": 0.0, "phi": 0.0}),
        ("/estimate.isolated", "up"),
        ("/event", {"t": 1.0, "kind": "detected", "robot": 2, "text": "x", "extra": 1}),
        ("/summary", {"scenario": "x", "outcome": "finished", "completed": True, "robots": [], "team": {},
                      "loop": {}}),
    ],
)
def test_a_wrong_record_fails_its_schema(demo_log: Path, topic: str, record: object) -> None:
    if topic == "/estimate.isolated":
        est = next(m for m in _channels(demo_log)["/estimate"][2])
        topic, record = "/estimate", {**est, "isolated": record}  # type: ignore[dict-item]
    assert list(jsonschema.Draft202012Validator(SCHEMAS[topic]).iter_errors(record))


def test_the_nullable_fields_accept_their_values(demo_log: Path) -> None:
    est = _channels(demo_log)["/estimate"][2][0]
    assert isinstance(est, dict)
    faulty = {**est, "isolated": "right", "detected": True, "reference": [1.0, 0.25],
              "wheel_reference": [3.0, 2.9]}
    jsonschema.validate(faulty, SCHEMAS["/estimate"], cls=jsonschema.Draft202012Validator)
    event = {"t": 2.0, "kind": "link_lost", "robot": None, "text": "gateway silent"}
    jsonschema.validate(event, SCHEMAS["/event"])


def test_an_unknown_topic_is_still_logged_under_the_generic_schema(tmp_path: Path) -> None:
    with RunLogWriter(tmp_path / "x.mcap") as log:
        log.write("/tick", 0.0, {"k": 0, "link_up": True})
        log.write("/something_new", 0.0, {"a": 1})
        log.write("/tick", 0.01, {"k": 1, "link_up": True})
    channels = _channels(tmp_path / "x.mcap")
    assert channels["/something_new"][0] == "daftc.record" and channels["/tick"][0] == "daftc.tick"
    assert len(channels["/tick"][2]) == 2
    assert schema_for("/tick")[0] == "daftc.tick"


LAYOUT = ROOT / "foxglove" / "daftc-layout.json"
PATH = re.compile(r"^(/\w+)(?:\{(\w+)==(\d+)\})?((?:\.\w+(?:\[\d+\])?)*)$")


def _panel_ids(node: object) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert isinstance(node, dict) and set(node) >= {"first", "second", "direction"}, node
    return _panel_ids(node["first"]) + _panel_ids(node["second"])


def _check_path(path: str) -> None:
    """A Foxglove message path /topic{field==N}.field[i] names a topic and fields its schema has."""
    m = PATH.match(path)
    assert m, f"not a message path daftc's layout uses: {path}"
    topic, filt, _, fields = m.groups()
    props = SCHEMAS[topic]["properties"]
    assert isinstance(props, dict)
    if filt is not None:
        assert filt in props, f"{path}: {topic} has no field {filt}"
    for name in re.findall(r"\.(\w+)", fields):
        assert name in props, f"{path}: {topic} has no field {name}"


def test_the_foxglove_layout_names_only_fields_the_schemas_have() -> None:
    layout = json.loads(LAYOUT.read_text(encoding="utf-8"))
    panels = layout["configById"]
    assert sorted(_panel_ids(layout["layout"])) == sorted(panels)  # every panel placed, none missing
    paths = []
    for panel_id, cfg in panels.items():
        kind = panel_id.split("!")[0]
        assert kind in {"Plot", "StateTransitions", "Table", "RawMessages"}, panel_id
        if kind in ("Plot", "StateTransitions"):
            assert cfg["paths"], panel_id
            paths += [p["value"] for p in cfg["paths"]]
        else:
            paths.append(cfg["topicPath"])
    for path in paths:
        _check_path(path)
    assert any(p.startswith("/estimate{robot==2}.p_fault") for p in paths)


@pytest.mark.parametrize(
    "path", ["/estimate{robot==1}.p_faults", "/nosuch.x", "/team{robot==1}.formation_error"]
)
def test_the_layout_check_catches_a_wrong_path(path: str) -> None:
    with pytest.raises((AssertionError, KeyError)):
        _check_path(path)
