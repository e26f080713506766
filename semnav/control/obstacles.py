"""The local planner's obstacle map, derived from the LiDAR elevation map.

A cell is an obstacle where the height changes by more than `step_m` across a 3x3 neighbourhood
(a wall, a trunk, a curb, the edge of a hole). Unknown cells are not obstacles here, except the
cells of the holes the collision filter found (`collision.unknown.mode: holes`, the same
`FootprintMap.hole_cells`, so one detector feeds both). Inside the LiDAR's blind ring, where no
ground is seen beside an obstacle, a vertical face higher than `step_m` is one too
(`blind_ring_faces`). `obstacle_map_from_elevation` is the runtime's one way to build the map,
with the cells remembered from earlier scans (`remember_obstacles`). `clearance_m` is the distance
from each cell to the nearest obstacle cell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import NDArray

from semnav.geometry import Pose2D
from semnav.jit import njit, warms
from semnav.selection.collision import (
    GAP_MIN_CELLS,
    GAP_RIM_M,
    GAP_TOL_M,
    _front_kernel,
    drop_band,
    ground_in_front,
    local_ground,
)

if TYPE_CHECKING:
    from semnav.selection.elevation import ElevationMap

#: Height change across a 3x3 neighbourhood that makes an obstacle cell [m].
STEP_M = 0.25


@dataclass(frozen=True)
class ObstacleMap:
    obstacle: NDArray[np.bool_]  # (H, W), row = x index, col = y index (the elevation map's layout)
    x_min_m: float
    y_min_m: float
    resolution_m: float
    pose: Pose2D  # odom pose of the base frame the map is in
    seen_s: NDArray[np.float32] | None = None  # (H, W) when each obstacle cell was last seen; -inf: free
    top_m: NDArray[np.float32] | None = None  # (H, W) obstacle top seen at each obstacle cell [m]; NaN: free
    # `remember_holes` only: (N, 2) the held cells' sub-cell points in the odometry frame [m], and
    # (N,) when each was found [s]; None elsewhere
    points_odom: NDArray[np.float64] | None = field(default=None, repr=False, compare=False)
    points_seen_s: NDArray[np.float32] | None = field(default=None, repr=False, compare=False)

    @cached_property
    def clearance_m(self) -> NDArray[np.float32]:
        """(H, W) distance to the nearest obstacle cell [m]; computed once, on first use."""
        return clearance_from(self.obstacle, self.resolution_m)

    def clearance_at(self, xy_base: NDArray[np.floating]) -> NDArray[np.float32]:
        """Clearance [m] at base-frame points (..., 2) of `self.pose`; off the map counts as clear."""
        return self._lookup(xy_base, 1.0, 0.0, 0.0, 0.0)  # the identity: exactly the map's frame

    def clearance_from_pose(self, pose: Pose2D, xy: NDArray[np.floating]) -> NDArray[np.float32]:
        """Clearance [m] at points (..., 2) given in the base frame of odom `pose`, not the map's.

        ``clearance_at(self.pose.to_base(pose.to_odom(xy)))`` with the two transforms composed
        (equal up to rounding): the 50 Hz local planner asks this for every rollout sample.
        """
        rel = pose.relative_to(self.pose)
        return self._lookup(xy, math.cos(rel.yaw_rad), math.sin(rel.yaw_rad), rel.x_m, rel.y_m)

    def least_clearance_from_pose(self, pose: Pose2D, xy: NDArray[np.floating]) -> np.float32:
        """``clearance_from_pose(pose, xy).min()`` without the per-point array (N >= 1 points).

        A float32 like the map (numba hands back a Python float), so that comparing it with a
        Python float rounds that to float32, as comparing the array would.
        """
        rel = pose.relative_to(self.pose)
        p = np.ascontiguousarray(xy, dtype=np.float64).reshape(-1, 2)
        return np.float32(_least_clearance_kernel(
            p, math.cos(rel.yaw_rad), math.sin(rel.yaw_rad), rel.x_m, rel.y_m, self.clearance_m,
            self.x_min_m, self.y_min_m, self.resolution_m,
        ))  # fmt: skip

    def _lookup(
        self, xy: NDArray[np.floating], c: float, s: float, tx: float, ty: float
    ) -> NDArray[np.float32]:
        p = np.ascontiguousarray(xy, dtype=np.float64)
        out = np.empty(p.shape[:-1], dtype=np.float32)
        _clearance_kernel(
            p.reshape(-1, 2), c, s, tx, ty, self.clearance_m, self.x_min_m, self.y_min_m,
            self.resolution_m, out.reshape(-1),
        )  # fmt: skip
        return out


@njit
def clearance_at(px, py, c, s, tx, ty, clearance, x_min, y_min, res):  # pragma: no cover
    """(float32) clearance map value at base point (px, py) moved by rotation (c, s) and
    translation (tx, ty) into the map frame; off the map counts as clear (1 km). The one look-up
    the compiled clearance passes share (here and semnav.control.dwa)."""
    x = tx + c * px - s * py
    y = ty + s * px + c * py
    fx = math.floor((x - x_min) / res)
    fy = math.floor((y - y_min) / res)
    if 0 <= fx < clearance.shape[0] and 0 <= fy < clearance.shape[1]:
        return clearance[int(fx), int(fy)]
    return np.float32(1e3)


@njit
def _clearance_kernel(p, c, s, tx, ty, clearance, x_min, y_min, res, out):  # pragma: no cover
    """Clearance at points p (N, 2) moved by rotation (c, s) and translation (tx, ty) into the map frame."""
    for k in range(p.shape[0]):
        out[k] = clearance_at(p[k, 0], p[k, 1], c, s, tx, ty, clearance, x_min, y_min, res)


@njit
def _least_clearance_kernel(p, c, s, tx, ty, clearance, x_min, y_min, res):  # pragma: no cover
    """The least of `_clearance_kernel`'s values at points p (N, 2) (float32, as the map)."""
    least = np.float32(np.inf)
    for k in range(p.shape[0]):
        least = min(least, clearance_at(p[k, 0], p[k, 1], c, s, tx, ty, clearance, x_min, y_min, res))
    return least


