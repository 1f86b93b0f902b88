"""The JSON Schema of every run-log topic, registered on its MCAP channel.

Foxglove reads a channel's ``jsonschema`` to know each field's type, so its plots, tables and
state-transition panels work on a daftc log without set-up (``foxglove/daftc-layout.json`` is a
layout for them).  :data:`SCHEMAS` maps a topic to its schema; a topic without one is logged under
:data:`GENERIC` (any object), and tests/runtime/test_log_schemas.py fails for any topic the code
writes that has no schema here.

Units: seconds of mission time (``t``, ``*_s``), metres, radians; duties in -255..255; ``k`` is
the tick number (tick k runs at t = k * loop.period_s).  A robot id is an integer 0..31; where a
record is keyed by robot (``/measurement``'s ``m``, ``/consistency``'s ``robots``), the keys are
the ids as strings.
"""

from __future__ import annotations

import json
from typing import Any

_DRAFT = "https://json-schema.org/draft/2020-12/schema"

INT: dict[str, Any] = {"type": "integer"}
NUM: dict[str, Any] = {"type": "number"}  # floats; "no value" is null (JSON has no NaN)
BOOL: dict[str, Any] = {"type": "boolean"}
STR: dict[str, Any] = {"type": "string"}
ROBOT: dict[str, Any] = {"type": "integer", "minimum": 0, "maximum": 31, "description": "robot id"}
TICK: dict[str, Any] = {"type": "integer", "minimum": 0, "description": "tick number k (t = k * period)"}


def _nullable(schema: dict[str, Any]) -> dict[str, Any]:
    return {"anyOf": [schema, {"type": "null"}]}


def _array(items: dict[str, Any], n: int | None = None) -> dict[str, Any]:
    out: dict[str, Any] = {"type": "array", "items": items}
    if n is not None:
        out.update(minItems=n, maxItems=n)
    return out


def _object(title: str, description: str, properties: dict[str, Any], closed: bool = True,
            required: list[str] | None = None) -> dict[str, Any]:
    return {
        "$schema": _DRAFT,
        "title": title,
        "description": description,
        "type": "object",
        "properties": properties,
        "required": list(properties) if required is None else required,
        "additionalProperties": not closed,
    }


_MEASUREMENT_FIELDS = _array({})  # [x, y, phi, omega_r, omega_l, stamp, battery_v, duty|null, gyro_z, ...]

