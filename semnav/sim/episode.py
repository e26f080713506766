"""One simulated episode: a `Simulator` plus a goal, and a log of what happened in the world frame.

This is what drives a robot through a world for the runtime's in-process sim task (closed-loop
tests and `semnav eval`), the Zenoh mock publisher and the dry run. The physics, sensors and
odometry are `semnav.sim.simulator.Simulator`'s; the episode adds the goal, the executed path,
its length, the collisions and the distance to the goal.

Frames: like a robot's ``odom``, the odometry frame starts at the start position (ENU-aligned) and drifts from the
world frame with the odometry noise. `goal_odom` is the goal expressed in the odometry frame as it
was at t = 0 (what an operator would send); `goal_xy` stays in the world frame for the metrics.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import partial

import cv2
import numpy as np
from numpy.typing import NDArray

from semnav.config.schema import RootConfig
from semnav.geometry import Pose2D
from semnav.sim.camera_render import CameraFrame, CameraRenderer, scaled_camera
from semnav.sim.lidar import LidarScan, LidarSim
from semnav.sim.simulator import OdomReading, Simulator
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
        lidar_range_m: float | None = None,
    ):
        self.cfg = cfg
        self.world = world
        self.sim = Simulator(cfg, world)
        self.sim.reset(seed, pose=(float(start[0]), float(start[1]), float(start[2])))
        self.goal_xy = (float(goal_xy[0]), float(goal_xy[1]))
        g = Pose2D(*self.sim.odom_origin()).to_base(np.asarray(self.goal_xy, dtype=np.float64))
        self.goal_odom = (float(g[0]), float(g[1]))
        self._renderers: dict[float, CameraRenderer] = {}
        if lidar_range_m is not None:  # only as far as a reader looks (evaluation speed)
            self.sim.lidar = LidarSim(cfg.lidar, cfg.sim, max_range_m=lidar_range_m)
        self.log = EpisodeLog()
        self.log.path.append((0.0, *self.sim.state.pose))

    # ---- sensors (evaluation renders only what a task will read) ------------------------------
    @property
    def t_s(self) -> float:
        return self.sim.t_s

    @property
    def done(self) -> bool:
        return self.sim.done

    def lidar_scan(self) -> LidarScan:
        return self.sim.lidar_scan()

    def camera_frame(self, rgb: bool = True, scale: float = 1.0) -> CameraFrame:
        """The camera frame at the true pose. `rgb=False` renders only the class and depth images
        (what the oracle segmenter reads); `scale` < 1 renders them at that fraction of the
        resolution with the same lens and upsamples them (nearest) to the camera's size."""
        if rgb and scale == 1.0:
            return self.sim.render_camera()
        r = self._renderers.get(scale)
        if r is None:
            cam = self.sim.camera if scale == 1.0 else scaled_camera(self.sim.camera, scale)
            r = self._renderers[scale] = CameraRenderer(cam, self.cfg.sim)
        f = r.render(self.world, self.sim.state.pose, self.sim.t_s, rgb=rgb)
        if scale == 1.0:
            return f
        size = (self.sim.camera.width_px, self.sim.camera.height_px)
        up = partial(cv2.resize, dsize=size, interpolation=cv2.INTER_NEAREST)
        return CameraFrame(None if f.rgb is None else up(f.rgb), up(f.classes), up(f.depth))

    def odometry(self) -> OdomReading:
        return self.sim.odometry()

    # ---- physics ------------------------------------------------------------------------------
    def step(self, v_mps: float, w_radps: float, dt_s: float) -> None:
        """Apply a velocity command for dt; a non-finite command is a stop (never integrated)."""
        if self.sim.done:
            return
        if not (math.isfinite(v_mps) and math.isfinite(w_radps)):
            v_mps, w_radps = 0.0, 0.0
        before = self.sim.state
        was_colliding = self.sim.collided
        st = self.sim.step((v_mps, w_radps), dt_s)
        self.log.path_length_m += math.hypot(st.x_m - before.x_m, st.y_m - before.y_m)
        self.log.path.append((self.sim.t_s, *st.pose))
        if self.sim.collided and not was_colliding:
            self.log.collisions += 1
            if self.log.collided_at is None:
                self.log.collided_at = (st.x_m, st.y_m)

    @property
    def distance_to_goal_m(self) -> float:
        s = self.sim.state
        return math.hypot(self.goal_xy[0] - s.x_m, self.goal_xy[1] - s.y_m)

    def executed_path(self) -> NDArray[np.float64]:
        """(N, 3) t, x, y of the true path in the world frame."""
        return np.asarray([(t, x, y) for t, x, y, _ in self.log.path], dtype=np.float64)
