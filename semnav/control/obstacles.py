"""The local planner's obstacle map, derived from the LiDAR elevation map.

A cell is an obstacle where the height changes by more than `step_m` across a 3x3 neighbourhood
(a wall, a trunk, a curb, the edge of a hole). Unknown cells are not obstacles here: the collision
filter's unknown policy already shaped the plan, and the local planner only keeps clear of what it
sees. `clearance_m` is the distance from each cell to the nearest obstacle cell.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np
from numpy.typing import NDArray

from semnav.geometry import Pose2D

#: Height change across a 3x3 neighbourhood that makes an obstacle cell [m].
STEP_M = 0.25


@dataclass(frozen=True)
class ObstacleMap:
    obstacle: NDArray[np.bool_]  # (H, W), row = x index, col = y index (the elevation map's layout)
    clearance_m: NDArray[np.float32]  # (H, W) distance to the nearest obstacle cell [m]
    x_min_m: float
    y_min_m: float
    resolution_m: float
    pose: Pose2D  # odom pose of the base frame the map is in
    seen_s: NDArray[np.float32] | None = None  # (H, W) when each obstacle cell was last seen; -inf: free
    top_m: NDArray[np.float32] | None = None  # (H, W) obstacle top seen at each obstacle cell [m]; NaN: free

    def clearance_at(self, xy_base: NDArray[np.floating]) -> NDArray[np.float32]:
        """Clearance [m] at base-frame points (..., 2) of `self.pose`; off the map counts as clear."""
        ix = np.floor((xy_base[..., 0] - self.x_min_m) / self.resolution_m).astype(np.int64)
        iy = np.floor((xy_base[..., 1] - self.y_min_m) / self.resolution_m).astype(np.int64)
        h, w = self.clearance_m.shape
        inside = (ix >= 0) & (ix < h) & (iy >= 0) & (iy < w)
        out = np.full(ix.shape, np.float32(1e3), dtype=np.float32)
        out[inside] = self.clearance_m[ix[inside], iy[inside]]
        return out


def clearance_from(obstacle: NDArray[np.bool_], resolution_m: float) -> NDArray[np.float32]:
    """(H, W) distance [m] from each cell to the nearest obstacle cell (1 km if there is none)."""
    if not obstacle.any():
        return np.full(obstacle.shape, 1e3, dtype=np.float32)
    free = (~obstacle).astype(np.uint8)
    return cv2.distanceTransform(free, cv2.DIST_L2, 5).astype(np.float32) * resolution_m


def with_obstacles(
    m: ObstacleMap,
    obstacle: NDArray[np.bool_],
    seen_s: NDArray[np.float32],
    top_m: NDArray[np.float32] | None = None,
) -> ObstacleMap:
    """The same grid with another obstacle mask (and its clearance recomputed)."""
    clearance = clearance_from(obstacle, m.resolution_m)
    return replace(m, obstacle=obstacle, clearance_m=clearance, seen_s=seen_s, top_m=top_m)


def obstacle_map_from_heights(
    height_m: NDArray[np.floating],
    x_min_m: float,
    y_min_m: float,
    resolution_m: float,
    pose: Pose2D,
    step_m: float = STEP_M,
) -> ObstacleMap:
    """Obstacle cells where max - min height over 3x3 exceeds `step_m`; NaN (unknown) ignored."""
    h = np.asarray(height_m, dtype=np.float32)
    known = np.isfinite(h)
    kernel = np.ones((3, 3), np.uint8)
    hi = cv2.dilate(np.where(known, h, -1e4).astype(np.float32), kernel)
    lo = cv2.erode(np.where(known, h, 1e4).astype(np.float32), kernel)
    obstacle = known & (hi - lo > step_m) & (hi > -1e3) & (lo < 1e3)
    top = np.where(obstacle, hi, np.float32(np.nan)).astype(np.float32)  # the step's upper side
    return ObstacleMap(
        obstacle, clearance_from(obstacle, resolution_m), x_min_m, y_min_m, resolution_m, pose, top_m=top
    )


def remember_obstacles(
    new: ObstacleMap,
    scan_height_m: NDArray[np.floating],
    old: ObstacleMap | None,
    now: float,
    memory_s: float,
    step_m: float = STEP_M,
) -> ObstacleMap:
    """Carry the obstacle cells of earlier maps into `new`, moved into its base frame with odometry.

    A remembered cell (seen within `memory_s`) where the newest scan has no return (e.g. in the
    LiDAR's near blind ring) stays an obstacle. Where the scan (`scan_height_m`, its own heights,
    NaN where it has no return) sees the cell, the cell stays an obstacle, seen now, if its height
    is still within `step_m` of the obstacle's top (a hedge whose top the scan still sees, though
    the ground around it is now unseen and the 3x3 step test cannot fire); seen lower, it is free
    (a person walked away). Obstacles are only ever detected within one scan, so the unknown height
    offset between scans (2-D odometry has no z) never makes one; it can only clear one early.
    """
    scan_h = np.asarray(scan_height_m, dtype=np.float32)
    seen = np.where(new.obstacle, np.float32(now), np.float32(-np.inf)).astype(np.float32)
    top = new.top_m.copy() if new.top_m is not None else np.full(new.obstacle.shape, np.nan, np.float32)
    if old is not None and old.seen_s is not None and memory_s > 0:
        ix, iy = np.nonzero(old.obstacle & (old.seen_s >= now - memory_s))
        if ix.size:
            r = old.resolution_m
            centres = np.stack([old.x_min_m + (ix + 0.5) * r, old.y_min_m + (iy + 0.5) * r], axis=1)
            xy = new.pose.to_base(old.pose.to_odom(centres))
            jx = np.floor((xy[:, 0] - new.x_min_m) / new.resolution_m).astype(np.int64)
            jy = np.floor((xy[:, 1] - new.y_min_m) / new.resolution_m).astype(np.int64)
            h, w = new.obstacle.shape
            ok = (jx >= 0) & (jx < h) & (jy >= 0) & (jy < w)
            jx, jy, t = jx[ok], jy[ok], old.seen_s[ix[ok], iy[ok]]
            old_top = (
                old.top_m[ix[ok], iy[ok]] if old.top_m is not None else np.full(t.shape, np.nan, np.float32)
            )
            h_now = scan_h[jx, jy]
            unseen = ~np.isfinite(h_now)
            still = ~unseen & (h_now >= old_top - np.float32(step_m))  # False where old_top is NaN
            keep = unseen | still
            t = np.where(still, np.float32(now), t)
            jx, jy, t = jx[keep], jy[keep], t[keep]
            new_top = np.where(still, h_now, old_top)[keep]
            seen[jx, jy] = np.maximum(seen[jx, jy], t)
            top[jx, jy] = np.fmax(top[jx, jy], new_top)
    obstacle = np.isfinite(seen)
    return with_obstacles(new, obstacle, seen, top)  # top is NaN wherever the cell is free
