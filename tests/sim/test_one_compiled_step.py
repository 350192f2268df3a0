"""The compiled vehicle step is compiled once per machine, whatever arrays its callers hold:
the world arrays reach it read-only, so a writable grid (the first-run warm-up) and the
planner's read-only VoxelGrid share one compiled copy (a second costs ~14 s on a first run)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from planner.geo import GeoOrigin
from planner.obstacles import Obstacles
from planner.terrain import Terrain
from planner.voxels import voxelize
from sim import kernel
from sim.vehicle import make_vehicle


def test_writable_and_read_only_worlds_share_one_compiled_step() -> None:
    origin = GeoOrigin(lat_deg=44.6, lon_deg=7.9, alt_m=200.0)
    heights = np.zeros((41, 41))
    terrain = Terrain(origin=origin, x0_m=-20.0, y0_m=-20.0, cell_m=1.0, heights_m=heights)
    grid = voxelize(terrain, Obstacles(), voxel_m=1.0, top_m=10.0)
    assert not grid.solid.flags.writeable
    writable = SimpleNamespace(solid=np.zeros((40, 40, 10), bool), origin_enu=np.zeros(3),
                               voxel_m=1.0)  # fmt: skip
    start = np.array([0.0, 0.0, 0.0])
    for solid in (grid, writable, None):
        make_vehicle(terrain=terrain, solid=solid, start_enu=start).advance(0.001)
    make_vehicle(terrain=None, start_enu=start).advance(0.001)
    solids = {str(sig[i]) for sig in kernel.fly.signatures for i, t in enumerate(sig)
              if "bool, 3d" in str(t)}  # fmt: skip
    assert solids and all(s.startswith("readonly") for s in solids)
