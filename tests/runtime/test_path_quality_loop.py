"""Issue 25 in the runtime: a stuck turn drops its plan, routes over the goal input, and a route
that keeps the robot out of a dead end the single goal leads it into."""

from __future__ import annotations

import json

import numpy as np

from drivers.zenoh_control import parse_goal_request
from runtime.candidates import make_source
from runtime.clock import SimClock
from runtime.state import CandidateSet, make_board
from runtime.tasks.generator import GeneratorTask
from semnav.geometry import Pose2D
from semnav.harness.closedloop import run_episode
from semnav.messages import GoalPose
from semnav.selection.switching import PlanDecision, plan_from_candidate
from semnav.sim.classes import SimClass
from tests.runtime.helpers import fast_config
from tests.runtime.scenes import flat_world, paint
from tests.runtime.test_stuck import _obs


def _stuck_step(cfg) -> tuple:
    board = make_board(cfg, SimClock())
    gen = GeneratorTask(cfg, board, make_source(cfg))
    plan = plan_from_candidate(np.array([[1.0, 0.0], [2.0, 0.0]]), Pose2D(0, 0, 0), np.zeros(2), 1.0)
    board["plan"].write(plan)
    cands = CandidateSet(
        np.zeros((1, 2, 2)), np.ones(1, bool), np.full(1, -1), np.zeros(1), 0, Pose2D(0, 0, 0), 0.0, 0
    )
    obs = _obs(0.0, 0.3)
    gen._anchor = (0.0, (0.0, 0.0))  # no progress since t = 0
    gen.publish((cands, PlanDecision(plan, False, 1.0, 1.0), obs, None), cfg.recovery.stuck_s + 1.0)
    return board, gen, plan


def test_a_stuck_turn_drops_the_plan_with_the_option_and_keeps_it_without() -> None:
    board, gen, plan = _stuck_step(fast_config())
    assert gen.recoveries == 1 and board["plan"].value is plan  # today: followed again after the turn
    board, gen, _ = _stuck_step(fast_config("recovery.stuck_drops_plan=true"))
    assert gen.recoveries == 1 and board["plan"].value is None and gen.stuck_drops == 1
    assert board["recovery"].value is not None


def test_a_route_over_the_goal_input_and_bad_routes_refused_with_a_reason() -> None:
    goal, errs = parse_goal_request(json.dumps({"route": [[0, 0], [10, 0], [10, 10]]}).encode())
    assert errs == [] and isinstance(goal, GoalPose)
    assert (goal.x_m, goal.y_m) == (10.0, 10.0) and goal.route == ((0, 0), (10, 0), (10, 10))
    for bad, why in [
        ({"route": [[0, 0]]}, "1 points"),
        ({"route": [[0, 0], [0, 0], [3, 0]]}, "apart (at least"),
        ({"route": [[0, 0], [900, 0]]}, "apart (at most"),
        ({"route": [[0, 0], ["a", 0]]}, "number pairs"),
        ({"route": [[0, 0], [1, 0]], "frame": "map"}, "only 'odom'"),
    ]:
        g, errs = parse_goal_request(json.dumps(bad).encode())
        assert g is None and errs and why in errs[0], (bad, errs)
    g, errs = parse_goal_request(b'{"route": [[0, 0], [NaN, 1]]}')
    assert g is None and errs, errs


def dead_end_world():
    """Pavement, and a cup of walls open toward the robot on the straight line to the goal."""
    w = flat_world(60.0, 44.0, SimClass.PAVEMENT)
    paint(w, 30.0, 31.0, 10.0, 34.0, SimClass.WALL, 1.2)  # the back of the cup
    paint(w, 16.0, 31.0, 10.0, 10.5, SimClass.WALL, 1.2)  # its sides
    paint(w, 16.0, 31.0, 33.5, 34.0, SimClass.WALL, 1.2)
    start, goal = (6.0, 22.0, 0.0), (52.0, 22.0)
    # Round the cup's north side.
    route = [(6.0, 22.0), (12.0, 30.0), (14.0, 39.0), (33.0, 39.0), (40.0, 30.0), goal]
    return w, start, goal, route


def _in_cup(path_xy: np.ndarray) -> bool:
    x, y = path_xy[:, 0], path_xy[:, 1]
    return bool(((x > 22.0) & (x < 30.0) & (y > 11.0) & (y < 33.0)).any())


def test_a_route_keeps_out_of_the_dead_end_the_single_goal_walks_into() -> None:
    world, start, goal, route = dead_end_world()
    cfg = fast_config()
    single = run_episode(cfg, world, start, goal, timeout_s=45.0)
    assert _in_cup(single.path[:, 1:]), "the single goal leads straight into the cup"
    routed = run_episode(cfg, world, start, goal, timeout_s=150.0, route_xy=route)
    assert routed.reached and routed.collisions == 0, routed.summary()
    assert not _in_cup(routed.path[:, 1:])
    assert routed.status["tasks"]["observation"]["route_m"] > 40.0