SCHEMAS: dict[str, dict[str, Any]] = {
    "/config": _object(
        "daftc.config", "The lab configuration: the YAML as given, the mission length, the parsed values "
        "(and the calibration the controller used, when there was one: host.calibrate.file's format).",
        {"yaml": STR, "duration_s": NUM, "lab": {"type": "object"}, "calibration": {"type": "object"}},
        required=["yaml", "duration_s", "lab"],
    ),
    "/tick": _object(
        "daftc.tick", "One per tick, after its commands were sent.", {"k": TICK, "link_up": BOOL}
    ),
    "/telemetry": _object(
        "daftc.telemetry", "A robot's TELEMETRY as received (raw sensor counts).",
        {"robot": ROBOT, "seq": INT, "timestamp_ms": INT, "last_command_seq": INT, "encoder_right": INT,
         "encoder_left": INT, "gyro_z": INT, "battery": INT, "status": INT},
    ),
    "/pose": _object(
        "daftc.pose", "A robot's pose from the lab's localisation (POSE), in metres and radians.",
        {"robot": ROBOT, "x": NUM, "y": NUM, "phi": NUM},
    ),
    "/link_stats": _object(
        "daftc.link_stats", "The gateway's per-robot radio counters and its serial error counters.",
        {"robot": ROBOT, "sent": INT, "acked": INT, "retries": INT, "lost": INT, "serial_crc_errors": INT,
         "serial_framing_errors": INT, "uptime_ms": INT},
    ),
    "/measurement": _object(
        "daftc.measurement",
        "What the estimators were given at tick k (after the input gate); m[robot] is null when "
        "withheld, else the Measurement's fields in order (or a list of them, oldest first).",
        {"k": TICK,
         "m": {"type": "object", "additionalProperties": _nullable(_MEASUREMENT_FIELDS)},
         "restart": _array(ROBOT),
         "hold": BOOL,
         "unreachable": _array(ROBOT),
         "rebase": {}},
        required=["k", "m", "restart"],
    ),
    "/estimate": _object(
        "daftc.estimate", "A robot's fault diagnosis and control status at tick k.",
        {"robot": ROBOT, "k": TICK, "measured": BOOL,
         "p": _array(NUM, 3),
         "p_fault": NUM, "detected": BOOL,
         "isolated": _nullable({"type": "string", "enum": ["left", "right"]}),
         "theta_hat": _array(NUM, 2), "zeta": NUM,
         "severity": STR,
         "pose": _array(NUM, 3),
         "eta_in": _array(NUM),
         "excluded": BOOL, "members": _array(ROBOT),
         "reference": _nullable(_array(NUM, 2)),
         "wheel_reference": _nullable(_array(NUM)),
         "zeta_team": NUM, "path_s": NUM},
    ),
    "/command": _object(
        "daftc.command", "The COMMAND sent to a robot (duties -255..255).",
        {"robot": ROBOT, "seq": INT, "duty_right": INT, "duty_left": INT, "flags": INT},
    ),
    "/team": _object(
        "daftc.team", "The team at tick k: its members and the formation error (m).",
        {"k": TICK, "members": _array(ROBOT), "formation_error": NUM},
    ),
    "/security": _object(
        "daftc.security",
        "Authentication counters once a second (authenticated missions only; never key material): "
        "the host's verdicts on the robots' uplinks and what each robot reported it refused.",
        {"k": TICK,
         "host": {"type": "object", "additionalProperties": INT},
         "robots": {"type": "object", "additionalProperties": {
             "type": "object", "additionalProperties": INT}}},
    ),
    "/event": _object(
        "daftc.event", "Something that happened: detected, isolated, excluded, link_lost, slow_tick, ...",
        {"t": NUM, "kind": STR, "robot": _nullable(ROBOT), "text": STR},
    ),
    "/consistency": _object(
        "daftc.consistency",
        "Per robot (keyed by id): each filter's NIS, innovations (null: not measured), its degrees of "
        "freedom and the measurement noise R's diagonal.",
        {"k": TICK,
         "robots": {"type": "object", "additionalProperties": {
             "type": "object",
             "properties": {"nis": _array(_nullable(NUM)), "innovation": _array(_array(_nullable(NUM))),
                            "dof": INT, "r": _array(NUM)},
             "required": ["nis", "innovation", "dof", "r"]}}},
    ),
    "/safety": _object(
        "daftc.safety", "The safety filter at tick k: which robots it modified or could not satisfy.",
        {"k": TICK, "modified": _array(ROBOT), "infeasible": _array(ROBOT), "constraints": INT,
         "min_distance_m": _nullable(NUM), "min_pair": _nullable(_array(ROBOT, 2)), "d_min_m": NUM},
        closed=False,
    ),
    "/ground_truth/faults": _object(
        "daftc.ground_truth.faults",
        "The faults the in-process emulator injects (its scenario's schedule), in mission time; "
        "written once at t = 0, only on the emulator (a real robot has no ground truth).",
        {"source": STR, "scenario": STR, "emulator_t_at_start_s": NUM,
         "faults": _array(_object(
             "daftc.ground_truth.fault", "One injected fault.",
             {"robot": ROBOT, "wheel": {"type": "string", "enum": ["right", "left"]}, "kind": STR,
              "zeta": _nullable(NUM), "onset_s": NUM, "at_s": NUM, "ramp_s": NUM,
              "end_s": _nullable(NUM), "duty": NUM}))},
    ),
    "/summary": _object(
        "daftc.summary", "summary.json: the outcome, per robot, the team's and the loop's figures.",
        {"scenario": STR, "outcome": {"type": "string", "enum": ["completed", "degraded", "aborted"]},
         "completed": BOOL, "duration_run_s": NUM,
         "robots": _array({"type": "object"}), "team": {"type": "object"}, "loop": {"type": "object"},
         "link": {"type": "object"}, "events": INT, "reasons": _array({"type": "object"})},
        closed=False, required=["scenario", "outcome", "completed", "robots", "team", "loop"],
    ),
}

#: the schema of a topic :data:`SCHEMAS` does not know
GENERIC: dict[str, Any] = {"$schema": _DRAFT, "title": "daftc.record", "type": "object"}


def schema_for(topic: str) -> tuple[str, bytes]:
    """(schema name, schema bytes) for ``topic``'s MCAP channel."""
    schema = SCHEMAS.get(topic, GENERIC)
    return str(schema["title"]), json.dumps(schema, sort_keys=True).encode()
