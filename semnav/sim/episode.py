"""One simulated episode: a world, a robot on it, its sensors, and what happened.

This is the simulator's single entry point for everything that drives a robot through a world: the
runtime's in-process sim task (closed-loop tests and `semnav eval`), the Zenoh mock publisher and
the dry run. It owns the true state, integrates velocity commands with the differential-drive
model, produces noisy odometry, renders the LiDAR and the camera on request, and records the
executed path, collisions and distance to the goal, all in the world frame.

The odometry frame starts at the robot's start pose, so at t = 0 it equals the world frame and then
drifts with the odometry noise; a goal in world coordinates is therefore a goal in the odometry
frame up to that drift, as on a real robot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from semnav.camera import CameraModel
from semnav.config.schema import RootConfig
from semnav.sim.camera_render import CameraFrame, CameraRenderer
from semnav.sim.classes import ClassTable
from semnav.sim.lidar import LidarScan, LidarSim
from semnav.sim.robot import DiffDrive, Footprint, Odometry, RobotState
from semnav.sim.world import World


@dataclass
class EpisodeLog:
    path: list[tuple[float, float, float, float]] = field(default_factory=list)  # (t, x, y, yaw) world
    collisions: int = 0
    collided_at: tuple[float, float] | None = None
    path_length_m: float = 0.0


class SimEpisode:
    def __init__(
        self,
        cfg: RootConfig,
        world: World,
        start: tuple[float, float, float],
        goal_xy: tuple[float, float],
        seed: int = 0,
        stop_on_collision: bool = True,
    ):
        self.cfg = cfg
        self.world = world
        self.goal_xy = (float(goal_xy[0]), float(goal_xy[1]))
        self.rng = np.random.default_rng(seed)
        self.table = ClassTable(cfg.sim)
        self.drive = DiffDrive(cfg.robot)
        self.state = RobotState(float(start[0]), float(start[1]), float(start[2]))
        self.odom = Odometry(cfg.sim.odometry, self.state, self.rng)
        self.footprint = Footprint(cfg.robot.footprint_m, world.resolution_m)
        self.camera = CameraModel.from_config(cfg.camera)
        self._lidar: LidarSim | None = None
        self._renderer: CameraRenderer | None = None
        self.t_s = 0.0
        self.stop_on_collision = stop_on_collision
        self.log = EpisodeLog()
        self.log.path.append((0.0, *self.state.pose))
        self.done = False

    # ---- sensors (built lazily: evaluation renders only what a task will read) ---------------
    @property
    def lidar(self) -> LidarSim:
        if self._lidar is None:
            self._lidar = LidarSim(self.cfg.lidar, self.cfg.sim)
        return self._lidar

    @property
    def renderer(self) -> CameraRenderer:
        if self._renderer is None:
            self._renderer = CameraRenderer(self.camera, self.cfg.sim)
        return self._renderer

    def lidar_scan(self) -> LidarScan:
        return self.lidar.scan(self.world, self.state.pose, self.t_s, self.rng)

    def camera_frame(self) -> CameraFrame:
        return self.renderer.render(self.world, self.state.pose, self.t_s)

    def odometry(self) -> RobotState:
        return self.odom.state

    def gps_xy(self) -> tuple[float, float]:
        n = self.cfg.sim.odometry.gps_noise_m
        return self.state.x_m + float(self.rng.normal(0, n)), self.state.y_m + float(self.rng.normal(0, n))

    # ---- physics ------------------------------------------------------------------------------
    def step(self, v_mps: float, w_radps: float, dt_s: float) -> None:
        """Apply a velocity command for dt; a non-finite command is a stop (never integrated)."""
        if self.done:
            return
        if not (math.isfinite(v_mps) and math.isfinite(w_radps)):
            v_mps, w_radps = 0.0, 0.0
        before = self.state
        self.state = self.drive.step(self.state, v_mps, w_radps, dt_s)
        self.odom.update(self.state, dt_s)
        self.t_s += dt_s
        self.log.path_length_m += math.hypot(self.state.x_m - before.x_m, self.state.y_m - before.y_m)
        self.log.path.append((self.t_s, *self.state.pose))
        if self.footprint.hits(self.world, self.table, self.state.pose, self.t_s):
            self.log.collisions += 1
            if self.log.collided_at is None:
                self.log.collided_at = (self.state.x_m, self.state.y_m)
            if self.stop_on_collision:
                self.done = True
                self.state = RobotState(*before.pose)  # the robot stops at contact

    @property
    def distance_to_goal_m(self) -> float:
        return math.hypot(self.goal_xy[0] - self.state.x_m, self.goal_xy[1] - self.state.y_m)

    def executed_path(self) -> NDArray[np.float64]:
        """(N, 3) t, x, y of the true path."""
        return np.asarray([(t, x, y) for t, x, y, _ in self.log.path], dtype=np.float64)