def clearance_from(obstacle: NDArray[np.bool_], resolution_m: float) -> NDArray[np.float32]:
    """(H, W) distance [m] from each cell to the nearest obstacle cell (1 km if there is none)."""
    if not obstacle.any():
        return np.full(obstacle.shape, 1e3, dtype=np.float32)
    free = np.logical_not(obstacle).view(np.uint8)  # 1 = free, 0 = obstacle
    d = np.asarray(cv2.distanceTransform(free, cv2.DIST_L2, 5), np.float32)  # (H, W) [cells], no copy
    if type(resolution_m) is float:  # float32 times a Python float is float32: scale in place
        d *= resolution_m
        return d
    return d.astype(np.float32) * resolution_m


def with_obstacles(
    m: ObstacleMap,
    obstacle: NDArray[np.bool_],
    seen_s: NDArray[np.float32],
    top_m: NDArray[np.float32] | None = None,
) -> ObstacleMap:
    """The same grid with another obstacle mask, its clearance computed now (off the 50 Hz loop)."""
    out = replace(m, obstacle=obstacle, seen_s=seen_s, top_m=top_m)
    _ = out.clearance_m
    return out


def obstacle_map_from_heights(
    height_m: NDArray[np.floating],
    x_min_m: float,
    y_min_m: float,
    resolution_m: float,
    pose: Pose2D,
    step_m: float = STEP_M,
) -> ObstacleMap:
    """Obstacle cells where max - min height over 3x3 exceeds `step_m`; NaN (unknown) ignored.

    One compiled pass (`_step_kernel`) in place of ``cv2.dilate``/``cv2.erode`` of the known
    heights (unknown: -1e4 / +1e4) and the masks on them: the same float32 values, so the same map.
    """
    h = np.ascontiguousarray(height_m, dtype=np.float32)
    obstacle = np.empty(h.shape, np.bool_)
    top = np.empty(h.shape, np.float32)
    # numpy compares the float32 step with a Python float in float32, with a numpy float64 in float64.
    step32 = np.result_type(np.float32, step_m) == np.float32
    _step_kernel(h, float(step_m), step32, obstacle, top)
    return ObstacleMap(obstacle, x_min_m, y_min_m, resolution_m, pose, top_m=top)  # clearance on first use


