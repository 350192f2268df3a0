"""Planning reports its stages (inputs, voxels, leg costs, sorties, paths) to a progress
callback, as the CLI's bars and the TUI's panel show them."""

from __future__ import annotations

import subprocess
import sys

from gcs.mission.planning import PlanRequest, plan


def test_plan_reports_every_stage_in_order_and_ends_each(vineyard) -> None:
    heard: list[tuple[str, int, int]] = []
    request = PlanRequest(
        dem=vineyard.dem,
        targets=vineyard.targets,
        obstacles=vineyard.obstacles,
        home=(vineyard.home_lat_deg, vineyard.home_lon_deg),
    )
    result = plan(request, progress=lambda s, d, t: heard.append((s, d, t)))
    stages = list(dict.fromkeys(s for s, _, _ in heard))
    assert stages[:3] == ["inputs", "voxels", "leg costs"]
    assert stages[-2:] == ["sorties", "paths"]
    for stage in stages:
        reports = [(d, t) for s, d, t in heard if s == stage]
        assert all(0 <= d <= t for d, t in reports)
        assert [d for d, _ in reports] == sorted(d for d, _ in reports) or stage == "sorties"
        assert reports[-1][0] == reports[-1][1]  # every stage ends
    legs = sum(len(s.legs) for s in result.route.sorties)
    assert ("paths", legs, legs) in heard


def test_cli_plan_without_a_terminal_prints_no_bars(vineyard, tmp_path) -> None:
    out = tmp_path / "m.plan"
    done = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "plan", "--dem", str(vineyard.dem),
         "--targets", str(vineyard.targets), "--home", vineyard.home_arg, "-o", str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "leg costs" not in done.stderr and "━" not in done.stderr
    assert out.exists()
