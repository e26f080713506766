from __future__ import annotations

import numpy as np
import pytest

from semnav.data.voxel import voxel_indices, voxelise


def test_exactly_n_points_one_per_voxel() -> None:
    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.uniform(0, 10, (20000, 3)), rng.random((20000, 1))], axis=1).astype(np.float32)
    out, idx = voxelise(pts, 0.5, 2560, rng)
    assert out.shape == (2560, 4) and out.dtype == np.float32
    assert len(np.unique(idx)) == 2560  # 8000 voxels > 2560: no duplicates
    keys = np.floor(out[:, :3] / 0.5).astype(int)
    assert len(np.unique(keys, axis=0)) == 2560  # one point per voxel
    np.testing.assert_array_equal(out, pts[idx])


def test_pads_sparse_clouds_and_drops_bad_points() -> None:
    rng = np.random.default_rng(1)
    pts = np.array(
        [[0, 0, 0, 1], [0.01, 0, 0, 1], [5, 5, 0, 1], [np.nan, 0, 0, 1], [100, 0, 0, 1]], dtype=np.float32
    )
    idx, n_vox = voxel_indices(pts, 0.15, 16, rng, max_range_m=20.0)
    assert n_vox == 2 and idx.shape == (16,)
    assert set(idx.tolist()) <= {0, 1, 2}
    assert 2 in idx


def test_empty_cloud_gives_zeros() -> None:
    rng = np.random.default_rng(2)
    out, idx = voxelise(np.zeros((0, 4), np.float32), 0.15, 8, rng)
    assert out.shape == (8, 4) and not out.any() and (idx == -1).all()
    with pytest.raises(ValueError, match=r"expected shape \(N, >=3\)"):
        voxelise(np.zeros((5, 2)), 0.15, 8, rng)


def test_seeded() -> None:
    pts = np.random.default_rng(3).uniform(0, 5, (5000, 4))
    a = voxel_indices(pts, 0.2, 500, np.random.default_rng(9))[0]
    b = voxel_indices(pts, 0.2, 500, np.random.default_rng(9))[0]
    np.testing.assert_array_equal(a, b)


def test_representative_and_subset_are_uniformly_random() -> None:
    # Voxel A holds rows 0 and 1, voxel B row 2, voxels C..J rows 3..10: over many seeds each row
    # of A represents it about half the time, and each of the 10 voxels is kept about half the
    # time when 5 of them are drawn.
    pts = np.array([[0.01, 0, 0], [0.02, 0, 0]] + [[1.0 + k, 0, 0] for k in range(9)])
    picked_0 = kept = 0
    n_runs = 2000
    counts = np.zeros(len(pts))
    for seed in range(n_runs):
        idx, n_vox = voxel_indices(pts, 0.5, 5, np.random.default_rng(seed))
        assert n_vox == 10 and len(set(idx.tolist())) == 5 and not {0, 1} <= set(idx.tolist())
        counts[idx] += 1
        if 0 in idx or 1 in idx:
            kept += 1
            picked_0 += 0 in idx
    assert abs(picked_0 / kept - 0.5) < 0.05
    per_voxel = np.r_[counts[0] + counts[1], counts[2:]] / n_runs
    np.testing.assert_allclose(per_voxel, 0.5, atol=0.05)


def test_wildly_spread_cloud_takes_the_unpacked_path_with_the_same_result() -> None:
    # Cells spanning more than 63 bits cannot be packed with the tie and the row: the lexsort
    # fallback must still give one point per voxel, the same count as the packed path.
    rng = np.random.default_rng(5)
    pts = rng.uniform(0, 2, (3000, 3))
    wild = np.concatenate([pts, [[1e12, -1e12, 1e9]]])
    idx, n_vox = voxel_indices(wild, 0.1, 500, np.random.default_rng(0))
    _, n_tame = voxel_indices(pts, 0.1, 500, np.random.default_rng(0))
    assert n_vox == n_tame + 1
    cells = np.floor(wild[idx] / 0.1)
    assert len(np.unique(cells, axis=0)) == 500 == len(set(idx.tolist()))
