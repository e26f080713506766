from __future__ import annotations

import math

import numpy as np

from semnav.config import RootConfig, with_overrides
from semnav.sim.classes import SimClass
from semnav.sim.robot import DiffDrive, RobotState
from semnav.sim.simulator import Simulator
from semnav.sim.world import flat_world


def test_limits_and_acceleration(cfg: RootConfig) -> None:
    d = DiffDrive(cfg.robot)
    s = RobotState()
    s = d.step(s, 10.0, 0.0, 0.1)
    assert math.isclose(s.v_mps, cfg.robot.max_accel_mps2 * 0.1)
    for _ in range(100):
        s = d.step(s, 10.0, 0.0, 0.1)
    assert math.isclose(s.v_mps, cfg.robot.max_speed_mps)
    s2 = d.step(s, float("nan"), 0.0, 0.1)  # a NaN command ramps to zero, never moves wildly
    assert s2.v_mps < s.v_mps


def test_collision_with_wall_ends_episode(cfg: RootConfig) -> None:
    world = flat_world(30.0)
    j = round(20.0 / world.resolution_m)
    world.cls[:, j : j + 3] = SimClass.WALL
    world.surface_m[:, j : j + 3] = 1.5
    sim = Simulator(cfg, world)
    sim.reset(0, pose=(15.0, 15.0, 0.0))
    steps = 0
    while not sim.done and steps < 400:
        sim.step((1.5, 0.0), 0.05)
        steps += 1
    assert sim.done and sim.collided and sim.collisions == 1 and sim.collision_with == "wall"
    x, _, _ = sim.ground_truth_pose()
    assert 19.0 < x < 20.0 + cfg.robot.footprint_m  # stopped at the wall
    before = sim.ground_truth_pose()
    sim.step((1.0, 0.0), 0.05)
    assert sim.ground_truth_pose() == before


def test_odometry_drifts_from_ground_truth(cfg: RootConfig) -> None:
    sim = Simulator(cfg, flat_world(200.0, surface=int(SimClass.GRASS)))
    sim.reset(4, pose=(100.0, 100.0, 0.3))
    o = sim.odometry()
    # The odometry frame: at the start position, with the world's (ENU) axes.
    assert (o.x_m, o.y_m, o.yaw_rad) == (0.0, 0.0, 0.3)
    for _ in range(600):
        sim.step((1.5, 0.1), 0.05)
    gt_odom = np.array(sim.ground_truth_pose()[:2]) - [100.0, 100.0]
    o = sim.odometry()
    err = float(np.hypot(o.x_m - gt_odom[0], o.y_m - gt_odom[1]))
    assert 0.0 < err < 0.1 * 45.0  # drifts, but by a few percent of the distance


def test_noise_free_odometry_matches(cfg: RootConfig) -> None:
    quiet = with_overrides(
        cfg,
        [
            "sim.odometry.speed_noise=0",
            "sim.odometry.yaw_rate_noise_radps=0",
            "sim.odometry.yaw_drift_radps=0",
        ],
    )
    sim = Simulator(quiet, flat_world(100.0))
    sim.reset(0, pose=(50.0, 50.0, 0.0))
    for _ in range(100):
        sim.step((1.0, 0.2), 0.05)
    o = sim.odometry()
    x, y, yaw = sim.ground_truth_pose()
    assert math.isclose(o.x_m, x - 50.0, abs_tol=1e-9) and math.isclose(o.y_m, y - 50.0, abs_tol=1e-9)
    assert math.isclose(o.yaw_rad, yaw, abs_tol=1e-9)


def test_pedestrians_wait_for_a_robot_in_their_way(cfg: RootConfig) -> None:
    """A person walking down a walkway at a robot standing on it waits in front of it; the same
    person walking past the robot's side does not; and both walk on once it has gone."""
    from semnav.sim.world import PERSON_RADIUS_M, People

    world = flat_world(40.0)
    world.walkways = [
        np.array([[5.0, 20.0], [35.0, 20.0]], np.float32),
        np.array([[5.0, 23.0], [35.0, 23.0]], np.float32),
    ]
    world.people = People(
        np.array([0, 1]), np.array([1.2, 1.2], np.float32), np.array([0.0, 0.0], np.float32)
    )
    sim = Simulator(cfg, world)
    sim.reset(0, pose=(20.0, 20.0, math.pi / 2))  # on walkway 0, 15 m ahead of person 0
    gap = []
    for _ in range(int(30 / 0.05)):
        sim.step((0.0, 0.0), 0.05)
        p, _ = world.people_at(sim.t_s)
        gap.append(float(np.hypot(p[0, 0] - 20.0, p[0, 1] - 20.0)))
    assert not sim.collided and sim.collisions == 0 and sim.collision_with is None
    half_diag = math.sqrt(0.5) * cfg.robot.footprint_m
    assert half_diag + PERSON_RADIUS_M < gap[-1] < half_diag + 1.6  # waiting just before the robot
    assert abs(world.people_at(sim.t_s)[0][1, 0] - 20.0) > 5.0  # person 1 (3 m aside) walked on
    for _ in range(int(10 / 0.05)):  # the robot drives off the walkway; person 0 walks on
        sim.step((1.0, 0.0), 0.05)
    x0 = float(world.people_at(sim.t_s)[0][0, 0])
    sim.step((1.0, 0.0), 0.05)
    assert float(world.people_at(sim.t_s)[0][0, 0]) > x0
    sim.reset(0, pose=(20.0, 10.0, 0.0))  # a new episode: everybody back on their own schedule
    np.testing.assert_allclose(world.people_at(0.0)[0][0], [5.0, 20.0])


def test_leaving_the_world_is_a_collision_with_its_edge(cfg: RootConfig) -> None:
    sim = Simulator(cfg, flat_world(10.0))
    sim.reset(0, pose=(8.0, 5.0, 0.0))
    for _ in range(100):
        sim.step((1.0, 0.0), 0.05)
    assert sim.done and sim.collision_with == "world edge"
