"""The staggered starts `gcs plan` finds for several drones travel in the mission files, so that
`gcs validate m-1.plan m-2.plan` (and `gcs fly`) start the drones so without the plan report."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gcs.cli import main
from gcs.commands._start_delays import start_delays
from gcs.errors import GcsError
from gcs.mission.files import read_plan


@pytest.fixture(scope="module")
def team(vineyard, tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("team")
    args = ["plan", "--dem", str(vineyard.dem), "--targets", str(vineyard.targets),
            "--obstacles", str(vineyard.obstacles),  # home: the default, by the south edge
            "--drones", "2", "-o", str(out / "team.plan"), "--report", str(out / "plan.json"),
            "--no-progress"]  # fmt: skip
    assert main(args) == 0
    return out, json.loads((out / "plan.json").read_text())


def test_the_plans_delays_are_in_the_mission_files(team) -> None:
    out, report = team
    apart = report["separation"]
    assert apart["keep_apart_by"] == "staggered starts"  # the demo's drones meet at take-off
    files = [read_plan(out / f"team-{k}.plan") for k in (1, 2)]
    assert [m.start_delay_s for m in files] == [apart["start_delays_s"]["1"],
                                                apart["start_delays_s"]["2"]]  # fmt: skip
    assert files[1].start_delay_s > 0.0
    doc = json.loads((out / "team-2.plan").read_text())
    assert doc["mission"]["sprayStartDelay"] == files[1].start_delay_s
    assert "sprayStartDelay" not in json.loads((out / "team-1.plan").read_text())["mission"]


def test_which_delays_win(team) -> None:
    out, _ = team
    missions = [read_plan(out / f"team-{k}.plan") for k in (1, 2)]
    from_files = [m.start_delay_s for m in missions]
    assert start_delays(None, {}, missions) == from_files
    assert start_delays(None, {"start_delays_s": {"1": 0, "2": 9}}, missions) == [0.0, 9.0]
    assert start_delays("0,3", {"start_delays_s": {"2": 9}}, missions) == [0.0, 3.0]
    for bad in ("0", "a,b", "0,-1"):
        with pytest.raises(GcsError):
            start_delays(bad, {}, missions)


def test_validating_the_files_alone_keeps_the_drones_apart(vineyard, team, capsys) -> None:
    out, report = team
    rc = main(["validate", str(out / "team-1.plan"), str(out / "team-2.plan"), "--dem",
               str(vineyard.dem), "--obstacles", str(vineyard.obstacles), "--model",
               "kinematic"])  # fmt: skip
    text = capsys.readouterr().out
    assert rc == 0, text
    delay = report["separation"]["start_delays_s"]["2"]
    assert f"start +{delay:.0f} s" in text and "min_separation_m" in text
