"""Eq. (vlm_costmap): argmax over classes, then the class cost."""

from __future__ import annotations

import numpy as np
import pytest

from semnav.selection.costmap import class_index_image, cost_image, flat_cost_image


@pytest.mark.parametrize("n_classes", [1, 2, 8, 300])
def test_matches_numpy_argmax(n_classes: int) -> None:
    rng = np.random.default_rng(n_classes)
    probs = rng.random((n_classes, 17, 23), dtype=np.float32)
    costs = rng.uniform(0, 4, n_classes)
    expected = costs.astype(np.float32)[np.argmax(probs, axis=0)]
    out = cost_image(probs, costs)
    assert out.dtype == np.float32 and out.shape == (17, 23)
    np.testing.assert_array_equal(out, expected)


def test_hand_built_two_regions_and_ties() -> None:
    probs = np.zeros((3, 2, 3), dtype=np.float32)
    probs[0, :, 0] = 0.9  # pavement wins column 0
    probs[1, :, 1] = 0.8  # grass wins column 1
    probs[2, :, 2] = 0.7  # sky wins column 2
    probs[:, 1, 2] = 0.5  # three-way tie: the first class, as np.argmax
    out = cost_image(probs, [0.0, 2.0, 4.0])
    np.testing.assert_array_equal(out, [[0.0, 2.0, 4.0], [0.0, 2.0, 0.0]])


def test_nan_never_wins() -> None:
    probs = np.array([[[np.nan, 0.1]], [[0.2, np.nan]], [[0.1, 0.05]]], dtype=np.float32)
    np.testing.assert_array_equal(class_index_image(probs), [[1, 0]])


def test_bad_shapes() -> None:
    with pytest.raises(ValueError, match=r"expected shape \(C, H, W\).*got \(4, 4\)"):
        cost_image(np.zeros((4, 4), np.float32), [0.0])
    with pytest.raises(ValueError, match=r"costs: expected shape \(2,\).*got \(3,\)"):
        cost_image(np.zeros((2, 4, 4), np.float32), [0.0, 1.0, 2.0])
    with pytest.raises(ValueError, match="finite"):
        cost_image(np.zeros((1, 4, 4), np.float32), [np.inf])


def test_flat() -> None:
    img = flat_cost_image((3, 5), 1.5)
    assert img.shape == (3, 5) and img.dtype == np.float32 and np.all(img == 1.5)
