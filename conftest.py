"""Make the repository root importable for tests run without an install."""

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from hypothesis import settings  # noqa: E402

# Deterministic property tests: the same examples on every run and machine.
settings.register_profile("daftc", derandomize=True, database=None, deadline=None)
settings.load_profile("daftc")
