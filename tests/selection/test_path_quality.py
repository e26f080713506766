"""Issue 25, path quality: terrain placement, the ground cost memory, the switch margin, plans that
end, the progress scorer and routes."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semnav.camera import CameraModel
from semnav.config.schema import CameraConfig, ElevationConfig, LidarConfig, ScorerConfig, SelectionConfig
from semnav.geometry import Pose2D
from semnav.messages import GoalPose, MessageError, validate_goal
from semnav.route import RouteFollower, route_problems
from semnav.selection.elevation import build_elevation_map
from semnav.selection.ground_memory import GroundMemory
from semnav.selection.scoring import score_candidates
from semnav.selection.switching import plan_from_candidate, reevaluate, should_switch, switch_margin
from semnav.selection.terrain import Terrain

from .scenes import ground_cloud

CAM = CameraModel.from_config(CameraConfig())
SEL = SelectionConfig()
H, W = CAM.image_shape


def _ramp(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Flat to 4 m ahead, then rising 1 in 4 (14 deg)."""
    return np.where(x > 4.0, 0.25 * (x - 4.0), 0.0)


def _pavement_where_the_path_really_is(traj: np.ndarray, radius_px: float = 6.0) -> np.ndarray:
    """(H, W) cost image of a world on the ramp: grass (2), pavement (0) only round the true
    pixels of the path's waypoints (on the ramp's surface)."""
    z = _ramp(traj[:, 0], traj[:, 1])
    proj = CAM.project(np.column_stack([traj, z]))
    assert proj.valid.all()
    vv, uu = np.mgrid[0:H, 0:W]
    img = np.full((H, W), 2.0, np.float32)
    for u, v in proj.uv:
        img[np.hypot(uu - u, vv - v) <= radius_px] = 0.0
    return img


def _ramp_terrain() -> Terrain:
    # A tall robot's canopy cut (3 m) keeps the whole ramp; a lower one loses its far end to the
    # cut, and the plane fills it.
    emap = build_elevation_map(ground_cloud(_ramp), ElevationConfig(), 2.0, LidarConfig())
    return Terrain.of(emap, Pose2D(0.0, 0.0, 0.0))


def test_terrain_heights_follow_the_ramp_and_the_plane_fills_unknown_cells() -> None:
    t = _ramp_terrain()
    z = t.heights(np.array([[2.0, 0.0], [6.0, 1.0], [10.0, -2.0]]))
    np.testing.assert_allclose(z, [0.0, 0.5, 1.5], atol=0.06)
    # Off the map: the least-squares plane through the known ground, rising ahead.
    far = t.heights(np.array([[25.0, 0.0]]))
    assert far[0] > 2.0
    # In another pose's frame: the robot 2 m ahead sees the 6 m point at x = 4.
    np.testing.assert_allclose(t.heights(np.array([[4.0, 1.0]]), Pose2D(2.0, 0.0, 0.0)), [0.5], atol=0.06)


def test_waypoints_on_a_slope_read_the_cost_of_the_ground_they_lie_on() -> None:
    traj = np.column_stack([np.linspace(5.0, 12.0, 8), np.zeros(8)])  # on the ramp: z 0.25..2
    img = _pavement_where_the_path_really_is(traj)
    goal = np.array([30.0, 0.0])
    flat = score_candidates(traj[None], CAM, img, goal, SEL)
    on_terrain = score_candidates(traj[None], CAM, img, goal, SEL, terrain=_ramp_terrain())
    # z = 0 puts the far waypoints below the ramp's surface: their pixels fall on grass.
    assert (flat.semantic_terms[0] == 2.0).sum() >= 5, flat.semantic_terms
    np.testing.assert_array_equal(on_terrain.semantic_terms[0], 0.0)
    # The re-evaluation places the remaining waypoints alike.
    pose = Pose2D(0.0, 0.0, 0.0)
    plan = plan_from_candidate(traj, pose, on_terrain.semantic_terms[0], float(on_terrain.total[0]))
    ev_flat = reevaluate(plan, pose, CAM, img, goal, SEL)
    ev = reevaluate(plan, pose, CAM, img, goal, SEL, terrain=_ramp_terrain())
    assert (ev_flat.plan.terms == 2.0).sum() >= 5
    np.testing.assert_array_equal(ev.plan.terms, 0.0)


