"""Sec. III-B.4: frozen costs of traversed waypoints, re-projection of the rest, hysteresis."""

from __future__ import annotations

import numpy as np
import pytest

from semnav.camera import CameraModel
from semnav.config.schema import CameraConfig, CollisionConfig, ElevationConfig, SelectionConfig
from semnav.geometry import Pose2D
from semnav.selection.collision import footprint_max_map
from semnav.selection.costmap import flat_cost_image
from semnav.selection.elevation import build_elevation_map
from semnav.selection.scoring import score_candidates, select
from semnav.selection.switching import (
    decide,
    plan_from_candidate,
    reevaluate,
    should_switch,
    traversed_count,
)

from .scenes import ground_cloud, straight, wall_cloud

CAM = CameraModel.from_config(CameraConfig())
SEL = SelectionConfig()  # epsilon = 0.5
GOAL_ODOM = np.array([30.0, 5.0])


@pytest.mark.parametrize(
    ("current", "new", "policy", "expected"),
    [
        (5.0, 4.6, "async", False),  # better, but by less than epsilon
        (5.0, 4.5, "async", False),  # exactly epsilon: strict inequality
        (5.0, 4.4, "async", True),
        (5.0, 6.0, "fixf", True),  # fixf always takes the new best
        (None, 9.0, "async", True),  # no plan yet
        (float("inf"), 9.0, "async", True),  # current plan collides
        (5.0, float("inf"), "fixf", False),
    ],
)
def test_hysteresis(current: float | None, new: float, policy: str, expected: bool) -> None:
    assert should_switch(current, new, SEL.model_copy(update={"policy": policy})) is expected


def _plan_at(pose: Pose2D, cost: float = 0.0):
    traj = straight(1.0)[0] + np.array([1.0, 0.0])  # x = 2..13 m ahead: all waypoints in view at the start
    img = flat_cost_image(CAM.image_shape, cost)
    scores = score_candidates(traj[None], CAM, img, pose.to_base(GOAL_ODOM), SEL)
    return plan_from_candidate(traj, pose, scores.semantic_terms[0], float(scores.total[0]), 0), scores


def test_frozen_costs_after_traversal_and_reprojection() -> None:
    pose0 = Pose2D(3.0, -2.0, 0.3)
    plan, _ = _plan_at(pose0, cost=0.5)
    np.testing.assert_allclose(plan.terms, 0.5)
    # The robot drives along the plan to just past its 3rd waypoint (x = 4 m in the old frame).
    pose1 = Pose2D(*pose0.to_odom([4.2, 0.0]), 0.3)
    assert traversed_count(plan, pose1) == 3
    ev = reevaluate(plan, pose1, CAM, flat_cost_image(CAM.image_shape, 1.5), GOAL_ODOM, SEL)
    assert ev.plan.n_traversed == 3
    np.testing.assert_allclose(ev.plan.terms[:3], 0.5)  # frozen
    # Re-projected from the new pose: the next waypoint is 0.8 m ahead, under the image's bottom edge
    # (1.25 m), so it costs as unseen; the rest read the new image.
    assert ev.plan.terms[3] == SEL.out_of_image_cost
    np.testing.assert_allclose(ev.plan.terms[4:], 1.5)
    w = 0.8 ** np.arange(1, 13)
    expected = 0.5 * w[:3].sum() + SEL.out_of_image_cost * w[3] + 1.5 * w[4:].sum()
    assert ev.by_scorer["semantic"] == pytest.approx(expected)
    # Goal cost is frame-invariant: the same plan end, the same goal.
    assert ev.by_scorer["goal"] == pytest.approx(_plan_at(pose0)[1].by_scorer["goal"][0])
    # Traversal never goes back, even if the robot reverses.
    assert traversed_count(ev.plan, pose0) == 3


def test_remaining_waypoint_behind_camera_is_costed_as_unseen() -> None:
    pose0 = Pose2D(0.0, 0.0, 0.0)
    plan, _ = _plan_at(pose0)
    # Turned around at the start: every waypoint is now behind the camera.
    ev = reevaluate(plan, Pose2D(0.0, 0.0, np.pi), CAM, flat_cost_image(CAM.image_shape), GOAL_ODOM, SEL)
    np.testing.assert_allclose(ev.plan.terms, SEL.out_of_image_cost)


def test_decide_switch_and_no_switch() -> None:
    pose = Pose2D(0.0, 0.0, 0.0)
    plan, _ = _plan_at(pose, cost=1.0)
    img = flat_cost_image(CAM.image_shape, 1.0)
    cur = reevaluate(plan, pose, CAM, img, GOAL_ODOM, SEL)
    # New candidates: one like the plan (same cost, no switch), then one towards the goal.
    same = plan.waypoints_odom[None]
    toward = straight(2.0, heading_rad=np.arctan2(5.0, 30.0)) + np.array([1.0, 0.0])
    for cands, expect_switch in [(same, False), (np.concatenate([same, toward]), True)]:
        scores = score_candidates(cands, CAM, img, GOAL_ODOM, SEL)
        best = select(scores.total, np.ones(len(cands), bool))
        d = decide(cur, cands, scores, best, pose, SEL)
        assert d.switched is expect_switch
        assert d.plan is not None
        if expect_switch:
            assert d.new_cost < cur.cost - SEL.hysteresis and d.plan.source_index == best
        else:
            assert d.plan is cur.plan
    # No feasible candidate: keep the executing plan.
    scores = score_candidates(same, CAM, img, GOAL_ODOM, SEL)
    assert decide(cur, same, scores, None, pose, SEL).plan is cur.plan


def test_plan_that_now_collides_is_replaced() -> None:
    pose = Pose2D(0.0, 0.0, 0.0)
    plan, _ = _plan_at(pose)
    cloud = np.concatenate([ground_cloud(), wall_cloud((6.0, 6.3), (-3.0, 3.0), 1.0)])
    fmap = footprint_max_map(build_elevation_map(cloud, ElevationConfig(), 0.8), 0.9)
    img = flat_cost_image(CAM.image_shape)
    cur = reevaluate(plan, pose, CAM, img, GOAL_ODOM, SEL, fmap=fmap, collision_cfg=CollisionConfig())
    assert not cur.feasible and cur.cost == float("inf")
    side = straight(1.0, heading_rad=0.6)
    scores = score_candidates(side, CAM, img, GOAL_ODOM, SEL)
    d = decide(cur, side, scores, 0, pose, SEL)
    assert d.switched and d.plan is not None and d.plan.source_index == 0
    # With no alternative, a colliding plan is dropped (the runtime turns in place).
    assert decide(cur, side, scores, None, pose, SEL).plan is None


def test_plan_shape_errors() -> None:
    with pytest.raises(ValueError, match=r"traj_base: expected shape \(T, 2\)"):
        plan_from_candidate(np.zeros(5), Pose2D(0, 0, 0), np.zeros(5), 0.0)
    with pytest.raises(ValueError, match=r"terms: expected shape \(12,\), got \(3,\)"):
        plan_from_candidate(np.zeros((12, 2)), Pose2D(0, 0, 0), np.zeros(3), 0.0)
