"""The TUI through Textual's Pilot: demo loaded at start, plan, table, totals, map, save, errors,
and an upload to the SITL over real UDP sockets on 127.0.0.1."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from tui_helpers import errors, settle, until

from gcs.mission.files import read_mission
from gcs.mission.planning import PlanRequest, plan
from gcs.tui.app import SprayGcsApp
from gcs.tui.map_raster import DRONE_BASE, HOME_GLYPH, SPRAYED_GLYPH, TARGET_GLYPH, VEHICLE_GLYPH
from gcs.tui.widgets.actions_panel import ActionsPanel
from gcs.tui.widgets.field_map import FieldMap
from gcs.tui.widgets.inputs_form import InputsForm
from gcs.tui.widgets.mission_list import MissionList
from gcs.tui.widgets.params_form import ParamsForm

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/gcs: sitl_helpers
SIZE = (160, 50)


def _distinct_cells(field_map: FieldMap, xy: np.ndarray) -> int:
    assert field_map.raster is not None
    row, col = field_map.raster.projection.cell_of(xy)
    return len(set(zip(row.tolist(), col.tolist(), strict=True)))


async def test_demo_plan_table_totals_map_and_save(tmp_path: Path) -> None:
    app = SprayGcsApp()
    async with app.run_test(size=SIZE) as pilot:
        await settle(app, pilot)
        # the demo vineyard is written and loaded before any key is pressed
        assert app.inputs_loaded is not None
        paths = app.query_one(InputsForm).values()
        assert Path(paths["dem"]).name == "dem.tif" and Path(paths["dem"]).is_file()
        field_map = app.query_one(FieldMap)
        targets_xy = app.inputs_loaded.inputs.targets.points_enu[:, :2]
        assert len(targets_xy) == 30
        await until(pilot, lambda: field_map.raster is not None)  # its first size may be queued
        assert field_map.raster is not None
        assert field_map.raster.count(TARGET_GLYPH) == _distinct_cells(field_map, targets_xy)
        assert field_map.raster.count(HOME_GLYPH) == 1

        loading: list[bool] = []
        app.watch(field_map, "loading", lambda value: loading.append(value), init=False)
        await pilot.press("p")
        await settle(app, pilot)
        assert loading == [True, False]  # the loading indicator while planning
        assert errors(app) == []
        bar = app.query_one("#progress")  # the planner's stages drove the progress panel
        assert "plan: paths" in str(app.query_one("#progress-label").render())
        assert bar.progress == bar.total > 1
        planned = app.planned
        assert planned is not None and not field_map.loading

        # the same plan from mission.planning directly, with a request built here from the demo's
        # files and the defaults of PlanRequest (so a field mapped wrongly by the form shows)
        lat, lon = (float(v) for v in paths["home"].split(","))
        independent = PlanRequest(
            dem=Path(paths["dem"]), targets=Path(paths["targets"]),
            obstacles=Path(paths["obstacles"]), home=(lat, lon),
        )  # fmt: skip
        assert planned.request == independent
        direct = plan(independent)
        table = app.query_one("#sorties")
        assert table.row_count == len(direct.route.sorties) >= 1
        cells = [table.get_row_at(k) for k in range(table.row_count)]
        assert [int(c[2]) for c in cells] == [len(s.target_ids) for s in direct.route.sorties]
        assert sum(float(c[3]) for c in cells) == pytest.approx(direct.route.dose_l.sum(), abs=0.02)
        rep = planned.report
        assert rep["tour_length_m"] == pytest.approx(direct.route.tour_length_m, abs=0.01)
        assert rep["path_length_m"] == pytest.approx(direct.route.path_length_m, abs=0.01)
        assert rep["items"] == sum(len(m.items) for m in direct.missions)
        assert rep["detoured_legs"] == direct.route.detoured_legs
        totals = str(app.query_one("#totals").render())
        assert f"tour {direct.route.tour_length_m:.1f} m" in totals
        assert f"{rep['items']} mission items" in totals

        # the map now shows the route, still one glyph per distinct target cell, redrawn on resize
        spray_xy = planned.result.route.spray_points_enu[:, :2]
        assert field_map.raster.count(TARGET_GLYPH) == _distinct_cells(field_map, spray_xy)
        assert field_map.raster.count("•") > 50
        before = field_map.raster.glyph.shape
        await pilot.resize_terminal(120, 40)
        await pilot.pause()
        assert field_map.raster.glyph.shape != before
        assert field_map.raster.glyph.shape == (field_map.size.height, field_map.size.width)
        assert field_map.raster.count(TARGET_GLYPH) == _distinct_cells(field_map, spray_xy)

        # zoom in twice about the centre, click to re-centre, pan, back to the whole field
        col_m = field_map.raster.projection.col_m
        await pilot.press("plus", "plus")
        await pilot.pause()
        assert field_map.raster.projection.col_m == pytest.approx(col_m / 4.0)
        await pilot.click("#map", offset=(5, 3))
        await pilot.pause()
        proj = field_map.raster.projection
        assert proj.col_m == pytest.approx(col_m / 4.0)
        assert field_map.view.centre_xy is not None
        r, c = proj.cell_of(np.array(field_map.view.centre_xy))
        assert abs(int(r) - proj.rows // 2) <= 1 and abs(int(c) - proj.cols // 2) <= 1
        x0 = proj.x0_m
        await pilot.press("right")  # the map has the focus after the click
        await pilot.pause()
        assert field_map.raster.projection.x0_m > x0
        await pilot.press("0")
        await pilot.pause()
        assert field_map.raster.projection.col_m == pytest.approx(col_m)
        assert field_map.raster.count(TARGET_GLYPH) == _distinct_cells(field_map, spray_xy)

        # m: the map takes the whole width, and back
        width = field_map.size.width
        await pilot.press("m")
        await pilot.pause()
        assert field_map.size.width > width and field_map.raster.glyph.shape[1] > width
        await pilot.press("m")
        await pilot.pause()
        assert field_map.size.width == width

        out = tmp_path / "field" / "mission.plan"
        out.parent.mkdir()
        app.query_one(ActionsPanel).set_field("mission-path", str(out))
        await pilot.press("s")
        await pilot.pause()
        assert errors(app) == []
        back = read_mission(out)
        assert back.matches(planned.result.missions[0])
        assert back.matches(direct.missions[0])
        assert len(back.items) == rep["items"]


async def test_bad_parameter_is_one_error_line_and_the_app_lives_on(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    app = SprayGcsApp()
    async with app.run_test(size=SIZE) as pilot:
        await settle(app, pilot)
        app.query_one(ParamsForm).set_value("clearance_m", "-1")
        await pilot.press("p")
        await settle(app, pilot)
        assert app.is_running and app.planned is None and not app.busy
        assert any("clearance" in e and ">= 0" in e for e in errors(app))
        # actions that need a plan say so instead of failing
        await pilot.press("s")
        await pilot.press("u")
        await pilot.pause()
        assert sum("no plan yet" in e for e in errors(app)) == 2
        # a clearance the form accepts but the planner refuses is reported too (from the worker)
        app.query_one(ParamsForm).set_value("clearance_m", "9")
        await pilot.press("p")
        await settle(app, pilot)
        assert any("below the spray height" in e for e in errors(app))
        assert app.is_running and app.planned is None

        # an unexpected failure below the UI (a bug) is one line too, never a traceback
        from gcs.tui import jobs

        def broken(request: PlanRequest, progress: object = None) -> jobs.Planned:
            raise ZeroDivisionError("float division by zero")

        monkeypatch.setattr(jobs, "make_plan", broken)
        app.query_one(ParamsForm).set_value("clearance_m", "1")
        await pilot.press("p")
        await settle(app, pilot)
        assert (
            errors(app)[-1] == "plan failed unexpectedly: ZeroDivisionError: float division by zero"
        )
        assert app.is_running and not app.busy and not app.query_one(FieldMap).loading


async def test_missing_file_from_flags_is_reported(tmp_path: Path) -> None:
    app = SprayGcsApp(dem=tmp_path / "nope.tif", targets=tmp_path / "nope.csv")
    async with app.run_test(size=SIZE) as pilot:
        await settle(app, pilot)
        assert app.is_running and app.inputs_loaded is None
        assert len(errors(app)) == 1 and "nope" in errors(app)[0]
        assert "\n" not in errors(app)[0]
        # the operator types the right paths and presses Enter in a path field: loaded
        from planner.vineyard import write_vineyard

        scenario = write_vineyard(tmp_path / "v", n_targets=5, seed=2)
        app.query_one(InputsForm).set_values(
            {"dem": str(scenario.dem), "targets": str(scenario.targets), "home": ""}
        )
        app.query_one("#in-targets").focus()
        await pilot.press("enter")
        await settle(app, pilot)
        assert app.inputs_loaded is not None and len(app.inputs_loaded.inputs.targets) == 5
        assert len(app.inputs_loaded.inputs.obstacles) == 0 and app.focused is None
        assert app.query_one(FieldMap).raster.count(TARGET_GLYPH) >= 4


# slow (~15 s): two uploads and a validation; fleets are flown in the default suite by
# tests/gcs/test_validate_fleet.py and test_fly_fleet.py
@pytest.mark.slow
async def test_two_drones_save_upload_to_the_sitl_and_validate(tmp_path: Path) -> None:
    from sitl_helpers import free_udp_port, running_sitl

    from planner.vineyard import write_vineyard

    scenario = write_vineyard(tmp_path, n_targets=6, seed=4)
    app = SprayGcsApp(
        dem=scenario.dem,
        targets=scenario.targets,
        obstacles=scenario.obstacles,
        home=scenario.home_arg,
    )
    port = free_udp_port()
    async with app.run_test(size=SIZE) as pilot:
        await settle(app, pilot)
        assert app.inputs_loaded is not None and len(app.inputs_loaded.inputs.targets) == 6
        app.query_one(ParamsForm).set_value("drones", "2")
        await pilot.click("#b-plan")
        await settle(app, pilot)
        assert app.planned is not None and errors(app) == []
        route = app.planned.result.route
        table = app.query_one("#sorties")
        assert table.row_count == len(route.sorties)
        assert {table.get_row_at(k)[0] for k in range(table.row_count)} == {"1", "2"}
        field_map = app.query_one(FieldMap)
        assert field_map.raster is not None
        assert {int(v) for v in np.unique(field_map.raster.fg)} >= {DRONE_BASE, DRONE_BASE + 1}
        legend = str(app.query_one("#legend").render())
        assert "drone 1" in legend and "drone 2" in legend and "m/column" in legend

        # one file per drone, each read back equal to that drone's mission
        panel = app.query_one(ActionsPanel)
        panel.set_field("mission-path", str(tmp_path / "out.plan"))
        await pilot.press("s")
        await pilot.pause()
        for k, planned_mission in enumerate(app.planned.result.missions, start=1):
            assert read_mission(tmp_path / f"out-{k}.plan").matches(planned_mission)
        assert not (tmp_path / "out.plan").exists()

        # ] and [ step through the drones; the item list shows the drone's mission
        await pilot.press("right_square_bracket")
        assert panel.field("drone") == "2"
        items = app.query_one(MissionList)
        assert len(items.rows) == len(app.planned.result.missions[1].items)
        assert "drone 2 (planned)" in str(items.query_one("#items-title").render())
        await pilot.press("right_square_bracket")  # wraps round
        assert panel.field("drone") == "1"
        await pilot.press("left_square_bracket")
        assert panel.field("drone") == "2"
        panel.set_field("drone", "1")

        # picking a sortie of drone 2 in the table picks drone 2 for upload and validation
        last_row = table.row_count - 1
        assert table.get_row_at(last_row)[0] == "2"
        table.focus()
        table.move_cursor(row=last_row)
        await pilot.pause()
        assert panel.field("drone") == "2"
        mission = app.planned.result.missions[1]
        panel.set_field("connect", f"udpout:127.0.0.1:{port}")
        panel.set_field("signing-key", "abc")
        await pilot.press("u")
        await pilot.pause()
        assert errors(app) == ["the signing key must be 64 hexadecimal digits (32 bytes)"]
        assert "upload" not in app.busy
        # a signed link: the SITL accepts only packets signed with its key
        key = bytes(range(32))
        panel.set_field("signing-key", key.hex())
        with running_sitl(f"udpin:127.0.0.1:{port}", signing_key=key) as sitl:
            await pilot.press("u")
            await settle(app, pilot, timeout_s=30.0)
            stored = sitl.ap.server.lists[0]
        assert len(errors(app)) == 1
        line = str(app.query_one("#upload-result").render())
        assert line.startswith("upload: OK") and f"{len(mission.items)} items" in line
        assert len(stored) == len(mission.items) + 1  # home at seq 0
        bar = app.query_one("#progress")
        assert bar.total == len(mission.items) + 1 and bar.progress == bar.total
        assert "verify" in str(app.query_one("#progress-label").render())

        # nobody listening: the upload times out with one line, and the app lives on
        panel.set_field("connect", f"udpout:127.0.0.1:{free_udp_port()}")
        app.upload_timeout_s = 0.5
        await pilot.press("u")
        await settle(app, pilot, timeout_s=20.0)
        assert app.is_running
        assert len(errors(app)) == 2 and "no vehicle heartbeat" in errors(app)[-1]
        assert str(app.query_one("#upload-result").render()).startswith("upload: FAILED")

        # validation flies the mission in the SITL over loopback MAVLink, with progress; the
        # kinematic flight model here (the 6-DoF one compiles for a minute on a cold cache)
        app.sim_model = "kinematic"
        drawn: list[int] = []  # flown track points at each map update during the validation
        app.watch(field_map, "map_layers", lambda layers: drawn.append(len(layers.flown_xy)),
                  init=False)  # fmt: skip
        await pilot.press("v")
        await settle(app, pilot, timeout_s=120.0)
        assert len(errors(app)) == 2
        report = app.validation
        assert report is not None and report["completed"] is True
        # the validation flight was drawn live, as a real one: vehicle, track, sprayed plants,
        # the HUD and the item list (the drone validated is drone 2, picked in the table)
        sim = app.sim_flight
        assert sim is not None and sim.simulated and app.flight is None
        assert len(drawn) >= 3 and drawn == sorted(drawn) and drawn[-1] >= 3
        assert sim.status.sprayed == sim.status.plants_total == len(mission.spray_targets)
        assert "validation flight in the simulator" in str(app.query_one("#flight").render())
        items = app.query_one(MissionList)
        assert len(items.rows) == len(mission.items)
        hovers = [r.number for r in items.rows if r.what.startswith("spray plant")]
        assert hovers and set(hovers) <= items.reached
        assert field_map.raster.count(VEHICLE_GLYPH) == 1
        assert field_map.raster.count(SPRAYED_GLYPH) >= 1
        assert report["waypoints_reached"] == report["waypoints_total"] >= 3
        line = str(app.query_one("#validation-result").render())
        assert line.startswith("validation: PASSED: completed (complete)")
        assert f"cross-track max {report['max_cross_track_m']:.2f} m" in line
        assert f"terrain {report['min_terrain_clearance_m']:.2f} m" in line
        assert bar.progress == bar.total and "flight" in str(
            app.query_one("#progress-label").render()
        )

        # c stops a running validation (slowed to 10x real time here, so it is still flying);
        # its SITL is shut down and the app lives on
        app.sim_speedup = 10.0
        await pilot.press("v")
        for _ in range(400):
            await pilot.pause(0.05)
            if "flight" in str(app.query_one("#progress-label").render()) and bar.progress < 30:
                break
        assert "validate" in app.busy
        await pilot.press("f")  # one flight on the map at a time
        assert errors(app)[-1] == "a validation is flying: wait for it, or c cancels it"
        assert "fly" not in app.busy
        await pilot.press("c")
        await settle(app, pilot, timeout_s=60.0)
        assert errors(app)[-1] == "validation cancelled by the operator"
        line = str(app.query_one("#validation-result").render())
        assert line == "validation: FAILED: validation cancelled by the operator"
        assert app.is_running and app.validation is report


@pytest.mark.slow
async def test_demo_validates_in_the_six_dof_simulator() -> None:
    app = SprayGcsApp()
    async with app.run_test(size=SIZE) as pilot:
        await settle(app, pilot)
        await pilot.press("p")
        await settle(app, pilot)
        await pilot.press("v")
        await settle(app, pilot, timeout_s=280.0)
        assert errors(app) == []
        report = app.validation
        assert report is not None and report["flight_model"] != "KinematicModel"
        assert report["completed"] is True and report["passed"] is True
        assert report["waypoints_reached"] == report["waypoints_total"]
        assert str(app.query_one("#validation-result").render()).startswith("validation: PASSED")


async def test_a_dem_without_targets_is_kept_and_explained(tmp_path: Path) -> None:
    app = SprayGcsApp(dem=tmp_path / "field.tif")
    async with app.run_test(size=SIZE) as pilot:
        await settle(app, pilot)
        assert app.inputs_loaded is None
        assert app.query_one(InputsForm).values()["dem"] == str(tmp_path / "field.tif")
        assert errors(app) == ["give both --dem and --targets (or neither, for the demo vineyard)"]


async def test_a_refill_mission_uploads_once_the_operator_lets_it_set_mis_options(
    tmp_path: Path,
) -> None:
    from sitl_helpers import free_udp_port, running_sitl
    from textual.widgets import Checkbox

    from planner.vineyard import write_vineyard

    scenario = write_vineyard(tmp_path, n_targets=6, seed=4)
    app = SprayGcsApp(dem=scenario.dem, targets=scenario.targets,
                      obstacles=scenario.obstacles, home=scenario.home_arg)  # fmt: skip
    port = free_udp_port()
    async with app.run_test(size=SIZE) as pilot:
        await settle(app, pilot)
        app.query_one(ParamsForm).set_value("tank_l", "0.6")  # 6 x 0.25 L: refill landings
        await pilot.click("#b-plan")
        await settle(app, pilot)
        assert app.planned is not None and len(app.planned.result.route.sorties) > 1
        panel = app.query_one(ActionsPanel)
        panel.set_field("connect", f"udpout:127.0.0.1:{port}")
        with running_sitl(f"udpin:127.0.0.1:{port}") as sitl:
            await pilot.press("u")
            await settle(app, pilot, timeout_s=30.0)
            assert errors(app) and "MIS_OPTIONS" in errors(app)[-1]
            assert "tick 'set the parameters'" in errors(app)[-1]
            assert len(sitl.ap.server.lists[0]) <= 1  # nothing uploaded
            app.query_one("#set-params", Checkbox).value = True
            await pilot.press("u")
            await settle(app, pilot, timeout_s=30.0)
            options = int(sitl.ap.params.get("MIS_OPTIONS"))
        line = str(app.query_one("#upload-result").render())
        assert line.startswith("upload: OK") and "MIS_OPTIONS" in line, line
        assert options & 4