def test_ground_cost_memory_costs_seen_ground_out_of_view_and_c_out_the_rest() -> None:
    sel = SEL.model_copy(update={"ground_memory_s": 5.0, "out_of_image_cost": 2.0})
    mem = GroundMemory(CAM, sel)
    img = np.full((H, W), 0.0, np.float32)  # pavement everywhere the camera looks
    pose0 = Pose2D(0.0, 0.0, 0.0)
    mem.update(img, pose0, 0.0)
    # Turned 60 deg left at the same place: ground ahead of pose0 is now to the right, off the image
    # (the field of view is 90 deg), in front of the camera.
    pose1 = Pose2D(0.0, 0.0, math.pi / 3)
    ground = mem.update(np.full((H, W), 1.0, np.float32), pose1, 1.0)
    seen_before = pose1.to_base(np.array([[6.0, 0.0], [9.0, 0.5]]))  # pose0's forward ground
    never_seen = pose1.to_base(np.array([[-6.0, 0.0], [-9.0, 1.0]]))  # behind both views
    traj = np.stack([seen_before, never_seen])  # (2, 2, 2)
    goal = np.array([0.0, 30.0])
    paper = score_candidates(traj, CAM, img, goal, sel, frame=pose1)
    mem_sc = score_candidates(traj, CAM, img, goal, sel, frame=pose1, ground=ground)
    assert paper.pixels is not None and paper.pixels.outside_image[0].all()
    np.testing.assert_array_equal(paper.semantic_terms, 2.0)  # C_out for every unseen waypoint
    np.testing.assert_array_equal(mem_sc.semantic_terms[0], 0.0)  # remembered pavement
    np.testing.assert_array_equal(mem_sc.semantic_terms[1], 2.0)  # never seen: C_out
    # Seen, but behind the camera now (the way back): C_out, or turning back would look cheap.
    pose2 = Pose2D(0.0, 0.0, math.pi)
    way_back = pose2.to_base(np.array([[6.0, 0.0], [9.0, 0.5]]))[None]
    back = score_candidates(way_back, CAM, img, goal, sel, frame=pose2, ground=ground)
    assert back.pixels is not None and back.pixels.behind_camera.all()
    np.testing.assert_array_equal(back.semantic_terms, 2.0)
    # Expired after ground_memory_s.
    later = mem.update(np.full((H, W), 1.0, np.float32), pose1, 7.0)
    np.testing.assert_array_equal(np.isnan(later.lookup(seen_before, pose1)), True)


def test_relative_margin_holds_a_plan_against_small_gains_at_large_costs() -> None:
    paper = SEL  # epsilon 0.5
    rel = SEL.model_copy(update={"hysteresis_rel": 0.1})
    assert switch_margin(20.0, rel) == pytest.approx(2.5)
    assert should_switch(20.0, 19.0, paper)  # 5 % cheaper: the paper's rule switches
    assert not should_switch(20.0, 19.0, rel)
    assert should_switch(20.0, 17.0, rel)
    assert should_switch(None, 17.0, rel) and should_switch(math.inf, 17.0, rel)
    assert not should_switch(2.0, 1.4, rel)  # epsilon 0.5 + 0.2
    # `decide` scales the margin by the plan's semantic cost, not by the total (which holds
    # alpha_1 log(1 + d), ~20 at 150 m from the goal): 20 -> 19 with J(y') 2 switches.
    assert should_switch(20.0, 19.0, rel, scale=2.0)


