"""The telemetry traces of flight.png: ground speed, battery and cross-track from real
pymavlink messages."""

from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from gcs.validate.judge import Recorder
from planner.geo import GeoOrigin, enu_to_geodetic
from planner.terrain import Terrain

ORIGIN = GeoOrigin(lat_deg=44.6, lon_deg=7.9, alt_m=200.0)


def test_recorder_keeps_speed_battery_and_cross_track() -> None:
    terrain = Terrain(origin=ORIGIN, x0_m=-50, y0_m=-50, cell_m=1.0, heights_m=np.zeros((101, 101)))
    rec = Recorder(terrain)
    planned = np.array([[0.0, 0.0, 4.0], [40.0, 0.0, 4.0]])
    for k in range(5):
        lat, lon, alt = enu_to_geodetic(ORIGIN, np.array([10.0 * k, 2.0 * (k % 2), 4.0]))
        rec.feed(mav.MAVLink_global_position_int_message(
            1000 * k, round(float(lat) * 1e7), round(float(lon) * 1e7), round(float(alt) * 1e3),
            4000, 300, 400, 0, 0))  # fmt: skip
        rec.feed(mav.MAVLink_battery_status_message(
            0, 0, 1, 2500, [65535] * 10, 1000, -1, -1, 100 - k))  # fmt: skip
    flight = rec.flight(planned)
    assert np.allclose(flight.speed_m_s, 5.0)  # |(3, 4)| m/s
    assert list(flight.battery_pct) == [100, 99, 98, 97, 96]
    assert np.allclose(flight.battery_t_s, [0, 1, 2, 3, 4])
    assert np.allclose(flight.cross_track_m(), [0, 2, 0, 2, 0], atol=0.02)


def test_the_pump_trace_has_one_window_per_plant_sprayed_in_a_flight(vineyard, tmp_path) -> None:
    """Flown in the SITL: one pump window per plant, each at least its hover long, in order,
    never overlapping."""
    from gcs.mavlink.flight import plants_of
    from gcs.mission.planning import PlanRequest, plan
    from gcs.validate.plots import spray_windows_s, write_validation_plots
    from gcs.validate.run import validate_mission

    request = PlanRequest(dem=vineyard.dem, targets=vineyard.targets,
                          obstacles=vineyard.obstacles,
                          home=(vineyard.home_lat_deg, vineyard.home_lon_deg))  # fmt: skip
    mission = plan(request).missions[0]
    check = validate_mission(mission, dem_path=vineyard.dem, obstacles_path=vineyard.obstacles,
                             model="kinematic", speedup=400.0)  # fmt: skip
    assert check.report["completed"]
    windows = spray_windows_s(mission, check.flight.reached)
    plants = plants_of(mission)
    assert len(windows) == len(plants) > 0
    holds = [mission.items[p.hold_seq - 1].param1 for p in plants]
    for (start, end), hold_s in zip(windows, holds, strict=True):
        assert end - start >= hold_s - 0.3
    starts = np.array([w[0] for w in windows])
    ends = np.array([w[1] for w in windows])
    assert (np.diff(starts) > 0).all() and (starts[1:] >= ends[:-1] - 1e-9).all()
    assert check.terrain is not None
    out = write_validation_plots(check.flight, check.terrain, tmp_path, mission=mission)
    assert out["flight"].stat().st_size > 10_000