def blind_ring_faces(emap: ElevationMap, face_min_m: float, step_m: float = STEP_M) -> NDArray[np.bool_]:
    """(n_x, n_y) cells inside the LiDAR's blind ring that hold a vertical face standing higher than
    `step_m` above the base frame's ground plane (z = 0): obstacles with no known ground beside them.

    Within the blind ring the lowest beam meets no level ground, so the 3x3 step test, which needs
    a known neighbour lower than the obstacle, cannot fire at a thin wall first seen there (the
    robot once crept into one, docs/EVAL.md). Any return there stands above the lowest beam; one
    whose cell spans more than `face_min_m` of height (returns stacked within 0.1 m: a face, as the
    collision filter's face rule) and tops out above `step_m` is a wall, a trunk, a hedge's side. A
    gentle mound's returns spread along the ground instead (a few cm per cell) and stay free.
    Empty where the map kept no lowest returns or knows no blind ring.
    """
    out = np.zeros(emap.shape, np.bool_)
    span = emap.span_m
    if span is None or emap.blind_m <= 0:
        return out
    n_x, n_y = emap.shape
    x = emap.origin_m[0] + (np.arange(n_x) + 0.5) * emap.resolution_m - emap.sensor_xy_m[0]  # (n_x,)
    y = emap.origin_m[1] + (np.arange(n_y) + 0.5) * emap.resolution_m - emap.sensor_xy_m[1]  # (n_y,)
    inside = x[:, None] ** 2 + y[None, :] ** 2 < emap.blind_m**2  # (n_x, n_y)
    with np.errstate(invalid="ignore"):  # NaN: unknown, no face
        return inside & (span > face_min_m) & (emap.height_m > step_m)


def obstacle_map_from_elevation(
    emap: ElevationMap,
    scan_height_m: NDArray[np.floating],
    pose: Pose2D,
    old: ObstacleMap | None,
    now: float,
    memory_s: float,
    face_min_m: float,
    hole_cells: NDArray[np.bool_] | None = None,
    step_m: float = STEP_M,
) -> ObstacleMap:
    """The runtime's obstacle map of one scan: the 3x3 step test on `emap` (the newest scan, its
    blind ring filled from earlier ones), the faces in the blind ring (`blind_ring_faces`), the
    hole cells the collision filter found (`FootprintMap.hole_cells`, unknown.mode holes; None:
    none), then the cells remembered from `old` (`remember_obstacles`).

    A hole cell's top is unknown (NaN): where a later scan returns from it, it is free, as a hedge
    seen at ground level.
    """
    x0, y0 = emap.origin_m
    om = obstacle_map_from_heights(emap.height_m, x0, y0, emap.resolution_m, pose, step_m)
    extra = blind_ring_faces(emap, face_min_m, step_m) & ~om.obstacle
    if extra.any():
        om.obstacle[extra] = True
        if om.top_m is not None:
            om.top_m[extra] = emap.height_m[extra]
    if hole_cells is not None:
        om.obstacle[hole_cells] = True  # their tops stay NaN (none known)
    return remember_obstacles(om, scan_height_m, old, now, memory_s, step_m)


