"""The TUI tests use tests/gcs/sitl_helpers.py too: make it importable when they run alone."""

from __future__ import annotations

import sys
from pathlib import Path

_GCS_TESTS = str(Path(__file__).resolve().parents[1])
if _GCS_TESTS not in sys.path:
    sys.path.insert(0, _GCS_TESTS)
