"""Hypothesis fuzzing of the compiled kernels (semnav.jit) with absurd inputs: NaN, +-Inf, huge and
tiny finite values, empty inputs, float32 and float64. They return well-formed results and raise
nothing, not even a numpy RuntimeWarning (the suite runs with -Werror); a non-finite waypoint
always collides; indices always point at a valid input row."""

from __future__ import annotations

import os

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from semnav.config.schema import CollisionConfig, ElevationConfig, UnknownPolicy
from semnav.data.voxel import voxel_indices
from semnav.selection.collision import collision_filter, footprint_max_map
from semnav.selection.elevation import build_elevation_map

FUZZ = settings(
    max_examples=int(os.environ.get("SEMNAV_FUZZ_EXAMPLES", "150")),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)
ODD = st.sampled_from([0.0, 1.0, -1.0, 1e-300, 1e300, -1e300, 1e18, 3e38, np.nan, np.inf, -np.inf])
VALUES = st.one_of(ODD, st.floats(-50, 50))


@FUZZ
@given(
    pts=arrays(np.float64, st.tuples(st.integers(0, 30), st.integers(3, 5)), elements=VALUES),
    f32=st.booleans(),
    max_range=st.sampled_from([None, 30.0]),
    seed=st.integers(0, 2**32 - 1),
)
def test_voxeliser_takes_any_cloud(pts: np.ndarray, f32: bool, max_range: float | None, seed: int) -> None:
    if f32:
        with np.errstate(over="ignore"):
            pts = pts.astype(np.float32)
    idx, n_vox = voxel_indices(pts, 0.15, 8, np.random.default_rng(seed), max_range)
    assert idx.shape == (8,) and idx.dtype == np.int64
    if n_vox == 0:
        assert (idx == -1).all()
    else:
        assert ((idx >= 0) & (idx < len(pts))).all()
        assert np.isfinite(pts[idx]).all()


FMAP = footprint_max_map(
    build_elevation_map(
        np.random.default_rng(0).normal(0, 3, (2000, 4)).astype(np.float32), ElevationConfig(), 0.8
    ),
    0.9,
)


@FUZZ
@given(
    trajs=arrays(np.float64, st.tuples(st.integers(0, 4), st.integers(1, 13), st.just(2)), elements=VALUES),
    mode=st.sampled_from(["free", "blocked", "blocked_beyond", "blocked_near"]),
)
def test_collision_filter_takes_any_trajectories(trajs: np.ndarray, mode: str) -> None:
    res = collision_filter(trajs, FMAP, CollisionConfig(unknown=UnknownPolicy(mode=mode)))  # type: ignore[arg-type]
    K, T, _ = trajs.shape
    assert res.feasible.shape == res.first_collision.shape == (K,)
    assert ((res.first_collision >= -1) & (res.first_collision < T)).all()
    assert (res.feasible == (res.first_collision == -1)).all()
    assert not res.feasible[~np.isfinite(trajs).all(axis=(1, 2))].any()
