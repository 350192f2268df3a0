"""Outputs never destroy inputs or each other, and a plan's files change all together or not at
all: `gcs plan` and `gcs validate` through the real console entry point, plan_files in-process."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

GCS = [sys.executable, "-m", "gcs.cli"]


def gcs(*args: object) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*GCS, *map(str, args)], capture_output=True, text=True, timeout=300)


@pytest.fixture()
def field(vineyard, tmp_path: Path) -> dict[str, Path]:
    """A private copy of the demo vineyard's inputs (the tests try to overwrite them)."""
    paths = {}
    for name, src in (("dem", vineyard.dem), ("targets", vineyard.targets),
                      ("obstacles", vineyard.obstacles)):  # fmt: skip
        paths[name] = tmp_path / Path(src).name
        shutil.copyfile(src, paths[name])
    return paths


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _plan(vineyard, field: dict[str, Path], *extra: object) -> subprocess.CompletedProcess[str]:
    return gcs("plan", "--dem", field["dem"], "--targets", field["targets"],
               "--obstacles", field["obstacles"], "--home", vineyard.home_arg, *extra)  # fmt: skip


@pytest.mark.parametrize(
    ("flags", "named"),
    [
        (("-o", "{tmp}/m.plan", "--report", "{dem}"), "DEM"),
        (("-o", "{tmp}/m.plan", "--report", "{obstacles}"), "obstacles"),
        (("-o", "{tmp}/m.plan", "--plot", "{targets}"), "targets"),
        (("-o", "{tmp}/m.plan", "--report", "{tmp}/./m.plan"), "both as mission 1"),
        (("-o", "{tmp}/m.plan", "--report", "{tmp}/hard.tif"), "DEM"),
        (("-o", "{tmp}/m.plan", "--drones", "2", "--report", "{tmp}/m-2.plan"), "mission 2"),
    ],
)
def test_plan_refuses_an_output_that_is_an_input(vineyard, field, tmp_path, flags, named) -> None:
    os.link(field["dem"], tmp_path / "hard.tif")
    before = _snapshot(tmp_path)
    values = {"tmp": tmp_path, **field}
    proc = _plan(vineyard, field, *(f.format(**values) for f in flags))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and named in lines[0] and "Traceback" not in proc.stderr
    assert _snapshot(tmp_path) == before


def test_validate_refuses_a_report_over_its_mission(vineyard, field, tmp_path: Path) -> None:
    mission = tmp_path / "m.plan"
    assert _plan(vineyard, field, "-o", mission).returncode == 0
    before = _snapshot(tmp_path)
    for target in (mission, field["dem"], field["obstacles"]):
        proc = gcs("validate", mission, "--dem", field["dem"], "--obstacles", field["obstacles"],
                   "--report", target)  # fmt: skip
        assert proc.returncode == 2 and len(proc.stderr.strip().splitlines()) == 1, proc.stderr
        assert "refusing to overwrite an input" in proc.stderr
    assert _snapshot(tmp_path) == before


def test_fewer_drones_remove_the_stale_numbered_missions(vineyard, field, tmp_path) -> None:
    out = tmp_path / "m.plan"
    assert _plan(vineyard, field, "-o", out, "--drones", "3").returncode == 0
    assert {p.name for p in tmp_path.glob("m-*.plan")} == {"m-1.plan", "m-2.plan", "m-3.plan"}
    proc = _plan(vineyard, field, "-o", out, "--drones", "2")
    assert proc.returncode == 0, proc.stderr
    assert {p.name for p in tmp_path.glob("m-*.plan")} == {"m-1.plan", "m-2.plan"}
    assert f"removed {tmp_path / 'm-3.plan'}" in proc.stdout
    (tmp_path / "m-x.plan").write_text("not ours")  # only our own numbering is touched
    assert _plan(vineyard, field, "-o", out).returncode == 0
    assert {p.name for p in tmp_path.glob("m*.plan")} == {"m.plan", "m-x.plan"}


def test_a_failing_figure_leaves_the_previous_plan_untouched(
    vineyard, field, tmp_path, monkeypatch
):
    from gcs.mission import route_plot as plots
    from gcs.mission.planning import PlanRequest, plan_files
    from planner.errors import OutputFileError

    home = tuple(map(float, vineyard.home_arg.split(",")))
    request = PlanRequest(dem=field["dem"], targets=field["targets"],
                          obstacles=field["obstacles"], home=home, drones=2)  # fmt: skip
    out, report, png = tmp_path / "m.plan", tmp_path / "r.json", tmp_path / "route.png"
    plan_files(request, output=out, report=report, plot=png)
    before = _snapshot(tmp_path)

    def broken_plot(*_args: object, **_kw: object) -> Path:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(plots, "plot_route", broken_plot)
    with pytest.raises(OutputFileError, match="No space left"):
        plan_files(request, output=out, report=report, plot=png)
    assert _snapshot(tmp_path) == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_validation_report_and_figure_are_written_together(vineyard, tmp_path, monkeypatch):
    from gcs.mission.files import read_mission
    from gcs.validate import plots as validate_plots
    from gcs.validate.run import validate_mission, write_outputs
    from planner.errors import OutputFileError

    mission = tmp_path / "m.plan"
    assert (
        _plan(
            vineyard,
            {
                "dem": Path(vineyard.dem),
                "targets": Path(vineyard.targets),
                "obstacles": Path(vineyard.obstacles),
            },
            "-o",
            mission,
        ).returncode
        == 0
    )
    result = validate_mission(read_mission(mission), dem_path=vineyard.dem, model="kinematic",
                              speedup=500.0)  # fmt: skip
    report, plots = tmp_path / "v.json", tmp_path / "plots"
    written = write_outputs(result, report=report, plots_dir=plots)
    assert written == [report, plots / "flight.png"] and (plots / "flight.png").stat().st_size
    before = {p: p.read_bytes() for p in written}

    def broken(*_a: object, **_k: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(validate_plots, "write_validation_plots", broken)
    with pytest.raises(OutputFileError, match="No space left"):
        write_outputs(result, report=report, plots_dir=plots)
    assert {p: p.read_bytes() for p in written} == before  # the report was not replaced alone


def test_saving_from_the_tui_is_as_safe_as_gcs_plan(vineyard, field, tmp_path) -> None:
    from gcs.mission.planning import PlanRequest, plan, save_missions
    from planner.errors import OutputFileError

    home = tuple(map(float, vineyard.home_arg.split(",")))
    request = PlanRequest(dem=field["dem"], targets=field["targets"], home=home, drones=2)
    missions = plan(request).missions
    (tmp_path / "m-3.plan").write_text("from an earlier plan with three drones")
    written, removed = save_missions(missions, tmp_path / "m.plan", request)
    assert [p.name for p in written] == ["m-1.plan", "m-2.plan"]
    assert [p.name for p in removed] == ["m-3.plan"] and not (tmp_path / "m-3.plan").exists()
    wpl_dem = field["dem"].with_suffix(".txt")
    os.link(field["dem"], wpl_dem)  # a mission path that is the DEM under another name
    before = field["dem"].read_bytes()
    with pytest.raises(OutputFileError, match="refusing to overwrite an input"):
        save_missions(missions[:1], wpl_dem, request)
    assert field["dem"].read_bytes() == before