def remember_holes(
    cells: NDArray[np.bool_],
    emap: ElevationMap,
    scan_height_m: NDArray[np.floating],
    ground_m: NDArray[np.floating],
    pose: Pose2D,
    old: ObstacleMap | None,
    now: float,
    memory_s: float,
) -> ObstacleMap:
    """The hole cells of this scan (`cells`, `FootprintMap.hole_cells`) and those earlier scans
    found within `memory_s`, moved with odometry into `emap`'s grid.

    The memory is points in the odometry frame (2 x 2 a found cell, `points_odom`) laid into each
    scan's grid. Resampling the last scan's grid instead rounded each scan's motion to whole cells:
    at 0.3 m/s (0.3 cells a scan) the remembered hole moved with the robot, and the closed-loop
    hole test drove into its near rim.

    A remembered cell stays until this scan (`scan_height_m`, its own returns) shows ground there,
    measured against `local_ground` of the returns outside the held holes (`ground_m` where the
    map kept no lowest returns): a hole's floor, seen from near by, pulled the ground down to it.

    * A return at ground level (no more than `GAP_TOL_M` below that ground) in the cell, and in
      every held cell beside it that stays: a hole's edge cells catch its far wall's top and its
      rims' returns, a few a scan, and 40 % of a hole went in 6 s as the robot came up to it.
    * In a cell with no return of its own, where the scan would have found the hole (`drop_band`)
      and found none of it within 0.5 m: ground within 0.2 m (the rings on level ground leave the
      cells between them empty), if its ray crosses ground seen past the blind ring
      (`ground_in_front`; with the near rim inside the blind ring no scan could have found it).
    * What is left in pieces (fewer than `GAP_MIN_CELLS` in 5x5 cells) goes, as a lone drop cell.

    A return from a hole's floor or lower far wall frees nothing (a 0.5 m hole's floor read 0.4 m
    below its rims: eval route 4, BaseL drove into one so at 154.4 s); nor does anything inside the
    blind ring, which no scan sees. Only `obstacle` and the points of the result are read.
    """
    x0, y0 = emap.origin_m
    res = emap.resolution_m
    seen = np.full(cells.shape, -np.inf, np.float32)
    pts = np.zeros((0, 2), np.float64)
    pts_s = np.zeros(0, np.float32)
    idx = np.zeros(0, np.intp)  # flat cell of each point in this grid
    if old is not None and old.points_odom is not None and old.points_seen_s is not None and memory_s > 0:
        live = old.points_seen_s >= np.float32(now - memory_s)
        i, j, inside = emap.cells(pose.to_base(old.points_odom[live]))
        idx = (i * cells.shape[1] + j)[inside]
        pts, pts_s = old.points_odom[live][inside], old.points_seen_s[live][inside]
        np.maximum.at(seen.reshape(-1), idx, pts_s)
        keep = ~cells.reshape(-1)[idx]  # a cell found again gets fresh points (below)
        pts, pts_s, idx = pts[keep], pts_s[keep], idx[keep]
    seen[cells] = np.float32(now)
    held = seen > -np.inf
    if (held & ~cells).any():
        scan_h = np.asarray(scan_height_m, np.float32)
        if emap.low_m is not None:  # the ground around, without the held holes' own returns
            ground_m = local_ground(np.where(held, np.nan, emap.low_m).astype(np.float32), res)
        ground_m = np.asarray(ground_m, np.float32)
        with np.errstate(invalid="ignore"):
            ground = np.isfinite(scan_h) & (scan_h >= ground_m - GAP_TOL_M)
        near = cv2.dilate(ground.view(np.uint8), np.ones((5, 5), np.uint8)).astype(np.bool_)
        found_near = cv2.dilate(cells.view(np.uint8), np.ones((11, 11), np.uint8)).astype(np.bool_)
        could = near & drop_band(emap) & ~found_near & held & ~cells & ~np.isfinite(scan_h)
        front = ground_in_front(emap, ground_m, could)
        # A hole's edge cells catch its far wall's top and its rims' returns: not where a held
        # cell beside them, not freed here, has none, or one below ground (the hole's inside).
        kept = held & ~ground & ~front
        inside_hole = cv2.dilate(kept.view(np.uint8), np.ones((3, 3), np.uint8)).astype(np.bool_)
        held &= ~(~cells & ((ground & ~inside_hole) | front))
        count = cv2.boxFilter(
            held.view(np.uint8), cv2.CV_16U, (5, 5), normalize=False, borderType=cv2.BORDER_CONSTANT
        )
        held &= cells | (count >= GAP_MIN_CELLS)
        seen[~held] = -np.inf
        stay = held.reshape(-1)[idx]  # the points of freed cells go
        pts, pts_s = pts[stay], pts_s[stay]
    fi, fj = np.nonzero(cells)
    if len(fi):  # 2 x 2 points a found cell: any cell of a later grid, turned or not, holds one
        q = res * np.array([[-0.25, -0.25], [-0.25, 0.25], [0.25, -0.25], [0.25, 0.25]])
        centres = np.stack([x0 + (fi + 0.5) * res, y0 + (fj + 0.5) * res], -1)
        new = pose.to_odom((centres[:, None, :] + q[None]).reshape(-1, 2))
        pts = np.concatenate([pts, new])
        pts_s = np.concatenate([pts_s, np.full(len(new), np.float32(now), np.float32)])
    return ObstacleMap(held, x0, y0, res, pose, seen, np.full(cells.shape, np.nan, np.float32), pts, pts_s)


