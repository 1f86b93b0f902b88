"""Build frozen config dataclasses from plain mappings (YAML-loaded dicts).

Every config dataclass of the controller derives from :class:`ConfigBase`; ``Cls.from_dict(d)``
checks each key and value against the dataclass itself and raises
:class:`host.errors.ConfigError` naming the full dotted key on any problem.  Every rule is derived
from the dataclass fields, so a field added to a config class is accepted, typed and defaulted with
no other change:

- a key that names no field is an error (with the closest field names as a hint);
- a field without a default (neither ``default`` nor ``default_factory``) is *required*;
- the value must fit the field's annotation: ``int`` takes integers only (never ``1.5``, ``1e3``
  or ``true``), ``float`` takes finite numbers (``.inf`` only where the field's own default is
  infinite, i.e. where infinity means "unbounded"; ``.nan`` never), ``bool`` takes true/false,
  ``str`` takes strings, ``tuple[...]`` takes lists (converted to tuples, item by item), a nested
  config dataclass takes a mapping (an empty section, ``loop:`` with every line commented out,
  means "all defaults");
- integers beyond ±(2**31 − 1) are refused: no setting means that, and such values only end as
  overflows in the OS or a C library;
- a check raised by a class's ``__post_init__`` with a section-relative key (``smc.K``) is
  re-raised with the full key (``controller.smc.K``).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing
from collections.abc import Mapping
from typing import Any, Self

from host.errors import ConfigError

#: the largest magnitude an integer setting may have
INT_LIMIT = 2**31 - 1


def describe(value: Any) -> str:
    """A short, user-facing description of a YAML value for error messages."""
    if value is None:
        return "nothing (the value is empty)"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, Mapping):
        return "a mapping"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)} items"
    if isinstance(value, str):
        return f"the text {value!r}"
    return repr(value)


def _float(value: Any, key: str, allow_inf: bool) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(key, f"expected a number, got {describe(value)}")
    try:
        x = float(value)
    except OverflowError:
        raise ConfigError(key, f"expected a number, got an integer too large for one: {value}") from None
    if math.isnan(x):
        raise ConfigError(key, "expected a number, got .nan (not a number)")
    if math.isinf(x) and not allow_inf:
        raise ConfigError(key, f"expected a finite number, got {value!r}")
    return x


def _int(value: Any, key: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, float):
            raise ConfigError(key, f"expected an integer (digits only), got the number {value!r}")
        raise ConfigError(key, f"expected an integer, got {describe(value)}")
    if abs(value) > INT_LIMIT:
        raise ConfigError(key, f"{value} is absurdly large (no setting exceeds {INT_LIMIT})")
    return value


def _is_union(hint: Any) -> bool:
    return typing.get_origin(hint) in (typing.Union, types.UnionType)


def _convert(value: Any, hint: Any, key: str, allow_inf: bool = False) -> Any:
    origin = typing.get_origin(hint)
    if isinstance(hint, type) and issubclass(hint, ConfigBase):
        if isinstance(value, hint):
            return value
        if value is None:  # an empty section: every key commented out
            value = {}
        if not isinstance(value, Mapping):
            raise ConfigError(key, f"expected a mapping (a section of key: value lines), "
                                   f"got {describe(value)}")
        return hint.from_dict(value, where=key)
    if hint is float:
        return _float(value, key, allow_inf)
    if hint is int:
        return _int(value, key)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(key, f"expected true or false, got {describe(value)}")
        return value
    if hint is str:
        if not isinstance(value, str):
            quote = " (write it in quotes)" if isinstance(value, (int, float, bool)) else ""
            raise ConfigError(key, f"expected a string, got {describe(value)}{quote}")
        return value
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(key, f"expected a list, got {describe(value)}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(key, f"expected a list of {len(args)} items, got {len(value)}")
        return tuple(_convert(v, a, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True)))
    if _is_union(hint):
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        errors: list[str] = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(value, a, key, allow_inf)
            except ConfigError as exc:
                errors.append(str(exc).partition(": ")[2])
        raise ConfigError(key, " or ".join(errors) if errors else f"got {describe(value)}")
    return value


def _has_default(f: dataclasses.Field[Any]) -> bool:
    return f.default is not dataclasses.MISSING or f.default_factory is not dataclasses.MISSING


def _allows_inf(f: dataclasses.Field[Any]) -> bool:
    """A float field takes ±inf only when its own default is infinite ("unbounded")."""
    return isinstance(f.default, float) and math.isinf(f.default)


def full_key(where: str, key: str) -> str:
    """``key`` as raised by a ``__post_init__`` (relative: ``smc.K``) made absolute under ``where``
    (``LabConfig.controller.smc``): the longest tail of ``where`` that starts ``key`` is shared."""
    outer = where.split(".")
    head = key.split(".")
    for n in range(min(len(outer), len(head)), 0, -1):
        if outer[-n:] == [h.partition("[")[0] for h in head[:n]]:
            return ".".join([*outer[:-n], key])
    return f"{where}.{key}"


class ConfigBase:
    """Mixin for frozen config dataclasses: ``from_dict`` with key-naming errors."""

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None = None, where: str | None = None) -> Self:
        nested = where is not None  # a section of a larger config: __post_init__ keys are made absolute
        where = where or cls.__name__
        data = {} if data is None else data
        if not isinstance(data, Mapping):
            raise ConfigError(where, f"expected a mapping, got {describe(data)}")
        hints = typing.get_type_hints(cls)
        fields = {f.name: f for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            if key not in fields:
                near = difflib.get_close_matches(str(key), fields, n=2)
                hint = f"did you mean {' or '.join(near)}? " if near else ""
                raise ConfigError(f"{where}.{key}", f"unknown key ({hint}known: {', '.join(sorted(fields))})")
            kwargs[key] = _convert(value, hints[key], f"{where}.{key}", _allows_inf(fields[key]))
        for name, f in fields.items():
            if name not in kwargs and not _has_default(f) and f.init:
                raise ConfigError(f"{where}.{name}", "missing: this key is required (it has no default)")
        try:
            return cls(**kwargs)
        except ConfigError as exc:
            if not nested:  # a top-level call: the key as __post_init__ names it (``noise.mode``)
                raise
            raise ConfigError(full_key(where, exc.key), str(exc).partition(": ")[2]) from exc
        except (TypeError, ValueError) as exc:
            raise ConfigError(where, str(exc)) from exc


def require(cond: bool, key: str, detail: str) -> None:
    """Raise ConfigError(key, detail) unless cond."""
    if not cond:
        raise ConfigError(key, detail)
