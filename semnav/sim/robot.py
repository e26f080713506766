"""Differential-drive robot (Husarion Panther-like): limits, footprint, odometry noise, collisions."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from semnav.config.schema import OdometryNoise, RobotConfig
from semnav.jit import njit
from semnav.sim.classes import CLASS_NAMES, ClassTable
from semnav.sim.world import PERSON_RADIUS_M, World


@dataclass(frozen=True)
class RobotState:
    """Planar pose and twist in the world frame."""

    x_m: float = 0.0
    y_m: float = 0.0
    yaw_rad: float = 0.0
    v_mps: float = 0.0  # forward speed
    w_radps: float = 0.0  # yaw rate

    @property
    def pose(self) -> tuple[float, float, float]:
        return self.x_m, self.y_m, self.yaw_rad


def _toward(current: float, target: float, max_delta: float) -> float:
    return current + float(np.clip(target - current, -max_delta, max_delta))


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class DiffDrive:
    """Integrates velocity commands under speed and acceleration limits."""

    def __init__(self, cfg: RobotConfig) -> None:
        self.cfg = cfg

    def step(self, s: RobotState, cmd_v_mps: float, cmd_w_radps: float, dt_s: float) -> RobotState:
        """Advance by dt: clip the command to the limits, ramp the twist, integrate the arc exactly."""
        c = self.cfg
        if not (math.isfinite(cmd_v_mps) and math.isfinite(cmd_w_radps)):
            cmd_v_mps, cmd_w_radps = 0.0, 0.0  # a non-finite command never moves the robot
        tv = float(np.clip(cmd_v_mps, c.min_speed_mps, c.max_speed_mps))
        tw = float(np.clip(cmd_w_radps, -c.max_yaw_rate_radps, c.max_yaw_rate_radps))
        v = _toward(s.v_mps, tv, c.max_accel_mps2 * dt_s)
        w = _toward(s.w_radps, tw, c.max_yaw_accel_radps2 * dt_s)
        x, y, yaw = integrate_arc(s.x_m, s.y_m, s.yaw_rad, v, w, dt_s)
        return RobotState(x, y, yaw, v, w)


def integrate_arc(
    x: float, y: float, yaw: float, v: float, w: float, dt: float
) -> tuple[float, float, float]:
    """Exact unicycle integration over dt at constant (v, w)."""
    if abs(w) < 1e-9:
        return x + v * dt * math.cos(yaw), y + v * dt * math.sin(yaw), yaw
    yaw1 = yaw + w * dt
    r = v / w
    return (
        x + r * (math.sin(yaw1) - math.sin(yaw)),
        y - r * (math.cos(yaw1) - math.cos(yaw)),
        wrap_angle(yaw1),
    )


class Odometry:
    """Wheel odometry: integrates the true twist with white noise and a per-episode yaw-rate bias."""

    def __init__(self, cfg: OdometryNoise, start: RobotState, rng: np.random.Generator) -> None:
        self.cfg = cfg
        self.rng = rng
        self.bias_radps = float(rng.normal(0.0, cfg.yaw_drift_radps)) if cfg.yaw_drift_radps > 0 else 0.0
        self.state = replace(start)

    def update(self, true_state: RobotState, dt_s: float) -> RobotState:
        c = self.cfg
        v = true_state.v_mps * (1.0 + (self.rng.normal(0.0, c.speed_noise) if c.speed_noise > 0 else 0.0))
        w = true_state.w_radps + self.bias_radps
        if c.yaw_rate_noise_radps > 0:
            w += float(self.rng.normal(0.0, c.yaw_rate_noise_radps))
        s = self.state
        x, y, yaw = integrate_arc(s.x_m, s.y_m, s.yaw_rad, v, w, dt_s)
        self.state = RobotState(x, y, yaw, v, w)
        return self.state


@njit
def _touches_strict(offsets, x, y, c, s, res, cls, strict):  # pragma: no cover - compiled
    """-1 when every footprint sample (robot-frame `offsets`) is on the world and off strict cells;
    else -2 for a sample off the world, or the class id of the first strict cell touched."""
    h, w = cls.shape
    for k in range(offsets.shape[0]):
        px = x + c * offsets[k, 0] - s * offsets[k, 1]
        py = y + s * offsets[k, 0] + c * offsets[k, 1]
        j = math.floor(px / res)
        i = math.floor(py / res)
        if not (0 <= i < h and 0 <= j < w):
            return -2
        if strict[cls[int(i), int(j)]]:
            return int(cls[int(i), int(j)])
    return -1


class Footprint:
    """Square footprint of side d_foot; `hits(world, pose)` says whether it touches a strict cell."""

    def __init__(self, side_m: float, resolution_m: float) -> None:
        self.side_m = side_m
        n = max(2, math.ceil(side_m / (0.5 * resolution_m)) + 1)
        u = np.linspace(-side_m / 2, side_m / 2, n)
        gx, gy = np.meshgrid(u, u)
        self.offsets = np.stack([gx.ravel(), gy.ravel()], axis=1)  # (K, 2) robot frame [m]

    def hits(
        self, world: World, table: ClassTable, pose: tuple[float, float, float], t_s: float = 0.0
    ) -> bool:
        return self.touches(world, table, pose, t_s) is not None

    def touches(
        self, world: World, table: ClassTable, pose: tuple[float, float, float], t_s: float = 0.0
    ) -> str | None:
        """What the footprint collides with: a strict class's name, "person", "world edge" (leaving
        the world counts as a collision), or None."""
        x, y, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)
        hit = _touches_strict(self.offsets, x, y, c, s, world.resolution_m, world.cls, table.strict)
        if hit == -2:
            return "world edge"
        if hit >= 0:
            return CLASS_NAMES[hit]
        if len(world.people):
            ppl, _ = world.people_at(t_s)
            dx, dy = ppl[:, 0] - x, ppl[:, 1] - y
            lx, ly = c * dx + s * dy, -s * dx + c * dy  # people in the robot frame
            h = self.side_m / 2
            ex = np.maximum(np.abs(lx) - h, 0.0)
            ey = np.maximum(np.abs(ly) - h, 0.0)
            if (ex * ex + ey * ey < PERSON_RADIUS_M**2).any():
                return "person"
        return None
