"""The local planner alone in front of a thin wall inside the LiDAR's blind ring (issue 20,
docs/EVAL.md: straight-dwa crept into one on route 5), and the hole cells its obstacle map takes
from the collision filter's hole map. The scans are the simulator's OS1-64 at its default mount
(0.85 m, blind ring ~2.8 m), through the runtime's intake, elevation map, blind-ring fill and
obstacle map (`obstacle_map_from_elevation`, as the observation task builds it)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from semnav.config import RootConfig
from semnav.control.dwa import DWAPlanner
from semnav.control.obstacles import ObstacleMap, obstacle_map_from_elevation
from semnav.geometry import Pose2D
from semnav.lidar_intake import IntakeSettings, lidar_intake
from semnav.selection.collision import footprint_max_map
from semnav.selection.elevation import build_elevation_map, carry_forward, scan_seen_s
from semnav.sim.lidar import LidarSim
from semnav.sim.world import World, flat_world
from tests.selection.real_scans import ROBOT_XY, add_block, hole_scene

DT_S = 0.02  # the local planner's period
SCAN_EVERY = 5  # a scan every 0.1 s


class Runtime:
    """The observation task's map building on simulated scans, without its board and clock."""

    def __init__(self, cfg: RootConfig, world: World) -> None:
        self.cfg, self.world = cfg, world
        self.lidar = LidarSim(cfg.lidar, cfg.sim)
        self.intake = IntakeSettings.from_config(cfg)
        self.prev: tuple | None = None  # (emap, seen, pose) of the last scan
        self.obstacles: ObstacleMap | None = None

    def scan(self, pose: Pose2D, now: float) -> ObstacleMap:
        """One scan at odometry `pose` (the world frame shifted to ROBOT_XY)."""
        cfg = self.cfg
        world_pose = (ROBOT_XY[0] + pose.x_m, ROBOT_XY[1] + pose.y_m, pose.yaw_rad)
        pts = self.lidar.scan(
            self.world, world_pose, t_s=now, rng=np.random.default_rng(int(now * 10))
        ).points
        pts, _ = lidar_intake(pts, np.eye(4), self.intake)
        emap = build_elevation_map(pts, cfg.elevation, cfg.robot.height_m, cfg.lidar)
        scan_h = emap.height_m
        seen = scan_seen_s(emap, now)
        if self.prev is not None:
            pmap, pseen, ppose = self.prev
            rel = pose.relative_to(ppose)
            emap, seen = carry_forward(
                emap, seen, pmap, pseen, (rel.x_m, rel.y_m, rel.yaw_rad), now, cfg.elevation.fill_s
            )
        self.prev = (emap, seen, pose)
        fmap = footprint_max_map(emap, cfg.robot.footprint_m)
        holes = fmap.hole_cells if cfg.collision.unknown.mode == "holes" else None
        self.obstacles = obstacle_map_from_elevation(
            emap, scan_h, pose, self.obstacles, now, cfg.elevation.memory_s, cfg.collision.face_min_m, holes
        )
        return self.obstacles


def footprint_overlaps(pose: Pose2D, rect: tuple[float, float, float, float], side_m: float) -> bool:
    """Whether the robot's square footprint (side `side_m`, at `pose`) meets the odometry-frame
    rectangle (x0, x1, y0, y1), tested on points 2 cm apart over the footprint."""
    s = np.linspace(-side_m / 2, side_m / 2, int(side_m / 0.02) + 1)
    gx, gy = np.meshgrid(s, s)
    c, si = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    x = pose.x_m + c * gx - si * gy
    y = pose.y_m + si * gx + c * gy
    x0, x1, y0, y1 = rect
    return bool(((x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)).any())


def drive(cfg: RootConfig, world: World, target_odom: tuple[float, float], seconds: float, stop_rect):
    """DWA toward a fixed target for `seconds`, the robot following its commands exactly; returns
    the poses and whether its footprint ever met `stop_rect`."""
    rt = Runtime(cfg, world)
    dwa = DWAPlanner(cfg.planner, cfg.robot)
    pose, v, w = Pose2D(0.0, 0.0, 0.0), 0.0, 0.0
    om = rt.scan(pose, 0.0)
    poses = [pose]
    for k in range(1, int(seconds / DT_S) + 1):
        target = pose.to_base(np.asarray(target_odom, np.float64))
        cmd = dwa.plan(pose, v, w, target, om)
        v, w = cmd.v_mps, cmd.w_radps
        yaw = pose.yaw_rad + w * DT_S
        pose = Pose2D(pose.x_m + v * DT_S * math.cos(yaw), pose.y_m + v * DT_S * math.sin(yaw), yaw)
        poses.append(pose)
        if footprint_overlaps(pose, stop_rect, cfg.robot.footprint_m):
            return poses, True
        if k % SCAN_EVERY == 0:
            om = rt.scan(pose, k * DT_S)
    return poses, False


