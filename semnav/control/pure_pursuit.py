"""Pure pursuit with an obstacle stop: the swappable second local planner (the paper's ablation).

Curvature toward the look-ahead point is kappa = 2 y_l / L^2 (Coulter 1992); speed is reduced in
turns; the robot stops when the straight corridor ahead, within the stopping distance at the
current speed plus a margin, touches an obstacle.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from semnav.config.schema import PlannerConfig, RobotConfig
from semnav.control.dwa import LocalCommand
from semnav.control.obstacles import ObstacleMap
from semnav.geometry import Pose2D


class PurePursuitPlanner:
    name = "pure_pursuit"

    def __init__(self, planner: PlannerConfig, robot: RobotConfig):
        self.cfg = planner
        self.robot = robot

    def plan(
        self,
        pose: Pose2D,
        v0: float,
        w0: float,
        target_base: NDArray[np.floating],
        obstacles: ObstacleMap | None,
    ) -> LocalCommand:
        tx, ty = float(target_base[0]), float(target_base[1])
        L2 = max(tx * tx + ty * ty, 1e-6)
        kappa = 2.0 * ty / L2
        alpha = abs(math.atan2(ty, tx))
        v = self.cfg.cruise_speed_mps * max(0.0, math.cos(min(alpha, math.pi / 2))) ** 2
        if tx < 0:  # target behind: turn toward it in place
            v = 0.0
        w = float(
            np.clip(
                v * kappa if v > 0.05 else math.copysign(0.8, ty),
                -self.robot.max_yaw_rate_radps,
                self.robot.max_yaw_rate_radps,
            )
        )
        if obstacles is not None and v > 0:
            stop_d = (
                v * v / (2 * self.robot.max_accel_mps2) + self.cfg.clearance_m + 0.5 * self.robot.footprint_m
            )
            xs = np.linspace(0.0, stop_d + 0.5 * self.robot.footprint_m, 12)
            corridor = np.stack([xs, np.zeros_like(xs)], axis=-1)
            clr = obstacles.clearance_from_pose(pose, corridor)
            if float(clr.min()) < 0.5 * self.robot.footprint_m:
                return LocalCommand(0.0, 0.0, blocked=True)
        return LocalCommand(v, w)
