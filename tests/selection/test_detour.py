"""The detour bound (semnav/selection/detour.py): J_goal pulls harder past the budget."""

from __future__ import annotations

import numpy as np

from semnav.config import load_config
from semnav.selection.detour import DetourGuard, selection_now
from semnav.selection.scoring import goal_cost


def test_engages_past_the_budget_and_releases_only_closer_than_ever() -> None:
    g = DetourGuard(budget_m=15.0)
    goal = ("odom", 100.0, 0.0)
    for d in (100.0, 90.0, 80.0, 85.0, 94.9):  # a 14.9 m detour: within the budget
        assert not g.update(goal, d)
    assert g.best_m == 80.0
    assert g.update(goal, 95.1)  # past it
    assert g.update(goal, 85.0) and g.update(goal, 80.5)  # on the way back: still pulling
    assert not g.update(goal, 79.9)  # closer than ever: released
    assert g.engagements == 1


def test_a_new_goal_starts_afresh_and_no_budget_is_the_paper() -> None:
    g = DetourGuard(budget_m=15.0)
    g.update(("odom", 100.0, 0.0), 20.0)
    assert not g.update(("odom", 0.0, 100.0), 90.0)  # another goal: 90 m is its first distance, no detour
    assert g.best_m == 90.0
    assert g.update(("odom", 3.0, 100.0), 120.0)  # moved 3 m: the same goal, 30 m past its best
    assert not g.update(("gps", 3.0, 100.0), 120.0)  # a goal of another kind: afresh
    paper = DetourGuard(budget_m=None)
    assert not any(paper.update(("odom", 100.0, 0.0), d) for d in (10.0, 500.0))


def test_during_a_detour_the_goal_term_prefers_heading_back_by_more() -> None:
    sel = load_config().selection
    assert sel.detour_budget_m is not None and sel.goal_horizon_m is None
    assert selection_now(sel, False) is sel
    on = selection_now(sel, True)
    assert on.goal_horizon_m == sel.detour_horizon_m
    # 100 m out: a candidate ending 8 m toward the goal against one ending 8 m away from it.
    trajs = np.array([[[4.0, 0.0], [8.0, 0.0]], [[-4.0, 0.0], [-8.0, 0.0]]])
    goal = np.array([100.0, 0.0])
    # alpha_1 log(109 / 93) + alpha_2 (heading away), then alpha_1 log(29 / 13) + alpha_2 (h = 20 m)
    for s, expect in ((sel, (0.8, 0.9)), (on, (3.3, 3.5))):
        j = goal_cost(trajs, goal, s.alpha1, s.alpha2, np.zeros(2), s.goal_horizon_m)
        assert expect[0] < j[1] - j[0] < expect[1], (s.goal_horizon_m, j)


def _observation_run(cfg, xs: list[float]) -> list[bool]:
    """The observation task's detour flag as the robot drives along x with the goal at (100, 0)."""
    from runtime.clock import SimClock
    from runtime.state import make_board
    from runtime.tasks.observation import ObservationTask
    from semnav.messages import GoalPose, Odometry

    clock = SimClock()
    board = make_board(cfg, clock)
    task = ObservationTask(cfg, board)
    board["goal"].write(GoalPose(100.0, 0.0))
    flags = []
    for k, x in enumerate(xs):
        t = 0.1 * (k + 1)
        clock.advance_to(t)
        board["odom"].write(Odometry(x, 0.0, 0.0, 1.0, 0.0, t))
        obs, _ = task.compute(task.snapshot(t), t)
        flags.append(obs.detour)
    return flags


def test_the_observation_task_flags_a_detour_past_the_budget() -> None:
    cfg = load_config()
    xs = [0.0, 10.0, 20.0, 10.0, 6.0, 4.0, 10.0, 21.0]  # best 80 m; 94, 96 m out; back past best
    assert _observation_run(cfg, xs) == [False, False, False, False, False, True, True, False]
    paper = load_config(sets=["selection.detour_budget_m=null"])
    assert not any(_observation_run(paper, xs))


def test_reaching_the_goal_starts_afresh() -> None:
    cfg = load_config()
    # best 80 m, then at the goal (reached), then 30 m out: a goal set again is not a detour.
    assert _observation_run(cfg, [20.0, 100.0 - cfg.goal.tolerance_m / 2, 70.0]) == [False, False, False]


def test_a_gps_goal_is_one_goal_while_its_odometry_position_moves_with_the_fixes() -> None:
    """The detour bound counts from the closest approach to a GPS goal, although the goal's
    odometry-frame position moves with every noisy fix."""
    from runtime.clock import SimClock
    from runtime.state import make_board
    from runtime.tasks.observation import ObservationTask
    from semnav.geometry import latlon_from_enu
    from semnav.messages import GpsFix, GpsGoal, Odometry

    cfg = load_config()
    clock = SimClock()
    board = make_board(cfg, clock)
    task = ObservationTask(cfg, board)
    lat0, lon0 = 52.0, 13.0
    board["gps_goal"].write(GpsGoal(*latlon_from_enu(100.0, 0.0, lat0, lon0)))
    rng = np.random.default_rng(0)
    xs = np.r_[np.linspace(0.0, 20.0, 41), np.linspace(20.0, 0.0, 41)]  # 80 m, back to 100 m out
    flags = []
    for k, x in enumerate(xs):
        t = 0.2 * (k + 1)
        clock.advance_to(t)
        e, n = rng.normal(0.0, 0.3, 2) + np.array([x, 0.0])
        board["gps"].write(GpsFix(*latlon_from_enu(float(e), float(n), lat0, lon0), 0.0, t))
        board["odom"].write(Odometry(float(x), 0.0, 0.0, 1.0, 0.0, t))
        obs, _ = task.compute(task.snapshot(t), t)
        flags.append(obs.detour)
    d = 100.0 - xs
    back = np.arange(len(xs)) >= 41  # the way back out
    assert not any(np.array(flags)[~back | (d < 94.0)])  # the approach, and back within the budget
    assert all(np.array(flags)[back & (d > 96.5)])  # 15 m past the closest, fixes' noise and all
