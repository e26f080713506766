"""Voxel-grid downsampling of a point cloud to exactly N_p points (Sec. III-A: 3 x 2,560 points).

Used by the data generator and by the runtime's observation processing, so the network sees the
same kind of cloud in training and on the robot.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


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

    Returns:
        (indices (n_points,), n_voxels). indices are all -1 when no valid point is left.
    """
    if points.ndim != 2 or points.shape[1] < 3:
        raise ValueError(f"points: expected shape (N, >=3), got {points.shape}")
    if voxel_m <= 0 or n_points <= 0:
        raise ValueError(f"voxel_m and n_points must be positive (got {voxel_m}, {n_points})")
    # Column by column: 1-D passes are much cheaper than axis reductions over (N, 3) rows.
    ok = np.isfinite(points[:, 0])
    for c in range(1, points.shape[1]):
        ok &= np.isfinite(points[:, c])
    if max_range_m is not None:
        ok &= points[:, 0] ** 2 + points[:, 1] ** 2 <= max_range_m**2
    valid = np.flatnonzero(ok)
    if valid.size == 0:
        return np.full(n_points, -1, dtype=np.int64), 0
    every = valid.size == points.shape[0]  # the usual case: no row dropped, no gather needed
    q, dims = [], []
    for c in range(3):
        fc = np.floor((points[:, c] if every else points[valid, c]) / voxel_m)
        lo = fc.min()
        span = int(fc.max() - lo) + 1
        # int32 cell indices (cheaper passes) unless a wild cloud spans more cells than that holds
        q.append((fc - lo).astype(np.int32 if span < (1 << 30) else np.int64))
        dims.append(span)
    keys = (q[0].astype(np.int64) * dims[1] + q[1]) * dims[2] + q[2]
    # Random representative per voxel: sort by (voxel, random tie-break), keep each run's first.
    n = keys.size
    key_bits = (dims[0] * dims[1] * dims[2] - 1).bit_length()
    idx_bits = max(1, (n - 1).bit_length())
    if key_bits + 20 + idx_bits <= 63:
        # One value sort of (voxel key, 20-bit random tie, row) packed in an int64: numpy's
        # vectorised np.sort is ~5x faster than argsort on the same keys, and the row comes back
        # from the low bits.
        packed = (keys << (20 + idx_bits)) | (rng.integers(0, 1 << 20, n) << idx_bits) | np.arange(n)
        packed.sort()
        ks = packed >> (20 + idx_bits)
        order = packed & ((1 << idx_bits) - 1)
    else:
        order = np.lexsort((rng.random(n), keys))
        ks = keys[order]
    first = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    reps = valid[order[first]]  # (V,) one point index per voxel
    n_vox = int(reps.size)
    if n_vox >= n_points:
        chosen = reps[rng.choice(n_vox, size=n_points, replace=False)]
    else:
        chosen = np.concatenate([reps, reps[rng.integers(0, n_vox, size=n_points - n_vox)]])
    return chosen.astype(np.int64), n_vox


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
