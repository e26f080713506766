"""Dynamic Window Approach local planner (Fox et al. 1997), vectorised over all (v, w) samples.

The window holds the velocities reachable within `window_s` under the acceleration limits. Each
sample is rolled out at constant (v, w) over `horizon_s` and scored on heading and progress toward
the look-ahead point on the plan, obstacle clearance from the elevation-derived obstacle map, and
speed. Samples whose rollout comes closer than half the footprint plus `clearance_m` to an obstacle
are inadmissible; if none is admissible the planner commands a stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from semnav.config.schema import PlannerConfig, RobotConfig
from semnav.control.obstacles import ObstacleMap
from semnav.geometry import Pose2D
from semnav.jit import njit


@dataclass(frozen=True)
class LocalCommand:
    v_mps: float
    w_radps: float
    blocked: bool = False  # no admissible velocity: stop


@njit
def _arcs(v, w, t, out):  # pragma: no cover - compiled
    """Constant-(v, w) motion from the origin: x = v/w sin(w t), y = v/w (1 - cos(w t)), yaw = w t."""
    for i in range(v.shape[0]):
        for k in range(t.shape[0]):
            yaw = w[i] * t[k]
            if abs(w[i]) < 1e-6:
                out[i, k, 0] = v[i] * t[k]
                out[i, k, 1] = 0.0
            else:
                out[i, k, 0] = v[i] / w[i] * math.sin(yaw)
                out[i, k, 1] = v[i] / w[i] * (1.0 - math.cos(yaw))
            out[i, k, 2] = yaw


class DWAPlanner:
    name = "dwa"

    def __init__(self, planner: PlannerConfig, robot: RobotConfig, window_s: float = 0.25, steps: int = 12):
        self.cfg = planner
        self.robot = robot
        self.window_s = window_s
        self.steps = steps
        self._t = np.linspace(planner.dwa.horizon_s / steps, planner.dwa.horizon_s, steps)  # (steps,) [s]

    def _window(self, v0: float, w0: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        r, d = self.robot, self.cfg.dwa
        v_hi = min(self.cfg.cruise_speed_mps, v0 + r.max_accel_mps2 * self.window_s)
        v_lo = max(0.0, v0 - r.max_accel_mps2 * self.window_s)  # forward only while following a plan
        w_hi = min(r.max_yaw_rate_radps, w0 + r.max_yaw_accel_radps2 * self.window_s)
        w_lo = max(-r.max_yaw_rate_radps, w0 - r.max_yaw_accel_radps2 * self.window_s)
        v = np.linspace(v_lo, max(v_lo, v_hi), d.v_samples)
        w = np.linspace(w_lo, max(w_lo, w_hi), d.w_samples)
        return np.repeat(v, w.size), np.tile(w, v.size)  # every (v, w) pair, v-major

    def rollouts(self, v: NDArray[np.float64], w: NDArray[np.float64]) -> NDArray[np.float64]:
        """(S,) velocities -> (S, steps, 3) x, y, yaw in the current base frame (exact arcs)."""
        out = np.empty((v.size, self.steps, 3))
        _arcs(np.ascontiguousarray(v, np.float64), np.ascontiguousarray(w, np.float64), self._t, out)
        return out

    def plan(
        self,
        pose: Pose2D,
        v0: float,
        w0: float,
        target_base: NDArray[np.floating],
        obstacles: ObstacleMap | None,
    ) -> LocalCommand:
        """One DWA step toward `target_base` (the look-ahead point, in the current base frame)."""
        d = self.cfg.dwa
        v, w = self._window(v0, w0)
        traj = self.rollouts(v, w)  # (S, steps, 3)
        tx, ty = float(target_base[0]), float(target_base[1])
        end = traj[:, -1, :]
        to_target = np.arctan2(ty - end[:, 1], tx - end[:, 0])
        heading_err = np.abs((to_target - end[:, 2] + math.pi) % (2 * math.pi) - math.pi) / math.pi  # [0, 1]
        dist0 = math.hypot(tx, ty)
        progress = (np.hypot(tx - end[:, 0], ty - end[:, 1]) - dist0) / max(
            self.cfg.dwa.horizon_s * self.cfg.cruise_speed_mps, 1e-3
        )
        if obstacles is not None:
            clr = obstacles.clearance_from_pose(pose, traj[..., :2]).min(axis=1)  # (S,)
        else:
            clr = np.full(v.shape, 1e3)
        margin = 0.5 * self.robot.footprint_m + self.cfg.clearance_m
        admissible = clr > margin
        if obstacles is not None and not admissible.any():
            # Already inside the soft margin (e.g. at a corner): admit what keeps the clearance it
            # has, still clear of the footprint's half-diagonal, so the robot can leave the corner.
            here = float(obstacles.clearance_from_pose(pose, np.zeros((1, 2)))[0])
            hard = 0.5 * math.sqrt(2.0) * self.robot.footprint_m + 0.1  # + one cell of map error
            admissible = (clr >= min(here, margin) - 0.02) & (clr > hard)
            if not admissible.any():
                # Closer than even that (the robot was carried there, or the obstacle was only
                # recognised now): admit what never comes closer and ends farther away, so it
                # backs off the obstacle instead of standing there for good.
                end_clr = obstacles.clearance_from_pose(pose, traj[:, -1, :2])
                admissible = (clr >= here - 0.02) & (end_clr > here + 0.02)
        # Slower samples are safe longer: also admit stopping in place when nothing else is.
        clear_term = 1.0 / np.maximum(clr - margin, 0.05)
        speed = v / max(self.cfg.cruise_speed_mps, 1e-3)
        cost = (
            d.heading_weight * heading_err
            + d.progress_weight * progress
            + d.clearance_weight * np.minimum(clear_term, 20.0) * 0.05
            - d.speed_weight * speed
        )
        cost = np.where(admissible, cost, np.inf)
        i = int(np.argmin(cost))
        if not np.isfinite(cost[i]):
            return LocalCommand(0.0, 0.0, blocked=True)
        return LocalCommand(float(v[i]), float(w[i]))
