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
  It shares its per-axis set-up (`axis_start`, also used by planner.leg_costs.plane_path) and
  the edge/corner rule (`beyond_blocked`) with the integer kernel.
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


@njit(cache=True, inline="always")
def axis_start(p: float, d: float, eps: float) -> tuple[int, int, float, float, int]:
    """Float traversal state of one axis for a segment from p (index coordinate) along d:
    (voxel, step, t of its first boundary crossing, t between crossings, dual). A moving axis
    starts in the voxel just behind p along the direction of travel; a still one (|d| < 1e-12)
    in p's voxel with dual = 1 when p lies within eps of a face plane (the voxel below it is
    returned: both sides of that plane are touched)."""
    if abs(d) < 1e-12:
        base = np.floor(p + 0.5)
        frac = p + 0.5 - base
        if frac < eps:
            return int(base) - 1, 0, np.inf, np.inf, 1
        return int(base), 0, np.inf, np.inf, 1 if frac > 1.0 - eps else 0
    s = 1 if d > 0 else -1
    i = int(np.floor(p - s * eps + 0.5))
    return i, s, (i + 0.5 * s - p) / d, 1.0 / abs(d), 0


@njit(cache=True, inline="always")
def beyond_blocked(
    occ: np.ndarray,
    x: int,
    y: int,
    z: int,
    sx: int,
    sy: int,
    sz: int,
    tied: int,
    dual: int,
    first: int,
) -> bool:
    """The edge/corner rule shared by the supercover kernels. ``tied`` and ``dual`` are axis bit
    masks (1 = x, 2 = y, 4 = z). True when a voxel offset by (sx, sy, sz) along a subset of the
    ``tied`` axes (the axes crossed at the same point: one for a face, two for an edge, three
    for a corner), and by +1 along any subset of the ``dual`` axes (still axes lying on a face
    plane), is blocked. Subsets are numbered ``first``..7: 1 skips the current voxel, 0
    includes it."""
    for sub in range(first, 8):
        if sub & ~tied:
            continue
        ox = sub & 1
        oy = (sub >> 1) & 1
        oz = (sub >> 2) & 1
        for dsub in range(8):
            if dsub & ~dual:
                continue
            ex = dsub & 1
            ey = (dsub >> 1) & 1
            ez = (dsub >> 2) & 1
            if blocked(occ, x + sx * ox + ex, y + sy * oy + ey, z + sz * oz + ez):
                return True
    return False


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
        elif beyond_blocked(occ, x, y, z, sx, sy, sz, mx | my << 1 | mz << 2, 0, 1):
            return False  # an edge or a corner: every voxel sharing it, beyond the current one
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
    ix, sx, tx, dtx, ux = axis_start(px, qx - px, eps)
    iy, sy, ty, dty, uy = axis_start(py, qy - py, eps)
    iz, sz, tz, dtz, uz = axis_start(pz, qz - pz, eps)
    dual = ux | uy << 1 | uz << 2  # still axes on a face plane: check both sides
    teps = 1e-9
    if beyond_blocked(occ, ix, iy, iz, 0, 0, 0, 0, dual, 0):  # the start voxel(s)
        return False
    while True:
        t = min(tx, min(ty, tz))
        if t > 1.0 + teps:
            break
        mx = 1 if tx <= t + teps else 0
        my = 1 if ty <= t + teps else 0
        mz = 1 if tz <= t + teps else 0
        if dual == 0 and mx + my + mz == 1:  # a face crossing (the common case): one voxel
            if blocked(occ, ix + sx * mx, iy + sy * my, iz + sz * mz):
                return False
        # else the voxels beyond each subset of the tied crossings (edges and corners), which
        # include the next current voxel(s)
        elif beyond_blocked(occ, ix, iy, iz, sx, sy, sz, mx | my << 1 | mz << 2, dual, 1):
            return False
        if mx:
            ix += sx
            tx += dtx
        if my:
            iy += sy
            ty += dty
        if mz:
            iz += sz
            tz += dtz
    return True


@njit(cache=True)
def segments_free_pairs(occ: np.ndarray, pts: np.ndarray, pairs: np.ndarray) -> np.ndarray:
    """segment_free for many pairs: pts (n, 3) float index coordinates, pairs (m, 2) -> (m,)."""
    out = np.zeros(pairs.shape[0], np.bool_)
    for r in range(pairs.shape[0]):
        i = pairs[r, 0]
        j = pairs[r, 1]
        out[r] = segment_free(occ, pts[i, 0], pts[i, 1], pts[i, 2], pts[j, 0], pts[j, 1], pts[j, 2])
    return out
