"""A one-line notice when the compiled kernels are not cached yet, so that a fresh install's
first command says why it takes half a minute instead of looking stuck.

numba (`cache=True`) keeps each compiled kernel as `<module>.<function>-<line>.pyXY.nbi/.nbc`
in the package's `__pycache__`; none there means this machine compiles them now.
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

__all__ = ["compile_in_background", "kernels_cached", "notice_if_compiling", "wait_compiled"]

#: what each command compiles on its first run (measured on a fresh clone, 2 cores)
_SECONDS = {"planner": 12, "sim": 18}


def kernels_cached(package: str) -> bool:
    """True when `package` (planner, sim) has compiled kernels in its cache."""
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        return True
    folder = Path(next(iter(spec.submodule_search_locations))) / "__pycache__"
    return folder.is_dir() and any(folder.glob("*.nbi"))


def notice_if_compiling(*packages: str) -> Callable[[], None]:
    """Look now (before reading inputs compiles anything) which of `packages` have no
    compiled kernels; the returned callable prints one line on stderr about them, once."""
    cold = [p for p in packages if not kernels_cached(p)]
    said = False

    def notice() -> None:
        nonlocal said
        if cold and not said:
            said = True
            seconds = sum(_SECONDS.get(p, 10) for p in cold)
            print(
                f"compiling the {' and '.join(cold)} kernels for this machine "
                f"(first run only, about {seconds} s)...",
                file=sys.stderr,
            )

    return notice


#: compiles the SITL's flight model on a small field: its kernels take arrays by dtype and
#: layout only, so the cache it leaves serves every field
_SIM_WARM_UP = """
from types import SimpleNamespace
import numpy as np
from planner.geo import GeoOrigin
from planner.terrain import Terrain
from sim.sitl.sitl import build_autopilot, warm_up
origin = GeoOrigin(lat_deg=44.6, lon_deg=7.9, alt_m=200.0)
terrain = Terrain(origin=origin, x0_m=-20.0, y0_m=-20.0, cell_m=1.0,
                  heights_m=np.zeros((41, 41)))
solid = SimpleNamespace(solid=np.zeros((40, 40, 10), bool), origin_enu=np.zeros(3), voxel_m=1.0)
warm_up(build_autopilot(home_lat_lon=(44.6, 7.9), terrain=terrain, solid=solid))
"""


def compile_in_background(package: str) -> subprocess.Popen[bytes] | None:
    """When `package` ("sim") has no compiled kernels yet, start compiling them in another
    process (the other core) while this one plans; None when they are cached already."""
    if package != "sim" or kernels_cached(package):
        return None
    try:
        return subprocess.Popen(
            [sys.executable, "-c", _SIM_WARM_UP],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    except OSError:
        return None  # then the vehicle compiles when it starts, as before


def wait_compiled(proc: subprocess.Popen[bytes] | None, timeout_s: float = 300.0) -> None:
    """Wait for compile_in_background to finish (its failure only means compiling later)."""
    if proc is None:
        return
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
