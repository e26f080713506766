"""Projection, J(y') with discount and occlusion mask, J_goal, scorer list, argmin selection."""

from __future__ import annotations

import numpy as np
import pytest

from semnav.camera import CameraModel
from semnav.config.schema import CameraConfig, ScorerConfig, SelectionConfig
from semnav.selection.costmap import cost_image, flat_cost_image
from semnav.selection.scoring import (
    discounted_sum,
    goal_cost,
    goal_within,
    place_on_ground,
    project_waypoints,
    sample_cost_image,
    score_candidates,
    select,
    semantic_terms,
)

from .scenes import straight

CAM = CameraModel.from_config(CameraConfig())
SEL = SelectionConfig()  # gamma 0.8, C_u 2, T_occ 2, out-of-image 2


def test_discount_is_gamma_to_the_j() -> None:
    T = 12
    onehot = np.eye(T)  # waypoint j (0-based) costs 1
    np.testing.assert_allclose(discounted_sum(onehot, 0.8), 0.8 ** np.arange(1, T + 1))
    np.testing.assert_allclose(discounted_sum(np.ones((1, T)), 0.5), [0.5 * (1 - 0.5**T) / 0.5])
    assert discounted_sum(np.ones((1, T)), 1.0)[0] == pytest.approx(T)


def test_occlusion_mask_replaces_obstacle_cost() -> None:
    # A wall (cost 3 > T_occ = 2) fills the image above row 250: the far waypoints of a straight path,
    # which lie on the ground behind it, project onto the wall's pixels.
    img = np.zeros((480, 640), np.float32)
    img[:250] = 3.0
    path = straight(1.0) + np.array(
        [1.0, 0.0]
    )  # x = 2 .. 13 m: all in view (the image's bottom edge is 1.25 m ahead)
    pix = project_waypoints(place_on_ground(path, None), CAM)
    assert pix.valid.all()
    behind_wall = pix.uv[0, :, 1] < 249.5
    assert 0 < behind_wall.sum() < 12  # the scene has both kinds
    terms = semantic_terms(sample_cost_image(img, pix, CAM.image_shape), SEL)[0]
    np.testing.assert_array_equal(terms[behind_wall], SEL.occlusion_cost)
    np.testing.assert_array_equal(terms[~behind_wall], 0.0)
    # Below the threshold the cost itself counts: grass (2 = T_occ) is not masked.
    img[:250] = 2.0
    terms = semantic_terms(
        sample_cost_image(img, pix, CAM.image_shape), SEL.model_copy(update={"occlusion_cost": 9.0})
    )[0]
    np.testing.assert_array_equal(terms[behind_wall], 2.0)


def test_waypoint_behind_camera_and_off_image_get_their_own_cost() -> None:
    sel = SEL.model_copy(update={"out_of_image_cost": 5.0})
    back = straight(1.0, n=3, heading_rad=np.pi)  # behind the robot
    side = np.array([[[2.0, 30.0], [2.0, 40.0], [3.0, 0.0]]])  # far left: off the image; then ahead
    pix = project_waypoints(place_on_ground(np.concatenate([back, side]), None), CAM)
    assert pix.behind_camera[0].all() and not pix.valid[0].any()
    np.testing.assert_array_equal(pix.outside_image[1], [True, True, False])
    terms = semantic_terms(
        sample_cost_image(flat_cost_image(CAM.image_shape, 1.0), pix, CAM.image_shape), sel
    )
    np.testing.assert_array_equal(terms, [[5.0, 5.0, 5.0], [5.0, 5.0, 1.0]])


def test_cost_image_at_another_resolution() -> None:
    probs = np.zeros((2, 44, 44), np.float32)
    probs[0] = 1.0
    probs[1, :, 22:] = 2.0  # right half of the image is class 1
    small = cost_image(probs, [0.0, 1.5])
    pts = CAM.center_robot + 5.0 * CAM.pixel_rays(np.array([[100.0, 300.0], [600.0, 300.0]]))
    pix = project_waypoints(pts[None], CAM)
    np.testing.assert_allclose(sample_cost_image(small, pix, CAM.image_shape), [[0.0, 1.5]])


