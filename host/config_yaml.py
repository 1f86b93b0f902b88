"""Reading a lab configuration's YAML strictly, with the line of every key.

    data, lines = read_yaml(text, "lab.yaml")   # plain data; dotted key -> 1-based line

PyYAML's defaults are too forgiving for a file that drives robots; this reader differs in three ways:

- a key repeated in one mapping is an error naming both lines (PyYAML keeps the last silently, so
  a second ``loop:`` section would replace the first without a word);
- ``1e-3`` and ``1e20`` are numbers, as in YAML 1.2 and JSON (YAML 1.1 wants ``1.0e-3`` and reads
  ``1e-3`` as the text "1e-3");
- aliases that expand to an absurd number of values (the "billion laughs") are refused.

Every problem raises :class:`LabConfigError` naming the file, the line and the key.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

import yaml

from host.errors import ConfigError

#: how many values (counting each alias expansion) one file may hold
MAX_VALUES = 100_000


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


class _Loader(yaml.SafeLoader):
    """SafeLoader that also reads YAML 1.2 / JSON exponent numbers (1e-3, 2E+6) as floats."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."),
)


def _key_name(node: yaml.Node) -> str:
    return str(node.value) if isinstance(node, yaml.ScalarNode) else f"<{node.tag.rpartition(':')[2]} key>"


class _Walk:
    """Dotted key -> line for every key and list item; duplicate keys and alias bombs are errors."""

    def __init__(self, source: str) -> None:
        self.source = source
        self.lines: dict[str, int] = {}
        self.count = 0
        self.deepest = ""  # the key being walked

    def node(self, node: yaml.Node, prefix: str) -> None:
        self.count += 1
        self.deepest = prefix
        if self.count > MAX_VALUES:  # named by the top-level key being read
            top = re.split(r"[.\[]", prefix)[0]
            raise LabConfigError(self.source, self.lines.get(top, 0), top or "(file)",
                                 f"more than {MAX_VALUES} values (aliases expanding without bound?)")
        if isinstance(node, yaml.MappingNode):
            seen: dict[str, int] = {}
            for k, v in node.value:
                name = _key_name(k)
                if name == "<<" and k.tag == "tag:yaml.org,2002:merge":
                    continue  # a merge key: its mapping's keys are merged in, not nested
                key = f"{prefix}.{name}" if prefix else name
                line = k.start_mark.line + 1
                if name in seen:
                    raise LabConfigError(self.source, line, key,
                                         f"duplicate key: already set at line {seen[name]} "
                                         "(state each key once; YAML would silently keep the last)")
                seen[name] = line
                self.lines.setdefault(key, line)
                self.node(v, key)
        elif isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                key = f"{prefix}[{i}]"
                self.lines.setdefault(key, v.start_mark.line + 1)
                self.node(v, key)


def _yaml_error(exc: yaml.YAMLError, text: str, source: str) -> LabConfigError:
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    if mark is not None:
        line = mark.line + 1
    elif isinstance(exc, yaml.reader.ReaderError):
        line = text.count("\n", 0, exc.position) + 1
    else:
        line = 0
    problem = getattr(exc, "problem", None) or str(exc)
    if isinstance(exc, yaml.reader.ReaderError):
        problem = f"character {exc.character!r} is not allowed in YAML"
    elif "'\\t'" in problem:
        problem += " (a tab: YAML indents with spaces only)"
    return LabConfigError(source, line, "(file)", f"not valid YAML: {problem}")


def read_yaml(text: str, source: str) -> tuple[Any, dict[str, int]]:
    """The plain data of the YAML document in ``text`` and the line of each dotted key.

    ``lines[""]`` is the line where the top-level mapping starts (0 when the document is empty).
    """
    loader: _Loader | None = None
    try:
        loader = _Loader(text)
        try:
            node = loader.get_single_node()
            walk = _Walk(source)
            if node is not None:
                walk.lines[""] = node.start_mark.line + 1
                try:
                    walk.node(node, "")
                except RecursionError as exc:  # a recursive alias: &a [*a]
                    top = re.split(r"[.\[]", walk.deepest)[0]
                    raise LabConfigError(source, walk.lines.get(top, 0), top or "(file)",
                                         "refers to itself (a recursive alias)") from exc
            data = loader.construct_document(node) if node is not None else None
        finally:
            loader.dispose()
    except yaml.YAMLError as exc:
        raise _yaml_error(exc, text, source) from exc
    except RecursionError as exc:  # brackets nested thousands deep
        line = loader.line + 1 if loader is not None else 0
        raise LabConfigError(source, line, "(file)", "nested too deeply") from exc
    return data, walk.lines if node is not None else {}


def line_of(key: str, lines: Mapping[str, int]) -> int:
    """The line of ``key``, else of the nearest enclosing key that the file states, else of the
    top-level mapping; 0 if the file has none."""
    probe = key
    while probe:
        if probe in lines:
            return lines[probe]
        cut = max(probe.rfind("."), probe.rfind("["))
        probe = probe[:cut] if cut > 0 else ""
    return lines.get("", 0)
