"""planner.los: the float and integer supercover kernels against an independent slab test of
the segment against every closed voxel box (faces, edges and corners count as touching)."""

from __future__ import annotations

import itertools

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.los import los_supercover, segment_free


def touches(p: np.ndarray, q: np.ndarray, c: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether the segment p-q meets the closed box [c - 1/2, c + 1/2]^3 (slab method)."""
    lo, hi = 0.0, 1.0
    for a in range(3):
        d = q[a] - p[a]
        if d == 0.0:
            if abs(p[a] - c[a]) > 0.5 + tol:
                return False
            continue
        t0, t1 = sorted(((c[a] - 0.5 - p[a]) / d, (c[a] + 0.5 - p[a]) / d))
        lo, hi = max(lo, t0), min(hi, t1)
    return lo <= hi + tol


def brute_free(occ: np.ndarray, p: np.ndarray, q: np.ndarray) -> bool:
    """No occupied or outside voxel touches the segment: every box near it is tested."""
    lo = np.floor(np.minimum(p, q)).astype(int) - 1
    hi = np.ceil(np.maximum(p, q)).astype(int) + 1
    for c in itertools.product(*(range(a, b + 1) for a, b in zip(lo, hi, strict=True))):
        cell = np.array(c)
        if not touches(p, q, cell.astype(float)):
            continue
        if (cell < 0).any() or (cell >= occ.shape).any() or occ[c]:
            return False
    return True


lattice = st.integers(-2, 30).map(lambda k: k / 4.0)  # quarter voxels: faces, edges, corners


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**31 - 1),
    density=st.floats(0.0, 0.3),
    p=st.tuples(lattice, lattice, lattice),
    q=st.tuples(lattice, lattice, lattice),
    still=st.sampled_from(["", "x", "y", "z", "xy", "xz", "yz"]),
)
def test_segment_free_matches_the_slab_test(
    seed: int, density: float, p: tuple, q: tuple, still: str
) -> None:
    rng = np.random.default_rng(seed)
    occ = rng.random((8, 8, 8)) < density
    pa, qa = np.array(p), np.array(q)
    for a in still:  # axes that do not move: the segment lies in a plane, maybe on a face
        qa["xyz".index(a)] = pa["xyz".index(a)]
    assert segment_free(occ, *pa, *qa) == brute_free(occ, pa, qa)


@settings(max_examples=200, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    density=st.floats(0.0, 0.4),
    a=st.tuples(*[st.integers(0, 6)] * 3),
    b=st.tuples(*[st.integers(0, 6)] * 3),
)
def test_integer_and_float_kernels_agree_on_voxel_centres(
    seed: int, density: float, a: tuple, b: tuple
) -> None:
    occ = np.random.default_rng(seed).random((7, 7, 7)) < density
    pa, pb = np.array(a, float), np.array(b, float)
    expected = brute_free(occ, pa, pb)
    assert los_supercover(occ, *a, *b) == expected
    assert segment_free(occ, *pa, *pb) == expected


def test_edge_and_corner_touches_block() -> None:
    occ = np.zeros((3, 3, 3), bool)
    occ[1, 0, 0] = True  # shares only an edge with the diagonal (0,0,0) -> (1,1,0)
    assert not segment_free(occ, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0)
    assert not los_supercover(occ, 0, 0, 0, 1, 1, 0)
    occ[:] = False
    occ[0, 1, 1] = True  # meets the space diagonal (0,0,0) -> (1,1,1) only at (0.5, 0.5, 0.5)
    assert not segment_free(occ, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0)
    assert not los_supercover(occ, 0, 0, 0, 1, 1, 1)
    occ[:] = False
    occ[1, 2, 1] = True  # a segment lying on the face plane y = 1.5 touches both sides
    assert not segment_free(occ, 0.0, 1.5, 1.0, 2.0, 1.5, 1.0)
    assert segment_free(occ, 0.0, 1.25, 1.0, 2.0, 1.25, 1.0)
