"""Closed-loop runs of the whole runtime in small simulated worlds, under the simulated clock.

The runtime tasks (observation, segmentation with the oracle, generator, re-evaluation, DWA,
safety gate) drive the simulated robot; the assertions are on the robot's true path.
"""

from __future__ import annotations

import math

import numpy as np

from semnav.harness.closedloop import ClosedLoop, run_episode
from semnav.sim.classes import SimClass
from tests.runtime.helpers import fast_config
from tests.runtime.scenes import (
    box_world,
    class_fraction,
    hole_world,
    obstacle_world,
    open_front,
    pavement_vs_grass_world,
)


def test_reaches_goal_40m_away_around_an_obstacle() -> None:
    world, start, goal = obstacle_world()
    r = run_episode(fast_config(), world, start, goal, timeout_s=120.0)
    assert r.reached, r.summary()
    assert r.collisions == 0
    xy = r.path[:, 1:]
    # The wall spans y in [11, 19] at x in [20, 21]: the robot went round it, not through it.
    at_wall = (xy[:, 0] > 19.5) & (xy[:, 0] < 21.5)
    assert at_wall.any() and np.all(np.abs(xy[at_wall, 1] - 15.0) > 4.0)
    assert r.path_length_m < 1.5 * 40.0


def test_goes_round_a_hole_it_drives_into_without_the_keep_out_term() -> None:
    world, start, goal = hole_world()
    r = run_episode(fast_config(), world, start, goal, timeout_s=120.0)
    assert r.reached and r.collisions == 0, r.summary()
    xy = r.path[:, 1:]
    # The hole spans x in [18, 21], y in [10.5, 13.5]: passed, the footprint (0.45 m) clear of it.
    assert (xy[:, 0] > 21.5).any()
    dx = np.maximum(0.0, np.maximum(18.0 - xy[:, 0], xy[:, 0] - 21.0))
    dy = np.maximum(0.0, np.maximum(10.5 - xy[:, 1], xy[:, 1] - 13.5))
    assert np.hypot(dx, dy).min() > 0.45
    assert (
        r.status["tasks"]["segmentation"]["keep_out_frames"] >= 5
    )  # the hole was remembered, frame after frame
    # Without the keep-out term (the paper's scorer) the LiDAR's holes (collision.unknown.mode
    # holes, the default) alone keep it out; with neither, it drives in.
    lidar = run_episode(fast_config("selection.keep_out_classes=[]"), world, start, goal, timeout_s=120.0)
    assert lidar.reached and lidar.collisions == 0, lidar.summary()
    assert lidar.status["tasks"]["segmentation"]["keep_out_frames"] == 0
    paper = run_episode(
        fast_config("selection.keep_out_classes=[]", "collision.unknown.mode=free"),
        world,
        start,
        goal,
        timeout_s=120.0,
    )
    assert paper.reason == "collision" and paper.collision_with == "hole", paper.summary()


def _grass_run(grass_cost: float):
    world, start, goal = pavement_vs_grass_world()
    cfg = fast_config(f"segmentation.classes.1.cost={grass_cost}")
    assert cfg.segmentation.classes[1].name == "grass"
    return world, run_episode(cfg, world, start, goal, timeout_s=150.0)


def test_prefers_pavement_when_grass_costs_2_and_crosses_when_it_costs_0() -> None:
    world, on_cost2 = _grass_run(2.0)
    _, on_cost0 = _grass_run(0.0)
    assert on_cost2.reached and on_cost0.reached, (on_cost2.summary(), on_cost0.summary())
    grass2 = class_fraction(world, on_cost2.path[:, 1:], SimClass.GRASS)
    grass0 = class_fraction(world, on_cost0.path[:, 1:], SimClass.GRASS)
    assert grass2 < 0.2, f"with grass at cost 2, {grass2:.0%} of the path was on grass"
    assert grass0 > 0.4, f"with grass at cost 0, only {grass0:.0%} of the path was on grass"
    assert on_cost0.path_length_m < on_cost2.path_length_m - 1.0, "the straight line is shorter"


