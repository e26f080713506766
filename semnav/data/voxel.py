"""Voxel-grid downsampling of a point cloud to exactly N_p points (Sec. III-A: 3 x 2,560 points).

Used by the data generator and by the runtime's observation processing, so the network sees the
same kind of cloud in training and on the robot. The per-point passes are compiled (numba,
semnav.jit); the one sort is numpy's (vectorised) sort of packed int64 keys.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from semnav.jit import njit

_MIX1, _MIX2, _GOLDEN = (
    np.uint64(0xBF58476D1CE4E5B9),
    np.uint64(0x94D049BB133111EB),
    np.uint64(0x9E3779B97F4A7C15),
)
_S30, _S27, _S31, _S32 = np.uint64(30), np.uint64(27), np.uint64(31), np.uint64(32)
_TIE_BITS = 20  # random tie-break per point [bits]
_SUBSET_STREAM = np.uint64(0x5DEECE66D)  # seed offset: the subset draw is independent of the ties


@njit
def _mix(seed: np.uint64, i: int) -> np.uint64:
    """SplitMix64 of (seed, i): the i-th value of a counter-based random stream."""
    z = seed + np.uint64(i + 1) * _GOLDEN
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    return z ^ (z >> _S31)


@njit
def _tie(seed: np.uint64, i: int) -> np.uint64:
    """The random tie-break of row i: the top `_TIE_BITS` bits of its stream value."""
    return _mix(seed, i) >> np.uint64(64 - _TIE_BITS)


@njit
def _below(seed: np.uint64, i: int, n: int) -> int:
    """A uniform integer in [0, n) from stream position i (n < 2**32; multiply-shift)."""
    return int(((_mix(seed, i) >> _S32) * np.uint64(n)) >> _S32)


@njit
def _valid_rows(
    points: NDArray[np.floating], voxel_m: float, max_r2: float
) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """Rows of the valid points (finite, within range), and the (2, 3) min / max voxel cell
    floor(p / voxel_m) over them."""
    n, c = points.shape
    rows = np.empty(n, np.int64)
    inv = 1.0 / voxel_m  # a multiply, not a division, per coordinate
    lx = ly = lz = np.inf  # scalars, not an array: they stay in registers
    hx = hy = hz = -np.inf
    nv = 0
    for i in range(n):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        ok = np.isfinite(x) and np.isfinite(y) and x * x + y * y <= max_r2
        for k in range(2, c):
            ok &= np.isfinite(points[i, k])
        if not ok:
            continue
        rows[nv] = i
        nv += 1
        fx, fy, fz = np.floor(x * inv), np.floor(y * inv), np.floor(z * inv)
        lx, hx = min(lx, fx), max(hx, fx)
        ly, hy = min(ly, fy), max(hy, fy)
        lz, hz = min(lz, fz), max(hz, fz)
    lohi = np.array([[lx, ly, lz], [hx, hy, hz]])
    return rows[:nv], lohi


@njit
def _packed(
    points: NDArray[np.floating],
    rows: NDArray[np.int64],
    voxel_m: float,
    lo: NDArray[np.float64],
    dims: NDArray[np.int64],
    idx_bits: int,
    seed: np.uint64,
) -> NDArray[np.int64]:
    """(voxel key, random tie, row) packed in one int64 per valid row, sorting by voxel then tie."""
    out = np.empty(rows.size, np.int64)
    tie_shift = np.uint64(idx_bits)
    key_shift = np.uint64(idx_bits + _TIE_BITS)
    inv = 1.0 / voxel_m  # as in _valid_rows, so the cells agree
    lx, ly, lz = lo[0], lo[1], lo[2]
    dy, dz = dims[1], dims[2]
    for t in range(rows.size):
        i = rows[t]
        cx = int(np.floor(points[i, 0] * inv) - lx)
        cy = int(np.floor(points[i, 1] * inv) - ly)
        cz = int(np.floor(points[i, 2] * inv) - lz)
        key = (cx * dy + cy) * dz + cz
        out[t] = (np.uint64(key) << key_shift) | (_tie(seed, i) << tie_shift) | np.uint64(i)
    return out


@njit
def _ties(rows: NDArray[np.int64], seed: np.uint64) -> NDArray[np.uint64]:
    """The random tie of each row, as `_packed` draws it (for the unpacked path)."""
    out = np.empty(rows.size, np.uint64)
    for t in range(rows.size):
        out[t] = _tie(seed, rows[t])
    return out


@njit
def _first_of_runs(sorted_packed: NDArray[np.int64], idx_bits: int) -> NDArray[np.int64]:
    """The row of the first (lowest tie) entry of each voxel run, in voxel order."""
    key_shift = idx_bits + _TIE_BITS
    mask = (1 << idx_bits) - 1
    out = np.empty(sorted_packed.size, np.int64)
    nv, prev = 0, -1
    for v in sorted_packed:
        key = v >> key_shift
        if nv == 0 or key != prev:
            out[nv] = v & mask
            nv += 1
            prev = key
    return out[:nv]


@njit
def _choose(reps: NDArray[np.int64], n_points: int, seed: np.uint64) -> NDArray[np.int64]:
    """n_points of reps: a uniform random subset (partial Fisher-Yates) when there are enough,
    else all of them plus random repeats."""
    n_vox = reps.size
    if n_vox >= n_points:
        a = reps.copy()
        for i in range(n_points):
            j = i + _below(seed, i, n_vox - i)
            a[i], a[j] = a[j], a[i]
        return a[:n_points]
    out = np.empty(n_points, np.int64)
    out[:n_vox] = reps
    for i in range(n_vox, n_points):
        out[i] = reps[_below(seed, i, n_vox)]
    return out


def voxel_indices(
    points: NDArray[np.floating],
    voxel_m: float,
    n_points: int,
    rng: np.random.Generator,
    max_range_m: float | None = None,
) -> tuple[NDArray[np.int64], int]:
    """Indices of exactly `n_points` rows of `points` (N, >=3): one random point per occupied voxel.

    Non-finite rows and rows farther than `max_range_m` (horizontal distance) are dropped first.
    With more occupied voxels than `n_points`, a random subset of voxels is kept; with fewer, voxel
    representatives are repeated at random to pad (a PointNet max-pool is blind to duplicates).
    All the randomness comes from one 64-bit seed drawn from `rng` (a counter-based stream, so the
    compiled passes need no generator state): the same `rng` state gives the same indices.

    Returns:
        (indices (n_points,), n_voxels). indices are all -1 when no valid point is left.
    """
    if points.ndim != 2 or points.shape[1] < 3:
        raise ValueError(f"points: expected shape (N, >=3), got {points.shape}")
    if voxel_m <= 0 or n_points <= 0:
        raise ValueError(f"voxel_m and n_points must be positive (got {voxel_m}, {n_points})")
    seed = np.uint64(rng.integers(0, 1 << 63, dtype=np.uint64))
    pts = np.ascontiguousarray(points)
    max_r2 = np.inf if max_range_m is None else float(max_range_m) ** 2
    rows, lohi = _valid_rows(pts, float(voxel_m), max_r2)
    if rows.size == 0:
        return np.full(n_points, -1, dtype=np.int64), 0
    with np.errstate(over="ignore"):  # a wild cloud's cells may overflow to inf: the unpacked path
        spans = lohi[1] - lohi[0] + 1.0  # (3,) cells per axis, as floats
        n_cells = float(np.prod(spans))
    idx_bits = max(1, (pts.shape[0] - 1).bit_length())
    key_bits = (int(n_cells) - 1).bit_length() if n_cells < 2.0**53 else 64
    if key_bits + _TIE_BITS + idx_bits <= 63:
        # One value sort of the packed int64s: numpy's vectorised np.sort is several times faster
        # than an argsort of the keys.
        packed = _packed(pts, rows, float(voxel_m), lohi[0], spans.astype(np.int64), idx_bits, seed)
        packed.sort()
        reps = _first_of_runs(packed, idx_bits)  # (V,) one row per voxel
    else:  # coordinates too spread out to pack: sort by the float cells, then the tie
        c = np.floor(pts[rows, :3].astype(np.float64) * (1.0 / voxel_m))  # as the kernels: in float64
        tie = _ties(rows, seed)
        order = np.lexsort((tie, c[:, 2], c[:, 1], c[:, 0]))
        cs = c[order]
        first = np.flatnonzero(np.r_[True, (cs[1:] != cs[:-1]).any(axis=1)])
        reps = rows[order[first]]
    return _choose(reps, n_points, seed ^ _SUBSET_STREAM), int(reps.size)


def voxelise(
    points: NDArray[np.floating],
    voxel_m: float,
    n_points: int,
    rng: np.random.Generator,
    max_range_m: float | None = None,
) -> tuple[NDArray[np.float32], NDArray[np.int64]]:
    """(n_points, C) float32 voxelised cloud and the source row of each point (-1: empty cloud).

    An empty or all-invalid cloud gives zeros (and indices -1), never an exception.
    """
    idx, _ = voxel_indices(points, voxel_m, n_points, rng, max_range_m)
    if idx[0] < 0:
        return np.zeros((n_points, points.shape[1]), dtype=np.float32), idx
    return points[idx].astype(np.float32), idx