def _straight_plan() -> tuple:
    traj = np.column_stack([np.arange(1.0, 7.0), np.zeros(6)])  # 1..6 m ahead
    pose = Pose2D(0.0, 0.0, 0.0)
    img = np.zeros((H, W), np.float32)
    plan = plan_from_candidate(traj, pose, np.zeros(6), 1.0)
    return plan, img


@pytest.mark.parametrize(
    ("x_robot", "radius", "ended"),
    [
        (5.7, 0.0, False),  # stalled 0.3 m short of the last waypoint: never finished before
        (5.7, 0.5, True),  # within the radius
        (5.1, 0.5, True),  # all but the last passed
        (4.9, 0.5, False),
        (6.0, 0.0, True),  # every waypoint passed
    ],
)
def test_a_plan_ends_at_its_end_or_nearly(x_robot: float, radius: float, ended: bool) -> None:
    plan, img = _straight_plan()
    sel = SEL.model_copy(update={"plan_finish_radius_m": radius})
    ev = reevaluate(plan, Pose2D(x_robot, 0.0, 0.0), CAM, img, (30.0, 0.0), sel)
    assert ev.plan.finished is ended


def test_progress_scorer_keeps_its_slope_200_m_from_the_goal() -> None:
    goal = np.array([200.0, 0.0])
    trajs = np.zeros((2, 4, 2))
    trajs[0, :, 0] = [1, 2, 3, 4]  # 4 m toward the goal
    trajs[1, :, 1] = [1, 2, 3, 4]  # 4 m sideways
    scorers = [ScorerConfig(name="goal"), ScorerConfig(name="progress")]
    sel = SEL.model_copy(update={"scorers": scorers, "alpha2": 0.0})
    sc = score_candidates(trajs, CAM, np.zeros((H, W), np.float32), goal, sel)
    gain_log = sc.cost("goal")[1] - sc.cost("goal")[0]
    gain_progress = sc.cost("progress")[1] - sc.cost("progress")[0]
    assert gain_log < 0.1  # alpha_1 log(1 + d) at 200 m: ~0.02 per metre
    assert gain_progress == pytest.approx(4.0 + (math.hypot(200.0, 4.0) - 200.0), abs=1e-9)
    assert sc.cost("progress")[0] == pytest.approx(-4.0)


def test_route_problems_one_line_each() -> None:
    assert route_problems([[0, 0], [10, 0], [20, 5]]) == []
    assert "points" in route_problems([[0, 0]])[0]
    assert "not finite" in route_problems([[0, 0], [math.nan, 1.0]])[0]
    assert "apart (at least" in route_problems([[0, 0], [0, 0], [5, 0]])[0]
    assert "apart (at most" in route_problems([[0, 0], [500, 0]])[0]
    assert "not the goal" in route_problems([[0, 0], [5, 0]], (6.0, 0.0))[0]
    assert "shape" in route_problems([1, 2, 3])[0]
    with pytest.raises(MessageError, match="route"):
        validate_goal(GoalPose(5.0, 0.0, "odom", ((0.0, 0.0), (0.0, 0.0), (5.0, 0.0))))
    g = GoalPose(20.0, 5.0, "odom", ((0.0, 0.0), (10.0, 0.0), (20.0, 5.0)))
    assert validate_goal(g) is g


def test_route_follower_moves_along_and_does_not_skip_a_fold() -> None:
    # Out 20 m east, back 20 m west 4 m north of it: a hairpin.
    r = RouteFollower([[0, 0], [20, 0], [20, 4], [0, 4]], lookahead_m=5.0)
    np.testing.assert_allclose(r.update((0.0, 0.5)), [5.0, 0.0])
    np.testing.assert_allclose(r.update((10.0, 1.9)), [15.0, 0.0])  # nearer the return leg: not taken
    np.testing.assert_allclose(r.update((19.0, 0.0)), [20.0, 4.0])
    np.testing.assert_allclose(r.update((15.0, 4.0)), [10.0, 4.0])
    np.testing.assert_allclose(r.update((10.0, 4.0)), [5.0, 4.0])
    np.testing.assert_allclose(r.update((1.0, 4.0)), [0.0, 4.0])  # the end, clamped


