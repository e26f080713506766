"""`Simulator`: one world, one robot, its sensors, on a simulated clock (driven in-process).

    sim = Simulator(cfg, world)          # or Simulator.from_config(cfg, seed=3)
    sim.reset(seed=0)                    # random start on a path (or pose=(x, y, yaw))
    sim.step((0.8, 0.1), dt_s=0.02)      # (v [m/s], w [rad/s]) for dt
    scan = sim.lidar_scan()              # LidarScan in the base frame
    frame = sim.render_camera()          # CameraFrame (rgb, classes, depth)
    odom = sim.odometry()                # noisy, drifting odometry (RobotState in the odom frame)
    gt = sim.ground_truth_pose()         # (x, y, yaw) in the world
    sim.collided, sim.collisions         # touching a strict cell or a person ends the episode

The odometry frame starts at the reset position with the world's axes (ENU-aligned, see
`odom_origin_for`), so odometry and ground truth agree at t = 0 and drift apart afterwards.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from semnav.camera import CameraModel
from semnav.config.schema import RootConfig
from semnav.sim.camera_render import CameraFrame, CameraRenderer
from semnav.sim.classes import ClassTable
from semnav.sim.lidar import LidarScan, LidarSim
from semnav.sim.robot import DiffDrive, Footprint, Odometry, RobotState
from semnav.sim.world import World
from semnav.sim.worldgen import generate_world


def odom_origin_for(start: tuple[float, float, float]) -> tuple[float, float, float]:
    """World pose of the odometry frame for an episode starting at `start`: at the start position,
    with the world's axes (x east, y north), as an ENU-aligned `odom` (robot_localization with an
    absolute heading). A GPS goal's east/north offset can then be added to odometry positions."""
    return float(start[0]), float(start[1]), 0.0


@dataclass(frozen=True)
class OdomReading:
    t_s: float
    x_m: float  # pose in the odom frame (origin = reset pose)
    y_m: float
    yaw_rad: float
    v_mps: float  # measured twist
    w_radps: float


class Simulator:
    def __init__(self, cfg: RootConfig, world: World) -> None:
        self.cfg = cfg
        self.world = world
        self.table = ClassTable(cfg.sim)
        self.drive = DiffDrive(cfg.robot)
        self.footprint = Footprint(cfg.robot.footprint_m, world.resolution_m)
        self._robot_radius_m = math.sqrt(0.5) * cfg.robot.footprint_m  # the footprint's half-diagonal
        self.lidar = LidarSim(cfg.lidar, cfg.sim)
        self.camera = CameraModel.from_config(cfg.camera)
        self._renderer: CameraRenderer | None = None  # built on first use (ray tables)
        self.reset(0)

    @classmethod
    def from_config(
        cls, cfg: RootConfig, seed: int = 0, profile: str | None = None, size_m: float | None = None
    ) -> Simulator:
        return cls(cfg, generate_world(cfg.sim, profile, seed, size_m=size_m))

    # ----------------------------------------------------------------------------------------------
    def reset(
        self, seed: int, pose: tuple[float, float, float] | None = None, t0_s: float = 0.0
    ) -> RobotState:
        """Start an episode at `pose` (default: a random collision-free pose on a path)."""
        self.rng = np.random.default_rng(seed)
        self.t_s = float(t0_s)
        if pose is None:
            pose = self._random_start()
        self.state = RobotState(float(pose[0]), float(pose[1]), float(pose[2]), 0.0, 0.0)
        origin = odom_origin_for(pose)
        self._odom = Odometry(
            self.cfg.sim.odometry, RobotState(0.0, 0.0, float(pose[2]) - origin[2]), self.rng
        )
        self._odom_origin = origin
        self.collided = False
        self.collisions = 0
        self.collision_with: str | None = None  # what the latest collision was with
        self.done = False
        self.world.reset_people()
        return self.state

    def _random_start(self) -> tuple[float, float, float]:
        w = self.world
        pref = np.flatnonzero(self.table.preferred[w.cls[::4, ::4]].ravel())
        if pref.size == 0:
            pref = np.flatnonzero(self.table.traversable[w.cls[::4, ::4]].ravel())
        ww = w.cls[::4, ::4].shape[1]
        for _ in range(500):
            k = int(self.rng.choice(pref))
            pose = (
                (k % ww + 0.5) * 4 * w.resolution_m,
                (k // ww + 0.5) * 4 * w.resolution_m,
                float(self.rng.uniform(-math.pi, math.pi)),
            )
            if not self.footprint.hits(w, self.table, pose, self.t_s):
                return pose
        raise RuntimeError("no collision-free start pose found in this world")

    # ----------------------------------------------------------------------------------------------
    def step(self, cmd: tuple[float, float], dt_s: float) -> RobotState:
        """Apply (v [m/s], w [rad/s]) for dt_s. After a collision that ends the episode, no-op."""
        if dt_s <= 0 or not math.isfinite(dt_s):
            raise ValueError(f"dt_s must be positive and finite (got {dt_s})")
        if self.done:
            return self.state
        v, w = (float(c) for c in cmd)
        # Pedestrians in the robot's way wait (over this step), as people do; then both move.
        self.world.yield_people(self.t_s, dt_s, (self.state.x_m, self.state.y_m), self._robot_radius_m)
        self.state = self.drive.step(self.state, v, w, dt_s)
        self.t_s += dt_s
        self._odom.update(self.state, dt_s)
        hit = self.footprint.touches(self.world, self.table, self.state.pose, self.t_s)
        if hit is not None:
            if not self.collided:
                self.collisions += 1
                self.collision_with = hit
            self.collided = True
            if self.cfg.sim.collision_ends_episode:
                self.done = True
                self.state = RobotState(self.state.x_m, self.state.y_m, self.state.yaw_rad, 0.0, 0.0)
        else:
            self.collided = False
        return self.state

    # ----------------------------------------------------------------------------------------------
    def lidar_scan(self) -> LidarScan:
        return self.lidar.scan(self.world, self.state.pose, self.t_s, self.rng)

    def render_camera(self) -> CameraFrame:
        if self._renderer is None:
            self._renderer = CameraRenderer(self.camera, self.cfg.sim)
        return self._renderer.render(self.world, self.state.pose, self.t_s)

    def odometry(self) -> OdomReading:
        o = self._odom.state
        return OdomReading(self.t_s, o.x_m, o.y_m, o.yaw_rad, o.v_mps, o.w_radps)

    def gps(self) -> tuple[float, float] | None:
        """GPS-like absolute position [m] with noise, or None when disabled in config."""
        c = self.cfg.sim.odometry
        if not c.gps:
            return None
        return (
            self.state.x_m + float(self.rng.normal(0, c.gps_noise_m)),
            self.state.y_m + float(self.rng.normal(0, c.gps_noise_m)),
        )

    def ground_truth_pose(self) -> tuple[float, float, float]:
        return self.state.pose

    def odom_origin(self) -> tuple[float, float, float]:
        """World pose of the odometry frame's origin (the reset pose)."""
        return self._odom_origin