def grow_holes(
    cells: NDArray[np.bool_], resolution_m: float, footprint_m: float, clearance_m: float
) -> NDArray[np.bool_]:
    """Hole cells grown for the local planner, which keeps the robot's centre `clearance_m` from
    an obstacle cell: by the footprint's half-diagonal less that, so a turn beside a hole keeps
    its corners out. A wall's step cells already lie a cell out from its face and stop the
    footprint there; a hole's cells lie inside its rim (eval route 2: 0.4 m clearance let the
    0.9 m footprint's corner into a hole at 65.9 s)."""
    grow = math.sqrt(0.5) * footprint_m - clearance_m
    n = round(grow / resolution_m)
    if n <= 0 or not cells.any():
        return cells
    disk = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * n + 1, 2 * n + 1))
    return cv2.dilate(cells.view(np.uint8), disk).astype(np.bool_)


@njit
def _step_kernel(h, step_m, step32, obstacle, top):  # pragma: no cover - compiled
    """Per cell: hi, lo = max, min of the known heights in its 3x3 (cells off the grid left out).

    obstacle = known & (hi - lo > step_m) & (hi > -1e3) & (lo < 1e3), all float32 as numpy's
    ``cv2.dilate``/``cv2.erode`` version (an unknown neighbour counts as -1e4 for hi, +1e4 for lo);
    top (H, W) = hi at obstacle cells (the step's upper side), NaN elsewhere. Separable: the 3-max
    along each row, then over three rows (max and min are exact, so the order does not matter;
    at the grid's edges a cell counted twice in place of the missing one changes nothing).
    """
    n, m = h.shape
    if n == 0 or m == 0:
        return
    row_hi = np.empty((n, m), np.float32)  # (H, W) max over (i, j-1..j+1)
    row_lo = np.empty((n, m), np.float32)
    k_hi = np.empty(m, np.float32)  # (W,) one row's known heights, unknown = -1e4
    k_lo = np.empty(m, np.float32)  # unknown = +1e4
    for i in range(n):
        for j in range(m):
            z = h[i, j]
            known = np.isfinite(z)
            k_hi[j] = z if known else np.float32(-1e4)
            k_lo[j] = z if known else np.float32(1e4)
        row_hi[i, 0] = max(k_hi[0], k_hi[min(1, m - 1)])
        row_lo[i, 0] = min(k_lo[0], k_lo[min(1, m - 1)])
        for j in range(1, m - 1):
            row_hi[i, j] = max(max(k_hi[j - 1], k_hi[j]), k_hi[j + 1])
            row_lo[i, j] = min(min(k_lo[j - 1], k_lo[j]), k_lo[j + 1])
        row_hi[i, m - 1] = max(k_hi[m - 1], k_hi[max(m - 2, 0)])
        row_lo[i, m - 1] = min(k_lo[m - 1], k_lo[max(m - 2, 0)])
    s32 = np.float32(step_m)
    for i in range(n):
        a, b = max(i - 1, 0), min(i + 1, n - 1)  # rows off the grid left out (repeating one is the same)
        for j in range(m):
            hi = max(max(row_hi[a, j], row_hi[i, j]), row_hi[b, j])
            lo = min(min(row_lo[a, j], row_lo[i, j]), row_lo[b, j])
            d = hi - lo  # float32
            big = d > s32 if step32 else np.float64(d) > step_m
            ob = np.isfinite(h[i, j]) and big and hi > np.float32(-1e3) and lo < np.float32(1e3)
            obstacle[i, j] = ob
            top[i, j] = hi if ob else np.float32(np.nan)


