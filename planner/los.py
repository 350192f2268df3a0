"""Line of sight through a voxel grid (compiled kernels).

Voxel (i, j, k) is the closed box [i - 1/2, i + 1/2] x [j - 1/2, j + 1/2] x [k - 1/2, k + 1/2] in
index coordinates, so voxel centres sit on integers. Three kernels:

* `los_supercover(occ, a, b)`: exact and conservative. The segment between the centres a and b
  is free only if no occupied voxel *touches* it, faces, edges and corners included. It is an
  Amanatides-Woo traversal done in integer arithmetic: at every boundary crossing the crossing
  parameters of the axes are compared exactly, and when two or three axes cross at the same
  point (the segment passes through an edge or a corner) every voxel sharing that edge or corner
  is checked.
* `segment_free(occ, p, q)`: the same for float end points (index coordinates), with ties
  resolved conservatively within a tiny tolerance. Used to re-attach exact target positions.
* `los_bresenham(occ, a, b)`: the paper's two-projection Bresenham (a 3-D Bresenham line with one
  voxel per step of the driving axis). Fast but NOT conservative: a diagonal step between two
  voxels that share only an edge skips the voxels on either side of that edge.

Cells outside the grid count as occupied. Kernels never write to the grid.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def blocked(occ: np.ndarray, x: int, y: int, z: int) -> bool:
    """True when (x, y, z) is outside the grid or occupied."""
    nx, ny, nz = occ.shape
    if x < 0 or y < 0 or z < 0 or x >= nx or y >= ny or z >= nz:
        return True
    return bool(occ[x, y, z])


@njit(cache=True)
def los_supercover(occ: np.ndarray, ax: int, ay: int, az: int, bx: int, by: int, bz: int) -> bool:
    """Exact conservative line of sight between the centres of voxels a and b."""
    if blocked(occ, ax, ay, az) or blocked(occ, bx, by, bz):
        return False
    dx = bx - ax
    dy = by - ay
    dz = bz - az
    sx = 1 if dx > 0 else -1
    sy = 1 if dy > 0 else -1
    sz = 1 if dz > 0 else -1
    nx_ = abs(dx)
    ny_ = abs(dy)
    nz_ = abs(dz)
    # Crossing number c of axis a happens at t = (2c + 1) / (2 n_a); compare fractions exactly.
    cx = 0
    cy = 0
    cz = 0
    x = ax
    y = ay
    z = az
    while cx < nx_ or cy < ny_ or cz < nz_:
        # Numerator / denominator of the next crossing of every axis (None -> t = +inf).
        bn = 0
        bd = 0  # bd == 0 means "no candidate yet"
        if cx < nx_:
            bn = 2 * cx + 1
            bd = 2 * nx_
        if cy < ny_:
            n = 2 * cy + 1
            d = 2 * ny_
            if bd == 0 or n * bd < bn * d:
                bn = n
                bd = d
        if cz < nz_:
            n = 2 * cz + 1
            d = 2 * nz_
            if bd == 0 or n * bd < bn * d:
                bn = n
                bd = d
        mx = 1 if (cx < nx_ and (2 * cx + 1) * bd == bn * 2 * nx_) else 0
        my = 1 if (cy < ny_ and (2 * cy + 1) * bd == bn * 2 * ny_) else 0
        mz = 1 if (cz < nz_ and (2 * cz + 1) * bd == bn * 2 * nz_) else 0
        if mx + my + mz == 1:  # a face crossing (the common case): one new voxel
            if blocked(occ, x + sx * mx, y + sy * my, z + sz * mz):
                return False
        else:  # an edge or a corner: every voxel sharing it, beyond the current one
            for sub in range(1, 8):
                ox = sub & 1
                oy = (sub >> 1) & 1
                oz = (sub >> 2) & 1
                if (ox and not mx) or (oy and not my) or (oz and not mz):
                    continue
                if blocked(occ, x + sx * ox, y + sy * oy, z + sz * oz):
                    return False
        x += sx * mx
        y += sy * my
        z += sz * mz
        cx += mx
        cy += my
        cz += mz
    return True


@njit(cache=True)
def los_bresenham(occ: np.ndarray, ax: int, ay: int, az: int, bx: int, by: int, bz: int) -> bool:
    """The paper's 3-D Bresenham line of sight (XY and XZ projections merged). Not conservative."""
    dx = abs(bx - ax)
    dy = abs(by - ay)
    dz = abs(bz - az)
    sx = 1 if bx > ax else -1
    sy = 1 if by > ay else -1
    sz = 1 if bz > az else -1
    x = ax
    y = ay
    z = az
    if blocked(occ, x, y, z):
        return False
    if dx >= dy and dx >= dz:
        e1 = 2 * dy - dx
        e2 = 2 * dz - dx
        for _ in range(dx):
            if e1 > 0:
                y += sy
                e1 -= 2 * dx
            if e2 > 0:
                z += sz
                e2 -= 2 * dx
            e1 += 2 * dy
            e2 += 2 * dz
            x += sx
            if blocked(occ, x, y, z):
                return False
    elif dy >= dx and dy >= dz:
        e1 = 2 * dx - dy
        e2 = 2 * dz - dy
        for _ in range(dy):
            if e1 > 0:
                x += sx
                e1 -= 2 * dy
            if e2 > 0:
                z += sz
                e2 -= 2 * dy
            e1 += 2 * dx
            e2 += 2 * dz
            y += sy
            if blocked(occ, x, y, z):
                return False
    else:
        e1 = 2 * dy - dz
        e2 = 2 * dx - dz
        for _ in range(dz):
            if e1 > 0:
                y += sy
                e1 -= 2 * dz
            if e2 > 0:
                x += sx
                e2 -= 2 * dz
            e1 += 2 * dy
            e2 += 2 * dx
            z += sz
            if blocked(occ, x, y, z):
                return False
    return True


