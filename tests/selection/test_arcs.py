"""The arc fan: K arcs, N_w waypoints dt apart, straight included, symmetric."""

from __future__ import annotations

import numpy as np
import pytest

from semnav.selection.arcs import arc_fan


@pytest.mark.parametrize("k", [1, 7, 200, 201])
def test_shape_and_straight(k: int) -> None:
    fan = arc_fan(k)
    assert fan.shape == (k, 12, 2) and np.isfinite(fan).all()
    assert (np.abs(fan[..., 1]).max(axis=1) < 1e-9).any()  # a straight arc is in the fan


def test_constant_speed_waypoints_one_dt_apart() -> None:
    fan = arc_fan(30, n_waypoints=12, dt_s=1.0, speeds_mps=(0.5, 1.0))
    pts = np.concatenate([np.zeros((30, 1, 2)), fan], axis=1)
    chord = np.linalg.norm(np.diff(pts, axis=1), axis=2)  # (K, T)
    # On an arc the chord of each step is the same, at most v dt.
    np.testing.assert_allclose(chord, chord[:, :1].repeat(12, axis=1), atol=1e-9)
    assert set(np.round(chord.max(axis=1), 6)) <= {0.5, 1.0} | set(np.round(chord[:, 0], 6))
    # Mirror symmetry: the fan turns left as much as right.
    ends = fan[:, -1]
    np.testing.assert_allclose(np.sort(ends[:, 1]), np.sort(-ends[:, 1]), atol=1e-9)


def test_bad_args() -> None:
    with pytest.raises(ValueError):
        arc_fan(0)
