"""Regenerate everything derived from ``definition.yaml``: ``python -m protocol.generate``.

Runs, in order: the Python message classes (gen_python), the C++ header
(gen_cpp), the golden vectors (vectors.make) and protocol/README.md's tables
(gen_docs).  ``--check`` runs every generator's check instead and exits 1 if
any output is stale.
"""

from __future__ import annotations

import argparse
import subprocess
import sys

GENERATORS = ("protocol.gen_python", "protocol.gen_cpp", "protocol.vectors.make", "protocol.gen_docs")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="check only; exit 1 if anything is stale")
    args = parser.parse_args(argv)
    rc = 0
    for name in GENERATORS:  # each in a fresh interpreter: later ones import the new messages.py
        cmd = [sys.executable, "-m", name, *(["--check"] if args.check else [])]
        rc |= subprocess.run(cmd, check=False).returncode
    return 1 if rc else 0


if __name__ == "__main__":
    sys.exit(main())
