"""Build frozen config dataclasses from plain mappings (YAML-loaded dicts).

Every config dataclass of the controller derives from :class:`ConfigBase`; ``Cls.from_dict(d)``
checks that each key names a field, converts lists to tuples, recurses into nested config
dataclasses and raises :class:`host.errors.ConfigError` naming the dotted key on any problem.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from collections.abc import Mapping
from typing import Any, Self

from host.errors import ConfigError


def _convert(value: Any, hint: Any, key: str) -> Any:
    origin = typing.get_origin(hint)
    if isinstance(hint, type) and issubclass(hint, ConfigBase):
        if isinstance(value, hint):
            return value
        if not isinstance(value, Mapping):
            raise ConfigError(key, f"expected a mapping, got {type(value).__name__}")
        return hint.from_dict(value, where=key)
    if hint is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(key, f"expected a number, got {value!r}")
        if math.isnan(float(value)):
            raise ConfigError(key, f"expected a number, got {value!r}")
        return float(value)
    if hint is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(key, f"expected an integer, got {value!r}")
        return value
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(key, f"expected true or false, got {value!r}")
        return value
    if hint is str:
        if not isinstance(value, str):
            raise ConfigError(key, f"expected a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(hint)
        if not isinstance(value, (list, tuple)):
            raise ConfigError(key, f"expected a list, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(v, args[0], f"{key}[{i}]") for i, v in enumerate(value))
        if len(args) != len(value):
            raise ConfigError(key, f"expected a list of {len(args)} items, got {len(value)}")
        return tuple(_convert(v, a, f"{key}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True)))
    if origin is typing.Union or str(origin) == "<class 'types.UnionType'>":
        args = typing.get_args(hint)
        if value is None and type(None) in args:
            return None
        for a in args:
            if a is type(None):
                continue
            try:
                return _convert(value, a, key)
            except ConfigError:
                continue
        raise ConfigError(key, f"value {value!r} does not fit {hint}")
    return value


class ConfigBase:
    """Mixin for frozen config dataclasses: ``from_dict`` with key-naming errors."""

    @classmethod
    def from_dict(cls, data: Mapping[str, Any] | None = None, where: str | None = None) -> Self:
        where = where or cls.__name__
        data = {} if data is None else data
        if not isinstance(data, Mapping):
            raise ConfigError(where, f"expected a mapping, got {type(data).__name__}")
        hints = typing.get_type_hints(cls)
        names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
        kwargs: dict[str, Any] = {}
        for key, value in data.items():
            if key not in names:
                raise ConfigError(f"{where}.{key}", f"unknown key (known: {', '.join(sorted(names))})")
            kwargs[key] = _convert(value, hints[key], f"{where}.{key}")
        try:
            return cls(**kwargs)
        except ConfigError:
            raise
        except (TypeError, ValueError) as exc:
            raise ConfigError(where, str(exc)) from exc


def require(cond: bool, key: str, detail: str) -> None:
    """Raise ConfigError(key, detail) unless cond."""
    if not cond:
        raise ConfigError(key, detail)