@njit
def _carry_obstacles(
    obstacle,  # (h, w) old mask
    seen_s,  # (h, w) old last-seen times
    old_top,  # (h, w) old tops, NaN = none
    x_min,
    y_min,
    res,
    c,  # old base frame -> new base frame: rotation (c, s), translation (tx, ty)
    s,
    tx,
    ty,
    nx_min,
    ny_min,
    inv_res,
    scan_h,  # (H, W) the newest scan's own heights, NaN = no return
    now,
    oldest,
    step_m,
    seen,  # (H, W) out: last-seen time, max over everything that lands in a cell
    top,  # (H, W) out: top, fmax over the same
):  # pragma: no cover - compiled
    """`remember_obstacles`' per-cell pass: move each remembered obstacle cell into the new grid."""
    h, w = obstacle.shape
    nh, nw = seen.shape
    for i in range(h):
        for j in range(w):
            if not obstacle[i, j] or not seen_s[i, j] >= oldest:
                continue
            px = x_min + (i + 0.5) * res
            py = y_min + (j + 0.5) * res
            fx = math.floor((tx + c * px - s * py - nx_min) * inv_res)
            fy = math.floor((ty + s * px + c * py - ny_min) * inv_res)
            if not (0 <= fx < nh and 0 <= fy < nw):
                continue
            jx, jy = int(fx), int(fy)
            t = seen_s[i, j]
            z_top = old_top[i, j]
            h_now = scan_h[jx, jy]
            if np.isfinite(h_now):
                if not h_now >= z_top - step_m:  # seen lower than its top (or no top known): free
                    continue
                t, z_top = now, h_now  # still there: seen now, at its height now
            if t > seen[jx, jy]:
                seen[jx, jy] = t
            if np.isnan(top[jx, jy]) or z_top > top[jx, jy]:  # fmax: a NaN side takes the other
                top[jx, jy] = z_top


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
    seen = np.full(new.obstacle.shape, -np.inf, np.float32)  # (H, W) -inf: free
    seen[new.obstacle] = np.float32(now)
    top = new.top_m.copy() if new.top_m is not None else np.full(new.obstacle.shape, np.nan, np.float32)
    if old is not None and old.seen_s is not None and memory_s > 0:
        rel = old.pose.relative_to(new.pose)  # the old base frame in the new one
        old_top = old.top_m if old.top_m is not None else np.full(old.obstacle.shape, np.nan, np.float32)
        _carry_obstacles(
            old.obstacle,
            old.seen_s,
            old_top,
            old.x_min_m,
            old.y_min_m,
            old.resolution_m,
            math.cos(rel.yaw_rad),
            math.sin(rel.yaw_rad),
            rel.x_m,
            rel.y_m,
            new.x_min_m,
            new.y_min_m,
            1.0 / new.resolution_m,
            scan_h,
            np.float32(now),
            np.float32(now - memory_s),
            np.float32(step_m),
            seen,
            top,
        )
    obstacle = np.isfinite(seen)
    return with_obstacles(new, obstacle, seen, top)  # top is NaN wherever the cell is free


def warm_obstacle_map() -> ObstacleMap:
    """An obstacle map built as the observation task builds one: from a float32 scan's elevation
    map, carried once (the remembered cells), for the warm functions of this module and the DWA."""
    from semnav.config.schema import ElevationConfig
    from semnav.selection.elevation import build_elevation_map

    cloud = np.random.default_rng(0).uniform(-1, 1, (8, 4)).astype(np.float32)  # (N, 4)
    emap = build_elevation_map(cloud, ElevationConfig(), 0.5)
    x0, y0 = emap.origin_m
    om = obstacle_map_from_heights(emap.height_m, x0, y0, emap.resolution_m, Pose2D(0.0, 0.0, 0.0))
    return remember_obstacles(
        om, emap.height_m, remember_obstacles(om, emap.height_m, None, 0.0, 1.0), 0.1, 1.0
    )


@warms
def _warm() -> None:
    """The observation task's step test and carried cells; the local planners' clearance look-ups."""
    om = warm_obstacle_map()
    origin = Pose2D(0.0, 0.0, 0.0)
    om.clearance_from_pose(origin, np.zeros((1, 13, 2)))  # (K, S, 2) as the DWA's rollouts
    om.least_clearance_from_pose(origin, np.zeros((1, 2)))
    # `remember_holes`' test of a held cell's near side (only a held hole reaches it)
    h = np.zeros((3, 3), np.float32)
    hit = np.zeros(1, np.bool_)
    idx = np.ones(1, np.int64)
    _front_kernel(h, h, GAP_RIM_M, -1.5, -1.5, 1.0, 0.0, 0.0, 0.5, idx, idx, hit)