def test_turns_in_place_when_boxed_in_then_escapes_through_an_opening() -> None:
    world, start, goal = box_world(opening=False)
    loop = ClosedLoop(fast_config(), world, start, goal, timeout_s=120.0)
    loop.run(12.0)
    assert loop.rt.generator.recoveries >= 2, "nothing is feasible: recovery turns"
    xy = loop.ep.executed_path()[:, 1:]
    assert np.hypot(*(xy[-1] - xy[0])) < 0.5, "turning in place, not driving"
    assert loop.ep.log.collisions == 0
    yaw_turned = abs(loop.ep.sim.state.yaw_rad - start[2])
    assert yaw_turned > 0.5 or loop.rt.control.mode == "recovery"
    open_front(world)
    loop.run_to_end()
    r = loop.result()
    assert r.reached, r.summary()
    assert r.collisions == 0


def test_a_boxed_in_robot_stalls_after_stall_s_and_runs_to_the_limit_without_it() -> None:
    """The stall rule ends an episode once the robot has stayed within 2 m of one point for
    stall_s (it only turns in place in the box); without it the episode waits out its limit."""
    world, start, goal = box_world(opening=False)
    r = run_episode(fast_config(), world, start, goal, timeout_s=40.0, stall_s=15.0)
    assert r.reason == "stalled" and not r.reached, r.summary()
    assert 15.0 <= r.time_s < 16.0 and r.collisions == 0
    r = run_episode(fast_config(), world, start, goal, timeout_s=20.0)
    assert r.reason == "timeout", r.summary()
    # A robot that drives on is never stalled, however long the episode.
    world, start, goal = obstacle_world()
    r = run_episode(fast_config(), world, start, goal, timeout_s=120.0, stall_s=15.0)
    assert r.reached, r.summary()


def test_gps_goal_keeps_the_true_position_on_target_despite_odometry_drift() -> None:
    """With a GPS fix and a latitude/longitude goal, odometry drift does not move the arrival point."""
    world, start, goal = obstacle_world()
    drift = ("sim.odometry.yaw_drift_radps=0.01",)
    with_gps = run_episode(fast_config(*drift, "sim.odometry.gps=true"), world, start, goal, timeout_s=120.0)
    assert with_gps.reached, with_gps.summary()
    assert with_gps.distance_to_goal_m < fast_config().goal.tolerance_m + 0.6  # the true position
    assert with_gps.status["counts"]["inputs"]["received"].get("gps", 0) > 100


def test_the_gps_goal_is_turned_by_the_odometry_frames_measured_drift() -> None:
    """The heading the observation task estimates from the fixes follows the odometry's drift.

    It is the mean drift over the last `goal.gps_heading_window_m` of travel, so it lags the
    drift by about half the window's duration (here ~20 s of a ~0.01 rad/s bias).
    """
    world, start, goal = obstacle_world()
    cfg = fast_config("sim.odometry.yaw_drift_radps=0.005", "sim.odometry.gps=true")
    loop = ClosedLoop(cfg, world, start, goal, timeout_s=120.0, seed=3)
    loop.run(60.0)
    est = loop.rt.observation.heading
    assert est is not None and est.travel_m > 30.0
    drift = loop.ep.sim.odometry().yaw_rad - loop.ep.sim.state.yaw_rad  # odometry minus true yaw
    bias = loop.ep.sim._odom.bias_radps
    assert abs(drift) > 0.3  # the bias drawn for this seed turned the frame a lot
    err = abs(math.remainder(est.yaw_rad - drift, math.tau))
    assert err < 25.0 * abs(bias) + 0.03 and err < 0.5 * abs(drift)
    assert loop.rt.observation.status()["gps_heading_deg"] == round(math.degrees(est.yaw_rad), 2)
    loop.run_to_end()
    assert loop.result().reached
