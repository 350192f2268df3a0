"""The first-run notice: one line when a package's compiled kernels are not cached yet."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from gcs.commands._first_run import kernels_cached, notice_if_compiling


@pytest.fixture()
def package(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    folder = tmp_path / "fresh_kernels_pkg"
    folder.mkdir()
    (folder / "__init__.py").write_text("")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "fresh_kernels_pkg", raising=False)
    return folder


def test_a_package_without_cached_kernels_is_announced_once(package: Path, capsys) -> None:
    assert not kernels_cached("fresh_kernels_pkg")
    notice_if_compiling("fresh_kernels_pkg")
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "first run only" in err and "fresh_kernels_pkg" in err
    (package / "__pycache__").mkdir()
    (package / "__pycache__" / "mod.kernel-10.py311.nbi").write_bytes(b"")
    assert kernels_cached("fresh_kernels_pkg")
    notice_if_compiling("fresh_kernels_pkg")
    assert capsys.readouterr().err == ""


def test_the_project_packages_are_cached_after_the_suite_compiled_them(vineyard) -> None:
    from gcs.planning import PlanRequest, plan

    plan(PlanRequest(dem=vineyard.dem, targets=vineyard.targets))  # compiles if it must
    assert kernels_cached("planner")
