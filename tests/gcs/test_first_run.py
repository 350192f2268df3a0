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
    notice = notice_if_compiling("fresh_kernels_pkg")  # looks now, before anything compiles
    (package / "__pycache__").mkdir()
    (package / "__pycache__" / "mod.kernel-10.py311.nbi").write_bytes(b"")  # reading inputs
    notice()
    notice()
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "first run only" in err and "fresh_kernels_pkg" in err
    assert kernels_cached("fresh_kernels_pkg")
    notice_if_compiling("fresh_kernels_pkg")()
    assert capsys.readouterr().err == ""


def test_the_sim_compiles_in_the_background_only_when_cold(package: Path) -> None:
    from gcs.commands._first_run import compile_in_background, wait_compiled

    assert compile_in_background("fresh_kernels_pkg") is None  # only the sim is prewarmed
    if kernels_cached("sim"):
        assert compile_in_background("sim") is None
    else:
        proc = compile_in_background("sim")
        wait_compiled(proc)
        assert proc is not None and proc.returncode == 0
        assert kernels_cached("sim")


def test_the_project_packages_are_cached_after_the_suite_compiled_them(vineyard) -> None:
    from gcs.mission.planning import PlanRequest, plan

    plan(PlanRequest(dem=vineyard.dem, targets=vineyard.targets))  # compiles if it must
    assert kernels_cached("planner")


def test_the_background_warm_up_script_flies_the_real_model() -> None:
    import subprocess

    from gcs.commands._first_run import _SIM_WARM_UP

    done = subprocess.run([sys.executable, "-c", _SIM_WARM_UP], capture_output=True, timeout=300)
    assert done.returncode == 0, done.stderr.decode()[-500:]
