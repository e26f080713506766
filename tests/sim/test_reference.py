"""Today's camera and LiDAR against pinned references written before the speed work (within noise).

Regenerate with ``tests/sim/make_reference.py`` only when a change of the picture is intended.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.sim.make_reference import OUT, render_all


@pytest.fixture(scope="module")
def pair() -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    with np.load(OUT, allow_pickle=False) as z:
        ref = {k: z[k] for k in z.files}
    return ref, render_all()


@pytest.mark.parametrize("k", [0, 1])
def test_camera_matches_reference(pair: tuple, k: int) -> None:
    ref, new = pair
    cls_r, cls_n = ref[f"classes_{k}"], new[f"classes_{k}"]
    assert cls_n.shape == cls_r.shape
    assert (cls_r != cls_n).mean() < 0.005  # a few boundary pixels may flip
    d_r, d_n = ref[f"depth_{k}"].astype(np.float32), new[f"depth_{k}"].astype(np.float32)
    assert (np.isinf(d_r) != np.isinf(d_n)).mean() < 0.005
    both = np.isfinite(d_r) & np.isfinite(d_n)
    rel = np.abs(d_r[both] - d_n[both]) / np.maximum(d_r[both], 0.1)
    assert np.quantile(rel, 0.99) < 0.01
    rgb = np.abs(ref[f"rgb_{k}"].astype(np.int16) - new[f"rgb_{k}"].astype(np.int16))
    assert rgb.mean() < 1.0
    assert (rgb.max(axis=-1) > 8).mean() < 0.01


@pytest.mark.parametrize("k", [0, 1])
def test_lidar_matches_reference(pair: tuple, k: int) -> None:
    ref, new = pair
    m_r = np.unpackbits(ref[f"lidar_mask_{k}"]).astype(bool)
    m_n = np.unpackbits(new[f"lidar_mask_{k}"]).astype(bool)
    assert m_r.sum() > 10_000
    assert (m_r != m_n).mean() < 0.002
    # Per-ray values on the rays both return (points are in column-major ray order).
    both = m_r & m_n
    sel_r = both[m_r]
    sel_n = both[m_n]
    r_r = ref[f"lidar_range_{k}"].astype(np.float32)[sel_r]
    r_n = new[f"lidar_range_{k}"].astype(np.float32)[sel_n]
    assert np.quantile(np.abs(r_r - r_n), 0.99) < 0.05
    c_r, c_n = ref[f"lidar_class_{k}"][sel_r], new[f"lidar_class_{k}"][sel_n]
    assert (c_r != c_n).mean() < 0.005