@njit(cache=True)
def segment_free(
    occ: np.ndarray, px: float, py: float, pz: float, qx: float, qy: float, qz: float
) -> bool:
    """Conservative line of sight between two float points in index coordinates.

    A voxel counts as touched when the segment comes within `eps` (1e-7 voxel) of its box.
    """
    eps = 1e-7
    p = (px, py, pz)
    q = (qx, qy, qz)
    idx = np.zeros(3, np.int64)
    step = np.zeros(3, np.int64)
    tmax = np.full(3, np.inf)
    tdelta = np.full(3, np.inf)
    dual = np.zeros(3, np.int64)  # 1: a still axis lying on a face plane -> check both sides
    for a in range(3):
        d = q[a] - p[a]
        if abs(d) < 1e-12:
            base = np.floor(p[a] + 0.5)
            idx[a] = np.int64(base)
            frac = p[a] + 0.5 - base
            if frac < eps:
                idx[a] -= 1
                dual[a] = 1
            elif frac > 1.0 - eps:
                dual[a] = 1
            step[a] = 0
        else:
            s = 1 if d > 0 else -1
            step[a] = s
            # The voxel holding the point just behind p along the direction of travel.
            idx[a] = np.int64(np.floor(p[a] - s * eps + 0.5))
            boundary = idx[a] + 0.5 * s
            tmax[a] = (boundary - p[a]) / d
            tdelta[a] = 1.0 / abs(d)
    teps = 1e-9
    sub_max = 8
    while True:
        # Check the voxels at the current position, expanding the still axes on a face.
        for sub in range(sub_max):
            ox = sub & 1
            oy = (sub >> 1) & 1
            oz = (sub >> 2) & 1
            if (ox and not dual[0]) or (oy and not dual[1]) or (oz and not dual[2]):
                continue
            if blocked(occ, idx[0] + ox, idx[1] + oy, idx[2] + oz):
                return False
        t = min(tmax[0], min(tmax[1], tmax[2]))
        if t > 1.0 + teps:
            break
        tied = np.zeros(3, np.int64)
        for a in range(3):
            if tmax[a] <= t + teps:
                tied[a] = 1
        # Voxels beyond each subset of the tied crossings (edges and corners).
        for sub in range(1, 8):
            ox = sub & 1
            oy = (sub >> 1) & 1
            oz = (sub >> 2) & 1
            if (ox and not tied[0]) or (oy and not tied[1]) or (oz and not tied[2]):
                continue
            for dsub in range(8):
                ex = dsub & 1
                ey = (dsub >> 1) & 1
                ez = (dsub >> 2) & 1
                if (ex and not dual[0]) or (ey and not dual[1]) or (ez and not dual[2]):
                    continue
                if blocked(
                    occ,
                    idx[0] + step[0] * ox + ex,
                    idx[1] + step[1] * oy + ey,
                    idx[2] + step[2] * oz + ez,
                ):
                    return False
        for a in range(3):
            if tied[a]:
                idx[a] += step[a]
                tmax[a] += tdelta[a]
    return True


@njit(cache=True)
def los_pairs(occ: np.ndarray, idx: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """Supercover line of sight for many pairs: idx (n, 3) voxels, pairs (m, 2) -> (m,) bool."""
    out = np.zeros(pairs.shape[0], np.bool_)
    for r in range(pairs.shape[0]):
        i = pairs[r, 0]
        j = pairs[r, 1]
        out[r] = los_supercover(
            occ, idx[i, 0], idx[i, 1], idx[i, 2], idx[j, 0], idx[j, 1], idx[j, 2]
        )
    return out


@njit(cache=True)
def segments_free_pairs(occ: np.ndarray, pts: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """segment_free for many pairs: pts (n, 3) float index coordinates, pairs (m, 2) -> (m,)."""
    out = np.zeros(pairs.shape[0], np.bool_)
    for r in range(pairs.shape[0]):
        i = pairs[r, 0]
        j = pairs[r, 1]
        out[r] = segment_free(occ, pts[i, 0], pts[i, 1], pts[i, 2], pts[j, 0], pts[j, 1], pts[j, 2])
    return out
