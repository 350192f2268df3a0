"""Label placement without overlaps for the route figure (a greedy declutter).

Each label is a box of known size in display pixels anchored at its point; eight positions
around the point are tried in a fixed order (upper right first, as a map reader expects), and
the first that overlaps neither a placed label nor any point marker is kept. A label with no
free position is left out: the figure says how many were.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

#: (dx, dy) unit offsets of the label box's anchor corner around its point, in order of choice
_POSITIONS = ((1, 1), (1, -1), (-1, 1), (-1, -1), (1, 0), (-1, 0), (0, 1), (0, -1))


def place_labels(
    points_px: npt.ArrayLike,
    sizes_px: npt.ArrayLike,
    *,
    gap_px: float = 4.0,
    marker_px: float = 4.0,
) -> list[tuple[float, float] | None]:
    """For each point (n, 2) and its label's (width, height) (n, 2), both in pixels, the label
    box's lower-left corner (x, y) or None when every position overlaps something."""
    pts = np.asarray(points_px, dtype=np.float64).reshape(-1, 2)
    sizes = np.asarray(sizes_px, dtype=np.float64).reshape(-1, 2)
    placed: list[tuple[float, float, float, float]] = []
    out: list[tuple[float, float] | None] = []
    cell = max(float(sizes.max(initial=1.0)), 2 * marker_px) * 2.0
    grid: dict[tuple[int, int], list[int]] = {}  # spatial hash of placed boxes
    markers: dict[tuple[int, int], list[int]] = {}
    for k, (x, y) in enumerate(pts):
        markers.setdefault((int(x // cell), int(y // cell)), []).append(k)

    def near(table: dict[tuple[int, int], list[int]], box: tuple[float, ...]) -> list[int]:
        x0, y0, x1, y1 = box
        found: list[int] = []
        for i in range(int(x0 // cell) - 1, int(x1 // cell) + 2):
            for j in range(int(y0 // cell) - 1, int(y1 // cell) + 2):
                found.extend(table.get((i, j), ()))
        return found

    for k, ((x, y), (w, h)) in enumerate(zip(pts, sizes, strict=True)):
        choice = None
        for dx, dy in _POSITIONS:
            x0 = x + (gap_px if dx > 0 else -gap_px - w if dx < 0 else -w / 2)
            y0 = y + (gap_px if dy > 0 else -gap_px - h if dy < 0 else -h / 2)
            box = (x0, y0, x0 + w, y0 + h)
            if any(_overlap(box, placed[i]) for i in near(grid, box)):
                continue
            hit = False
            for m in near(markers, box):
                if m == k:
                    continue  # its own marker: the gap keeps the box clear of it
                mx, my = pts[m]
                ring = (mx - marker_px, my - marker_px, mx + marker_px, my + marker_px)
                if _overlap(box, ring):
                    hit = True
                    break
            if hit:
                continue
            choice = box
            break
        if choice is None:
            out.append(None)
            continue
        placed.append(choice)
        key = (int(choice[0] // cell), int(choice[1] // cell))
        grid.setdefault(key, []).append(len(placed) - 1)
        out.append((choice[0], choice[1]))
    return out


def _overlap(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]
