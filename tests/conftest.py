"""Shared fixtures: test data paths and ../shared/data (optional; GPL files live there)."""

from __future__ import annotations

from pathlib import Path

import pytest

DATA = Path(__file__).parent / "data"
SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return DATA


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED.is_dir():
        pytest.skip("../shared/data is not present")
    return SHARED


@pytest.fixture(scope="session")
def vineyard(tmp_path_factory: pytest.TempPathFactory):
    from planner.vineyard import write_vineyard

    return write_vineyard(tmp_path_factory.mktemp("vineyard"), n_targets=30, seed=0)
