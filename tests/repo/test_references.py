"""Nothing in the repository refers to a file that is not in it.

A clone holds everything its code, configs and docs point to: no design notes kept elsewhere
(MODEL.md, ARCHITECTURE.md, FIRMWARE-IN-THE-LOOP.md), no ``../shared`` or ``/work`` paths, every
relative markdown link resolves, and every path-like mention of a repository file (``host/x.py``,
``docs/model.md``) names a file or folder that exists.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path, PurePosixPath

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: references that can only point outside a clone
FORBIDDEN = re.compile(
    r"/work/|\.\./shared|\bshared/(?:design|seed)\b|\bMODEL\.md\b|\bARCHITECTURE\.md\b"
    r"|FIRMWARE-IN-THE-LOOP|\bpaper\.txt\b"
)
#: a relative markdown link's target: [text](target)
LINK = re.compile(r"\[[^\]\n]*\]\(([^)\s]+)\)")
#: a path-like mention of a source or doc file: at least one folder, a known extension
PATH = re.compile(
    r"(?<![\w./<-])((?:\.\./|\./)?[A-Za-z_][\w.-]*(?:/[\w.-]+)+\.(?:md|py|yaml|yml|sh|cpp|h|c|json|toml|ino))\b"
)
#: C/C++ system headers (``#include <avr/io.h>``) are not repository files
SYSTEM_INCLUDE = re.compile(r"#\s*include\s*<[^>]*>")
#: placeholders (DIR/summary.json, HERE/build.sh) and what a build or a run writes
NOT_A_REFERENCE = re.compile(r"^(?:[A-Z][A-Z_]*/|build/|out/|\.venv/|firmware/build/|firmware/\.deps/)")


def _tracked() -> list[str]:
    done = subprocess.run(["git", "-C", str(ROOT), "ls-files", "-z"], capture_output=True, check=True)
    return [f for f in done.stdout.decode().split("\0") if f and (ROOT / f).is_file()]


def _texts() -> dict[str, str]:
    out = {}
    for f in _tracked():
        try:
            out[f] = (ROOT / f).read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue  # a binary file (a PNG, a capture)
    return out


def _known(files: list[str]) -> set[str]:
    known = set(files)
    for f in files:
        known.update(str(p) for p in PurePosixPath(f).parents if str(p) != ".")
    return known


def _resolves(name: str, source: str, known: set[str]) -> bool:
    """``name`` read from repository file ``source``: from the root, from the source's folder or
    any folder above it (firmware/src/x.cpp may say src/logic/robot.cpp, meaning firmware/), or
    as the tail of a repository path (a doc's table row about protocol/ says cpp/daftc_protocol.h)."""
    clean = name.removeprefix("./")
    if not clean.startswith("../") and any(k.endswith("/" + clean) for k in known):
        return True
    bases = [PurePosixPath(source).parent, *PurePosixPath(source).parent.parents]
    for base in bases:
        parts: list[str] = []
        for part in (base / name).parts:
            if part == "..":
                if not parts:
                    break
                parts.pop()
            elif part != ".":
                parts.append(part)
        else:
            if "/".join(parts) in known:
                return True
    return False


def find_outside_references(texts: dict[str, str], known: set[str]) -> list[str]:
    """Every reference in ``texts`` (repository path -> content) to a file not in ``known``."""
    problems = []
    for f, text in texts.items():
        if f == "tests/repo/test_references.py":
            continue  # this file names the forbidden references to forbid them
        for n, line in enumerate(text.splitlines(), 1):
            for m in FORBIDDEN.finditer(line):
                problems.append(f"{f}:{n}: refers outside the repository: {m.group(0)!r}")
            if f.endswith(".md"):
                for m in LINK.finditer(line):
                    target = m.group(1).split("#")[0]
                    if target and not re.match(r"[a-z][a-z+.-]*:", target):
                        base = PurePosixPath(f).parent
                        if not _resolves_exactly(str(base / target), known):
                            problems.append(f"{f}:{n}: link to {m.group(1)!r}, not in the repository")
            for m in PATH.finditer(SYSTEM_INCLUDE.sub("", line)):
                name = m.group(1)
                if NOT_A_REFERENCE.match(name) or _resolves(name, f, known):
                    continue
                problems.append(f"{f}:{n}: names {name!r}, not in the repository")
    return problems


def _resolves_exactly(path: str, known: set[str]) -> bool:
    parts: list[str] = []
    for part in PurePosixPath(path).parts:
        if part == "..":
            if not parts:
                return False
            parts.pop()
        elif part != ".":
            parts.append(part)
    return "/".join(parts) in known or not parts


def test_nothing_in_the_repository_refers_outside_it() -> None:
    files = _tracked()
    assert "README.md" in files and "docs/model.md" in files
    problems = find_outside_references(_texts(), _known(files))
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize(
    ("text", "why"),
    [
        ("see MODEL.md for the equations", "MODEL.md"),
        ("from ARCHITECTURE.md section 3", "ARCHITECTURE.md"),
        ("path: ../shared/design/x", "../shared"),
        ("open /work/main/README.md", "/work/"),
        ("[the model](docs/no_such.md)", "docs/no_such.md"),
        ("[up](../../elsewhere.md)", "../../elsewhere.md"),
        ("the codec is in protocol/no_such_codec.py", "protocol/no_such_codec.py"),
    ],
)
def test_the_check_catches_each_kind_of_outside_reference(text: str, why: str) -> None:
    known = _known(["README.md", "docs/model.md", "protocol/framing.py"])
    problems = find_outside_references({"docs/x.md": text}, known)
    assert problems and why in problems[0], problems


def test_the_check_accepts_what_resolves() -> None:
    known = _known(["README.md", "docs/model.md", "firmware/src/logic/robot.cpp", "firmware/src/hw/m.cpp"])
    texts = {
        "docs/x.md": "[model](model.md), [readme](../README.md#commands), [web](https://example.org/a.md)",
        "firmware/src/hw/m.cpp": '#include <avr/io.h>\n// see src/logic/robot.cpp; writes DIR/out.json',
    }
    assert find_outside_references(texts, known) == []