@pytest.mark.parametrize("height_m", [0.9, 1.2])
@pytest.mark.parametrize("ahead_m", [1.0, 1.5])
def test_a_thin_wall_first_seen_inside_the_blind_ring_is_an_obstacle_all_along(
    height_m: float, ahead_m: float
) -> None:
    # A 0.1 m thin wall 1-1.5 m ahead across the way, inside the OS1's ~2.8 m blind ring on the
    # very first scan: no scan has seen ground beside it, so the 3x3 step test finds only a few of
    # its cells (before: stretches up to 1.2 m wide with none, docs/EVAL.md's route 5).
    cfg = RootConfig()
    world = flat_world(60.0)
    rect = (ahead_m, ahead_m + 0.1, -3.0, 3.0)  # x0, x1, y0, y1 in the odometry frame [m]
    add_block(
        world,
        (ROBOT_XY[0] + rect[0], ROBOT_XY[0] + rect[1]),
        (ROBOT_XY[1] + rect[2], ROBOT_XY[1] + rect[3]),
        height_m,
    )
    om = Runtime(cfg, world).scan(Pose2D(0.0, 0.0, 0.0), 0.0)
    wall = om.clearance_at(np.array([[ahead_m + 0.05, y] for y in np.arange(-1.0, 1.01, 0.1)]))
    assert wall.max() < 0.15
    # The local planner toward a target behind it then stops short of it.
    poses, hit = drive(cfg, world, (6.0, 0.3), 6.0, rect)
    assert not hit, f"drove into the wall at {poses[-1]}"


@pytest.mark.slow
def test_straight_dwa_does_not_creep_into_the_thin_wall_of_eval_route_5() -> None:
    # The default eval's route 5, repeat 0: the local planner alone (straight-dwa) starts facing
    # west with a thin wall ~2 m north, turns to the goal and crept into the wall at 18 s.
    from semnav.config.loader import load_config
    from semnav.eval.episodes import run_job
    from semnav.eval.routes import make_routes
    from semnav.eval.runner import episode_seed
    from semnav.eval.systems import SYSTEMS

    cfg = load_config(None)
    route = make_routes(cfg, 5, "unseen", 0)[4]
    rec = run_job(cfg, SYSTEMS["straight-dwa"], route, 4, 0, episode_seed(0, 4, 0), 25.0)
    assert rec.metrics["collisions"] == 0, rec.metrics


def test_a_ramp_like_mound_in_the_blind_ring_is_no_obstacle() -> None:
    # A gentle rise (8 deg) starting 1 m ahead: returns inside the blind ring, no faces.
    cfg = RootConfig()
    world = flat_world(60.0)
    r = world.resolution_m
    xs = np.arange(world.surface_m.shape[1]) * r + r / 2 - ROBOT_XY[0]  # (W,) odometry x of columns
    rise = np.clip((xs - 1.0) * math.tan(math.radians(8.0)), 0.0, 1.0).astype(world.surface_m.dtype)
    world.surface_m[:] = rise[None, :]
    world.ground_m[:] = rise[None, :]
    om = Runtime(cfg, world).scan(Pose2D(0.0, 0.0, 0.0), 0.0)
    assert om.clearance_at(np.array([[x, 0.0] for x in np.arange(0.0, 3.5, 0.1)])).min() > 0.9


@pytest.mark.parametrize("mode", ["free", "holes"])
def test_the_obstacle_map_takes_the_collision_filters_hole_cells(mode: str) -> None:
    # A 1.5 m deep ditch 5 m ahead, seen into from its near rim: its cells beyond the rim are
    # obstacle cells with unknown.mode holes (the same hole map the collision filter uses).
    from semnav.config.loader import with_overrides

    cfg = with_overrides(RootConfig(), [f"collision.unknown.mode={mode}"])
    om = Runtime(cfg, hole_scene(5.0)).scan(Pose2D(0.0, 0.0, 0.0), 0.0)
    inside = om.clearance_at(np.array([[x, y] for x in (5.8, 6.0, 6.2) for y in (-0.5, 0.0, 0.5)]))
    if mode == "holes":
        assert (inside < 0.15).all()
    else:
        assert (inside > 0.3).all()  # the step test alone sees no more than the near rim


def test_a_hedges_shadow_is_no_hole_and_a_ditch_seen_from_its_rim_is() -> None:
    # The hole map itself (`FootprintMap.hole`, one detector for the collision filter and the
    # obstacle map) on one scan: a 1 m hedge 4 m ahead leaves unseen ground behind it (its
    # shadow) and no hole cell there; a ditch 5 m ahead, seen into from its near rim, is holes.
    from tests.selection.real_scans import Block, layout_config, scan_points, scene

    cfg = layout_config("os1_0.85m", ["collision.unknown.mode=holes"])  # the default mount

    def fmap_of(world: World):
        pts, _ = lidar_intake(scan_points(cfg, world), np.eye(4), IntakeSettings.from_config(cfg))
        emap = build_elevation_map(pts, cfg.elevation, cfg.robot.height_m, cfg.lidar)
        return emap, footprint_max_map(emap, cfg.robot.footprint_m)

    def cells(emap, x: tuple[float, float], y: tuple[float, float]) -> tuple[slice, slice]:
        (x0, y0), r = emap.origin_m, emap.resolution_m
        return slice(round((x[0] - x0) / r), round((x[1] - x0) / r)), slice(
            round((y[0] - y0) / r), round((y[1] - y0) / r)
        )

    emap, fmap = fmap_of(scene(Block(4.0, 1.0)))  # x in [4, 4.3), |y| < 2
    shadow = cells(emap, (4.3, 8.0), (-1.5, 1.5))
    assert np.isnan(emap.height_m[shadow]).mean() > 0.5, "the shadow is unseen ground"
    assert fmap.hole is not None and not fmap.hole.any()
    assert fmap.hole_cells is not None and not fmap.hole_cells.any()
    emap, fmap = fmap_of(hole_scene(5.0))  # x in [5, 6.5), |y| < 2
    assert fmap.hole is not None and fmap.hole[cells(emap, (5.6, 6.0), (-1.0, 1.0))].all()
    assert fmap.hole_cells is not None and fmap.hole_cells[cells(emap, (5.4, 6.2), (-1.0, 1.0))].all()
    assert not fmap.hole_cells[cells(emap, (0.0, 4.5), (-3.0, 3.0))].any()  # the ground before it
