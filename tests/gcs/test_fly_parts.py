"""`gcs fly --parts`: one drone flies the parts of a mission split for a 16 KB ArduCopter's
storage (gcs plan --max-items 650), each uploaded, verified and flown after the last landed;
against the SITL with mission_capacity 650 (the whole mission is refused: NO_SPACE), every
plant sprayed exactly once, by the SITL's own sprayer log and each part's mission seqs."""

from __future__ import annotations

from pathlib import Path

import pytest
from sitl_helpers import free_udp_port

from gcs.cli import main
from gcs.commands import _fly_parts
from gcs.commands._fly_parts import order_parts
from gcs.errors import GcsError
from gcs.mavlink.flight import plants_of
from gcs.mavlink.link import upload
from gcs.mission.files import read_plan
from gcs.mission.planning import PlanRequest, plan_files
from planner.vineyard import write_vineyard
from sim.sitl.autopilot import AutopilotConfig
from sim.sitl.sitl import Sitl, build_autopilot


def test_parts_are_flown_in_their_number_order() -> None:
    got = order_parts(["m-part10.plan", "m-part2.plan", "m-part1.plan", "d/m-part9.plan"])
    assert got == ["m-part1.plan", "m-part2.plan", "d/m-part9.plan", "m-part10.plan"]
    with pytest.raises(GcsError, match="not a mission part"):
        order_parts(["m-part1.plan", "other.plan"])
    with pytest.raises(GcsError, match="given twice"):
        order_parts(["m-part1.plan", "x/m-part1.plan"])


@pytest.mark.slow
def test_one_drone_flies_every_part_and_sprays_each_plant_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    field = write_vineyard(tmp_path / "field", n_targets=200, seed=1, size_m=173.0,
                           relief_m=15.0, hill_length_m=173.0)  # fmt: skip
    request = PlanRequest(dem=field.dem, targets=field.targets, obstacles=field.obstacles,
                          home=(field.home_lat_deg, field.home_lon_deg), max_items=650)
    result = plan_files(request, output=tmp_path / "m.plan")
    paths = [str(p) for p in result.mission_paths]
    assert len(paths) >= 2
    whole = result.missions[0]
    home = (field.home_lat_deg, field.home_lon_deg)
    autopilot = build_autopilot(home_lat_lon=home, dem_path=str(field.dem), model="kinematic",
                                config=AutopilotConfig(mission_capacity=650))  # fmt: skip
    port = free_udp_port()
    sitl = Sitl(autopilot, f"udpin:127.0.0.1:{port}", speedup=100.0)
    sitl.start()
    url = f"udpout:127.0.0.1:{port}"
    uploaded: list[int] = []

    def crew_then_upload(*args: object, **kwargs: object) -> object:
        """The ground crew between two parts (the SITL refills only at a refill landing inside
        a mission): a full tank and a fresh battery, then the next part goes up."""
        if uploaded:
            assert not sitl.ap.model.armed  # the last part has landed
            sitl.ap.model.refill_tank()
            sitl.ap.model.energy_used_wh = 0.0
        uploaded.append(1)
        return upload(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(_fly_parts, "upload", crew_then_upload)
    try:
        with pytest.raises(GcsError, match="NO_SPACE"):
            upload(url, whole, check_params=False)
        # MIS_OPTIONS and the fence parameters once, as an operator does before the day
        assert main(["upload", paths[0], "--connect", url, "--set-params", "--no-progress"]) == 0
        capsys.readouterr()
        rc = main(["fly", "--parts", *reversed(paths), "--connect", url, "--yes",
                   "--report", str(tmp_path / "flight.json")])  # fmt: skip
        out = capsys.readouterr().out
        log = list(sitl.ap.spray_log)
    finally:
        sitl.stop()
    assert rc == 0, out
    assert f"all {len(paths)} parts flown" in out
    assert out.index("part 1/") < out.index("part 2/")  # in number order, not the order given
    # the SITL's sprayer log, split where a new part's first spray-on starts from seq 3 again:
    # each event's plant is the one at that seq in the part flown then
    parts = [read_plan(p) for p in paths]
    by_seq = [{pl.on_index + 1: pl.target_id for pl in plants_of(part)} for part in parts]
    sprayed: list[str] = []
    k, last_seq = 0, -1
    for event in (e for e in log if e.on and e.pumping):
        if event.seq < last_seq:
            k += 1  # a new part: its seqs start again
        last_seq = event.seq
        sprayed.append(by_seq[k][event.seq])
    assert k == len(parts) - 1 and len(uploaded) == len(parts)
    assert sorted(sprayed) == sorted(t.target_id for t in whole.spray_targets)
    assert len(set(sprayed)) == len(sprayed) == 200
    for j in range(1, len(parts) + 1):
        assert (tmp_path / f"flight-part{j}.json").exists()


def test_a_part_that_does_not_complete_stops_the_day_and_says_what_next(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """Part 2 ends early (flown: exit 1): part 3 is not uploaded, and the line says to resume
    part 2 from its report, then fly the parts after it."""
    import argparse
    import dataclasses

    from sitl_helpers import survey

    from gcs.mission.files import write_plan
    from gcs.mission.items import MavCmd

    land = dataclasses.replace(survey(8).items[-1], command=int(MavCmd.NAV_LAND))
    part = dataclasses.replace(survey(8), items=(*survey(8).items[:-1], land))
    paths = []
    for k in (1, 2, 3):
        paths.append(str(tmp_path / f"m-part{k}.plan"))
        write_plan(part, paths[-1])
    uploads: list[int] = []
    flown: list[str] = []
    monkeypatch.setattr(_fly_parts, "upload", lambda *a, **k: uploads.append(1) or
                        argparse.Namespace(verify_s=0.01))  # fmt: skip

    def fly_file(args: argparse.Namespace, path: Path, mission: object) -> int:
        flown.append(f"{path.name} -> {args.report.name}")
        return 1 if path.name == "m-part2.plan" else 0

    args = argparse.Namespace(mission=paths[2], more=paths[:2], resume=None, report=tmp_path /
                              "day.json", tlog=None, connect="udpout:127.0.0.1:9",
                              signing_key=None, timeout=1.0)  # fmt: skip
    rc = _fly_parts.run(args, read_plan, fly_file)
    out = capsys.readouterr().out
    assert rc == 1 and len(uploads) == 2
    assert flown == ["m-part1.plan -> day-part1.json", "m-part2.plan -> day-part2.json"]
    assert f"part 2/3 did not complete: gcs fly --resume {tmp_path / 'day-part2.json'}" in out
    assert f"then gcs fly --parts {paths[2]}" in out
    not_a_part = dataclasses.replace(part, items=survey(8).items)  # ends on RTL
    write_plan(not_a_part, paths[0])
    with pytest.raises(GcsError, match="does not end on a landing"):
        _fly_parts.run(args, read_plan, fly_file)