def test_goal_cost_terms() -> None:
    goal = np.array([10.0, 0.0])
    on_goal = np.array([[[5.0, 0.0], [10.0, 0.0]]])
    short = np.array([[[3.5, 0.0], [7.0, 0.0]]])  # 3 m short, heading at the goal
    across = np.array([[[7.0, -3.0], [7.0, 0.0]]])  # 3 m short, heading 90 deg off
    j = goal_cost(np.concatenate([on_goal, short, across]), goal, alpha1=2.0, alpha2=0.2)
    np.testing.assert_allclose(j, [0.0, 2.0 * np.log(4.0), 2.0 * np.log(4.0) + 0.2 * 0.5])


def test_goal_horizon_measures_to_a_point_toward_a_far_goal() -> None:
    far = np.array([80.0, 60.0])  # 100 m away
    np.testing.assert_allclose(goal_within(far, 20.0), [16.0, 12.0])
    np.testing.assert_allclose(goal_within(far, None), far)
    np.testing.assert_allclose(goal_within(np.array([3.0, 4.0]), 20.0), [3.0, 4.0])  # nearer: the goal
    # 100 m away, 10 m toward the goal against 10 m across: the goal term's gap grows with a horizon
    trajs = np.concatenate([straight(1.0, heading_rad=np.arctan2(60, 80)), straight(1.0, heading_rad=-0.6)])
    gaps = []
    for h in (None, 20.0):
        sel = SEL.model_copy(update={"goal_horizon_m": h})
        j = score_candidates(trajs, CAM, flat_cost_image(CAM.image_shape, 1.0), far, sel).by_scorer["goal"]
        assert j[0] < j[1]
        gaps.append(j[1] - j[0])
    assert gaps[1] > 3 * gaps[0]


def test_scorer_list_weights_add_into_one_array() -> None:
    trajs = np.concatenate([straight(1.0), straight(1.0, heading_rad=0.4)])
    flat = flat_cost_image(CAM.image_shape, 1.0)
    goal = np.array([12.0, 0.0])
    base = score_candidates(trajs, CAM, flat, goal, SEL)
    assert set(base.by_scorer) == {"semantic", "goal"}
    np.testing.assert_allclose(base.total, base.by_scorer["semantic"] + base.by_scorer["goal"])
    weighted = SEL.model_copy(
        update={
            "scorers": [ScorerConfig(name="goal", weight=3.0), ScorerConfig(name="smoothness", weight=0.5)]
        }
    )
    s = score_candidates(trajs, CAM, flat, goal, weighted)
    np.testing.assert_allclose(s.total, 3.0 * base.by_scorer["goal"] + 0.5 * s.by_scorer["smoothness"])
    np.testing.assert_allclose(
        s.by_scorer["smoothness"], [0.0, 0.4 / np.pi]
    )  # one turn of 0.4 rad from the robot's heading
    assert select(base.total, [True, True]) == 0  # straight at the goal is cheaper


def test_select_feasible_argmin() -> None:
    assert select([3.0, 1.0, 2.0], [True, False, True]) == 2
    assert select([3.0, 1.0], [False, False]) is None
    assert select([np.nan, 5.0], [True, True]) == 1
    with pytest.raises(ValueError, match="equal shapes"):
        select([1.0, 2.0], [True])


def test_score_candidates_bad_input() -> None:
    flat = flat_cost_image(CAM.image_shape)
    with pytest.raises(ValueError, match=r"expected shape \(K, T, 2\).*got \(12, 2\)"):
        score_candidates(np.zeros((12, 2)), CAM, flat, [1.0, 0.0], SEL)
    with pytest.raises(ValueError, match="goal_xy"):
        score_candidates(straight(), CAM, flat, [np.nan, 0.0], SEL)
    with pytest.raises(ValueError, match=r"cost_img: expected shape \(H, W\)"):
        score_candidates(straight(), CAM, np.zeros((2, 3, 4)), [1.0, 0.0], SEL)
