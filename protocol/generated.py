"""Write a generated file, or check that the committed one is current (every generator's ``--check``)."""

from __future__ import annotations

import sys
from pathlib import Path


def write_or_check(outputs: dict[Path, str], check: bool, regenerate: str) -> int:
    """Write each path's text, or with ``check`` write nothing and return 1 if any file differs.

    ``regenerate`` is the command named in the message about a stale file.
    """
    if check:
        stale = [p for p, text in outputs.items() if not p.exists() or p.read_text(encoding="utf-8") != text]
        for p in stale:
            sys.stderr.write(f"{p} is stale: run `{regenerate}`\n")
        return 1 if stale else 0
    for p, text in outputs.items():
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
    return 0
