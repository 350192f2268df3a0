"""A one-line notice when the compiled kernels are not cached yet, so that a fresh install's
first command says why it takes half a minute instead of looking stuck.

numba (`cache=True`) keeps each compiled kernel as `<module>.<function>-<line>.pyXY.nbi/.nbc`
in the package's `__pycache__`; none there means this machine compiles them now.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

__all__ = ["kernels_cached", "notice_if_compiling"]

#: what each command compiles on its first run (measured on a fresh clone, 2 cores)
_SECONDS = {"planner": 12, "sim": 18}


def kernels_cached(package: str) -> bool:
    """True when `package` (planner, sim) has compiled kernels in its cache."""
    spec = importlib.util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        return True
    folder = Path(next(iter(spec.submodule_search_locations))) / "__pycache__"
    return folder.is_dir() and any(folder.glob("*.nbi"))


def notice_if_compiling(*packages: str) -> None:
    """Print one line on stderr when some of `packages` will compile their kernels now."""
    cold = [p for p in packages if not kernels_cached(p)]
    if cold:
        seconds = sum(_SECONDS.get(p, 10) for p in cold)
        print(
            f"compiling the {' and '.join(cold)} kernels for this machine "
            f"(first run only, about {seconds} s)...",
            file=sys.stderr,
        )