def test_visited_scorer_prices_ground_driven_over_a_while_ago() -> None:
    from semnav.selection.visited import VisitedMemory

    mem = VisitedMemory(cell_m=2.0, memory_s=600.0)
    # Into a dead end along +x to 20 m and back out to the start, 1 m/s.
    t = 0.0
    for x in [*np.arange(0.0, 20.0, 0.5), *np.arange(20.0, -0.1, -0.5)]:
        cells = mem.update(Pose2D(float(x), 0.0, 0.0), t)
        t += 0.5
    assert len(cells) == 11  # x = 0..20 m
    here = Pose2D(0.0, 0.0, math.pi / 2)  # back at the start, facing +y
    trajs = np.zeros((2, 6, 2))
    trajs[0] = here.to_base(np.column_stack([np.arange(3.0, 15.0, 2.0), np.zeros(6)]))  # back in
    trajs[1] = np.column_stack([np.arange(3.0, 15.0, 2.0), np.zeros(6)])  # somewhere new (+y)
    scorers = [ScorerConfig(name="goal"), ScorerConfig(name="visited", weight=2.0)]
    sel = SEL.model_copy(update={"scorers": scorers, "visited_min_age_s": 5.0})
    img = np.zeros((H, W), np.float32)
    goal = here.to_base(np.array([[40.0, 0.0]]))[0]  # the goal beyond the dead end's wall
    sc = score_candidates(trajs, CAM, img, goal, sel, frame=here, visited=cells)
    assert sc.cost("visited")[0] > 1.0 and sc.cost("visited")[1] == 0.0
    none = score_candidates(trajs, CAM, img, goal, sel, frame=here)
    assert none.total[0] < none.total[1]  # without the memory the dead end wins on the goal term
    assert sc.total[0] > sc.total[1]
    # The trail just driven (younger than visited_min_age_s) is not held against a candidate.
    young = sel.model_copy(update={"visited_min_age_s": 1e3})
    assert score_candidates(trajs, CAM, img, goal, young, frame=here, visited=cells).cost("visited")[0] == 0.0


def test_decide_holds_between_grass_plans_and_leaves_grass_for_pavement() -> None:
    from semnav.selection.scoring import Scores
    from semnav.selection.switching import decide

    pose = Pose2D(0.0, 0.0, 0.0)
    traj = np.column_stack([np.arange(2.0, 14.0), np.zeros(12)])
    grass = np.full((H, W), 2.0, np.float32)
    plan = plan_from_candidate(traj, pose, np.full(12, 2.0), 0.0)
    cur = reevaluate(plan, pose, CAM, grass, (30.0, 5.0), SEL)
    j_sem = cur.by_scorer["semantic"]
    assert j_sem > 6.0  # twelve grass waypoints

    def one(total: float, semantic: float) -> Scores:
        return Scores(np.array([total]), {"semantic": np.array([semantic])}, np.zeros((1, 12)))

    rel = SEL.model_copy(update={"hysteresis_rel": 0.25})
    other_grass = one(cur.cost - 1.0, j_sem - 1.0)  # 1 cheaper: a few pixels of noise on grass
    pavement = one(cur.cost - 1.0, 0.2)
    assert decide(cur, traj[None], other_grass, 0, pose, SEL).switched  # the paper's epsilon 0.5
    assert not decide(cur, traj[None], other_grass, 0, pose, rel).switched  # margin 0.5 + 0.25 x 5.5
    assert decide(cur, traj[None], pavement, 0, pose, rel).switched  # margin 0.5 + 0.25 x 0.2
