"""The definition loader refuses malformed definitions, naming the message and field."""

import copy
from typing import Any

import pytest
import yaml

from protocol.errors import DefinitionError
from protocol.schema import DEFINITION_PATH, load_definition, parse_definition, schema_hash_of

RAW: dict[str, Any] = yaml.safe_load(DEFINITION_PATH.read_text())


def _mutated(fn: Any) -> dict[str, Any]:
    raw = copy.deepcopy(RAW)
    fn(raw)
    return raw


def _msg(raw: dict[str, Any], name: str) -> dict[str, Any]:
    return next(m for m in raw["messages"] if m["name"] == name)


@pytest.mark.parametrize(
    ("mutate", "words"),
    [
        (lambda r: _msg(r, "COMMAND").update(id=0x11), "unique"),
        (lambda r: _msg(r, "COMMAND")["fields"][2].update(type="f32"), "COMMAND.duty_left: unknown type"),
        (lambda r: _msg(r, "COMMAND")["fields"][2].update(min=-40000), "COMMAND.duty_left"),
        (lambda r: _msg(r, "COMMAND")["fields"][4].update(flags="nope"), "unknown flag set"),
        (lambda r: _msg(r, "TELEMETRY")["fields"].append({"name": "extra", "type": "u16"}),
         "TELEMETRY: radio body 26 B exceeds radio.max_body 24"),
        (lambda r: _msg(r, "LINK_STATS")["fields"].append({"name": "pad", "type": "bytes40"}),
         "LINK_STATS: payload 70 B exceeds framing.max_payload 60"),
        (lambda r: _msg(r, "ESTOP").update(legs=["serial", "air"]), "legs"),
        (lambda r: _msg(r, "COMMAND")["fields"][0].update(name="addr"), "robot_field"),
        (lambda r: r["radio"].update(max_body=30), "max_body + auth_trailer"),
        (lambda r: _msg(r, "COMMAND")["fields"][1].update(typo=1), "unknown keys"),
    ],
)
def test_bad_definitions_are_refused_with_the_place_named(mutate: Any, words: str) -> None:
    with pytest.raises(DefinitionError) as info:
        parse_definition(_mutated(mutate))
    assert words in str(info.value)


def test_schema_hash_ignores_comments_but_not_content() -> None:
    assert load_definition().schema_hash == schema_hash_of(RAW)
    commented = yaml.safe_load("# a comment\n" + DEFINITION_PATH.read_text())
    assert schema_hash_of(commented) == schema_hash_of(RAW)
    changed = _mutated(lambda r: _msg(r, "COMMAND")["fields"][5].update(max=999))
    assert schema_hash_of(changed) != schema_hash_of(RAW)


def test_every_radio_message_fits_with_the_auth_trailer() -> None:
    d = load_definition()
    for m in d.messages:
        if "radio" in m.legs:
            assert m.radio_body_size + int(d.radio["auth_trailer"]) <= int(d.radio["max_payload"])
