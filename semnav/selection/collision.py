"""Collision filter, Eq. (filtro-col), for all K candidates at once.

    theta_i = atan2(z_i - z_{i-1}, sqrt(dx^2 + dy^2)),   discard the trajectory if any theta_i > theta_max,

with z_i the maximum elevation inside the robot's square footprint d_foot centred on the path.

How this module applies the equation
------------------------------------
* **Footprint max.** ``z`` at a path point is the maximum of the elevation map over the axis-aligned
  square of side d_foot centred on it, read from `footprint_max_map`, a max filter of the map
  computed once per map (cv2.dilate). A footprint with no known cell is *unknown*; a partly known
  one uses its known cells.
* **Densification.** Each path (the robot's position, then its T waypoints) is resampled every
  ``densify_step_m`` of arc length (0.1 m by default, one map cell), so a thin pole between two
  waypoints 1 s (up to 2 m) apart is inside some sample's footprint and is not skipped.
* **Slope baseline.** The paper takes theta between consecutive waypoints, which makes the blocked
  step height scale with speed (a 0.5 m wall passes a 1.5 m segment at theta_max = 25 deg). Here
  z_{i-1} is the footprint max ``slope_baseline_m`` (default 0.9 m, one robot length) behind along
  the path, i.e. the pitch the robot would take with its rear there and its front at z_i. On a
  uniform ramp this gives exactly the ramp angle; a step of height h is blocked when
  atan(h / slope_baseline_m) > theta_max (h > 0.42 m at 25 deg). Behind the robot's start the
  ground is taken at z = 0 (the base frame's ground plane), and the robot's own footprint at the
  start counts as ground (the LiDAR does not see under the robot; any return there is the robot).
* **Off-map tails.** With the ``free`` policy a path is sampled only up to the end of its last
  segment that can touch the map (one whose two ends are not beyond the same edge): the rest is
  unknown and can never collide. This skips the ~25% of samples past the map's far edge on 2 m/s
  paths; a path that leaves the map and comes back is still sampled through its return.
* **Unknown footprints** follow ``CollisionConfig.unknown``: ``free`` skips them and measures the
  next slope from the last known point, over the true distance; ``blocked`` makes them collide;
  ``blocked_beyond`` makes them collide only farther than ``range_m`` from the robot. Points off the
  map are unknown.
* Only climbs are tested (theta > theta_max, signed as in the paper); drops are not.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from semnav.selection.elevation import ElevationMap

if TYPE_CHECKING:
    from semnav.config.schema import CollisionConfig


@dataclass(frozen=True)
class FootprintMap:
    """Max filter of an elevation map over the robot's square footprint (computed once per map)."""

    z_max_m: NDArray[np.float32]  # (n_x, n_y) max known height in the footprint [m]; NaN = none known
    origin_m: tuple[float, float]  # as the source `ElevationMap`
    resolution_m: float
    footprint_m: float  # d_foot [m]
    kernel_cells: int  # odd side of the square kernel [cells]


def footprint_max_map(emap: ElevationMap, footprint_m: float) -> FootprintMap:
    """z_i of Eq. (filtro-col) for every cell: max elevation in the d_foot square centred there.

    The kernel is the odd number of cells closest to d_foot / resolution (9 for 0.9 m at 0.1 m).
    """
    if footprint_m <= 0:
        raise ValueError(f"footprint_m must be positive, got {footprint_m}")
    n = max(1, 2 * round(footprint_m / emap.resolution_m / 2.0 - 0.5) + 1)
    lowest = np.finfo(np.float32).min  # unknown; also cv2's border value for dilate
    filled = np.where(np.isnan(emap.height_m), lowest, emap.height_m).astype(np.float32)
    z = cv2.dilate(filled, np.ones((n, n), np.uint8))
    z[z <= lowest] = np.nan
    return FootprintMap(z, emap.origin_m, emap.resolution_m, float(footprint_m), int(n))


@dataclass(frozen=True)
class CollisionResult:
    feasible: NDArray[np.bool_]  # (K,) no tested slope above theta_max and no blocking unknown
    first_collision: NDArray[np.int64]  # (K,) index of the first waypoint whose segment collides; -1 none
    max_slope_rad: NDArray[np.float64]  # (K,) steepest measured climb [rad]; NaN if no known sample
    step_m: float  # densification step along the path [m]
    baseline_m: float  # slope baseline actually used (a whole number of steps) [m]
    n_samples: int  # samples per trajectory, S


#: Arc length beyond which a path is not sampled and its waypoints collide [m]. Twelve waypoints at
#: 2 m/s span 24 m; a longer path is malformed, and this bounds the work per call.
MAX_PATH_LENGTH_M = 100.0


def _check_trajectories(trajs_xy: ArrayLike) -> NDArray[np.float64]:
    t = np.asarray(trajs_xy, dtype=np.float64)
    if t.ndim != 3 or t.shape[2] < 2 or t.shape[1] < 1:
        raise ValueError(f"trajectories: expected shape (K, T >= 1, 2 or 3) in the base frame, got {t.shape}")
    return t[:, :, :2]


def _gather(
    img: NDArray[np.float32], rows: NDArray[np.float32], cols: NDArray[np.float32]
) -> NDArray[np.float32]:
    """``img[rows, cols]`` for integer-valued float32 index arrays, NaN where off the image.

    cv2.remap with nearest interpolation is a 3-5x faster gather than numpy fancy indexing here;
    the indices are whole numbers, so its rounding never applies. ``img`` may have up to 4 channels.
    """
    return cv2.remap(img, cols, rows, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)


def _cummax_rows(a: NDArray[np.int32]) -> NDArray[np.int32]:
    """Running max down axis 0 (a[i] = max(a[0..i])), as a doubling scan with two buffers.

    About 2x faster than np.maximum.accumulate(axis=0) on (S, K) arrays of this size.
    """
    a = a.copy()
    b = np.empty_like(a)
    k = 1
    while k < a.shape[0]:
        np.maximum(a[k:], a[:-k], out=b[k:])
        b[:k] = a[:k]
        a, b = b, a
        k *= 2
    return a


def _sampled_length(
    pts: NDArray[np.float64], cum: NDArray[np.float64], fmap: FootprintMap, cfg: CollisionConfig
) -> float:
    """Arc length [m] that must be sampled: every path's length, except that with the ``free`` policy a
    path ends at its last segment that can touch the map (a segment whose two ends lie beyond the
    same edge of the map cannot)."""
    if cfg.unknown.mode != "free":
        return float("inf")
    x0, y0 = fmap.origin_m
    n_x, n_y = fmap.z_max_m.shape
    x1, y1 = x0 + n_x * fmap.resolution_m, y0 + n_y * fmap.resolution_m
    x, y = pts[..., 0], pts[..., 1]  # (K, T+1)
    # Cohen-Sutherland out-codes: a segment whose two ends share a bit lies beyond that edge.
    code = (x < x0).view(np.uint8) | ((x >= x1).view(np.uint8) << 1)
    code |= ((y < y0).view(np.uint8) << 2) | ((y >= y1).view(np.uint8) << 3)  # (K, T+1)
    off = (code[:, :-1] & code[:, 1:]) != 0  # (K, T) segment cannot touch the map
    T = off.shape[1]
    touching = ~off
    last = np.where(touching.any(axis=1), T - 1 - np.argmax(touching[:, ::-1], axis=1), -1)  # (K,)
    return float(cum[np.arange(len(last)), last + 1].max())


def collision_filter(
    trajs_xy: ArrayLike,
    fmap: FootprintMap,
    cfg: CollisionConfig,
    start_xy: tuple[float, float] = (0.0, 0.0),
) -> CollisionResult:
    """Eq. (filtro-col) over all K trajectories, densified along the path (see the module notes).

    Args:
        trajs_xy: (K, T, 2) waypoints in the base frame [m] (a 3rd column, if any, is ignored),
            excluding the robot's current position, which is ``start_xy``.
        fmap: `footprint_max_map` of the current elevation map.
        cfg: theta_max, densification step, slope baseline and unknown-cell policy.
    Returns:
        `CollisionResult`. A NaN/Inf waypoint, or one farther than `MAX_PATH_LENGTH_M` along the
        path, collides.
    """
    w = _check_trajectories(trajs_xy)  # (K, T, 2)
    K, T, _ = w.shape
    step = float(cfg.densify_step_m)
    m = max(1, round(cfg.slope_baseline_m / step))  # slope baseline [samples]
    if K == 0:
        empty = np.zeros(0)
        return CollisionResult(empty.astype(bool), empty.astype(np.int64), empty, step, m * step, 0)

    # --- path geometry per segment, (K, T) ------------------------------------------------------------
    bad_wp = ~np.isfinite(w[..., 0] + w[..., 1])  # (K, T); the sum is finite iff both are
    if bad_wp.any():
        w = np.where(bad_wp[:, :, None], 0.0, w)
    pts = np.concatenate([np.broadcast_to(np.asarray(start_xy, float), (K, 1, 2)), w], axis=1)  # (K, T+1, 2)
    seg = np.diff(pts, axis=1)  # (K, T, 2)
    seg_len = np.hypot(seg[..., 0], seg[..., 1])  # (K, T)
    cum = np.zeros((K, T + 1))
    np.cumsum(seg_len, axis=1, out=cum[:, 1:])  # (K, T+1) arc length at each path point [m]
    bad_wp |= cum[:, 1:] > MAX_PATH_LENGTH_M
    length = np.minimum(cum[:, -1], MAX_PATH_LENGTH_M)  # (K,)
    # Samples at s = 0, step, 2 step, ... With the `free` policy, a path's tail beyond its last segment
    # that can touch the map is unknown and can never collide, so it is not sampled.
    S = int(np.floor(min(length.max(), _sampled_length(pts, cum, fmap, cfg)) / step + 1e-9)) + 1

    # --- resample every path each `step` of arc length, layout (S, K) --------------------------------
    # Segment of each sample: mark the first sample past each inner path point, then count the marks.
    first_after = np.minimum(np.ceil(cum[:, 1:T] / step - 1e-9), S).astype(np.intp)  # (K, T-1)
    marks = np.bincount((first_after * K + np.arange(K)[:, None]).ravel(), minlength=(S + 1) * K)
    idx_dtype = np.uint8 if T < 256 else np.int32
    seg_idx = np.cumsum(marks[: S * K].reshape(S, K).astype(idx_dtype), axis=0, dtype=idx_dtype)  # (S, K)
    # On segment j, p(s) = a_j + s u_j with u_j its unit direction and a_j = p_j - cum_j u_j. Both are
    # taken in map-cell units, as (T, K) tables per component, and read per sample with cv2.remap
    # (row = segment index, column = trajectory), so that p(s) is directly a remap map.
    inv_len = np.divide(1.0, seg_len, out=np.zeros_like(seg_len), where=seg_len > 0)
    unit = seg * inv_len[..., None]  # (K, T, 2) (x, y)
    a = pts[:, :-1] - cum[:, :-1, None] * unit  # (K, T, 2) [m]
    inv_res = 1.0 / fmap.resolution_m
    x0, y0 = fmap.origin_m
    table = np.empty((T, K, 4), np.float32)  # one 4-channel image, read by a single remap
    table[..., 0] = ((a[..., 1] - y0) * inv_res).T  # map column j <- y
    table[..., 1] = ((a[..., 0] - x0) * inv_res).T  # map row i <- x
    table[..., 2] = (unit[..., 1] * inv_res).T
    table[..., 3] = (unit[..., 0] * inv_res).T
    cols = np.ascontiguousarray(np.broadcast_to(np.arange(K, dtype=np.float32), (S, K)))
    per_sample = _gather(table, seg_idx.astype(np.float32), cols)  # (S, K, 4)
    a_col, a_row = per_sample[..., 0], per_sample[..., 1]
    col, row = per_sample[..., 2].copy(), per_sample[..., 3].copy()  # (S, K) contiguous
    # Arc length of each sample, held at the path's end: samples past a shorter path's end sit on
    # its last waypoint and re-test it.
    s = np.minimum(np.arange(S, dtype=np.float32)[:, None] * np.float32(step), length.astype(np.float32))
    np.multiply(col, s, out=col)  # sample position a + s u, in cells
    np.add(col, a_col, out=col)
    np.multiply(row, s, out=row)
    np.add(row, a_row, out=row)
    r2 = None
    if cfg.unknown.mode == "blocked_beyond":  # squared distance from the robot [m^2]
        xs = row * np.float32(fmap.resolution_m) + np.float32(x0)
        ys = col * np.float32(fmap.resolution_m) + np.float32(y0)
        r2 = xs * xs + ys * ys
    np.floor(col, out=col)  # (S, K) map cell (i = row, j = col) of each sample
    np.floor(row, out=row)

    # --- footprint max at every sample (NaN = unknown or off the map) --------------------------------
    # z has m rows of ground (z = 0) behind the start: the robot stands on the ground plane there.
    z = np.zeros((m + S, K), np.float32)  # (m+S, K)
    cv2.remap(
        fmap.z_max_m,
        col,
        row,
        cv2.INTER_NEAREST,
        dst=z[m:],
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=np.nan,
    )
    z[m] = 0.0  # the robot's own footprint is the ground it stands on
    known = ~np.isnan(z)  # (m+S, K)

    # --- Eq. (filtro-col) over the slope baseline ------------------------------------------------------
    # Reference for row r: the last known row at or before r - m, at its true distance.
    rows = np.arange(m + S, dtype=np.int32)[:, None]
    last_known = _cummax_rows(rows * known)  # (m+S, K)
    ref = last_known[:S]  # (S, K) reference row of samples m..m+S-1
    z_ref = _gather(z, ref.astype(np.float32), cols)  # never a NaN
    d_ref = (rows[m:] - ref).astype(np.float32) * np.float32(step)  # (S, K) >= m step
    rise = z[m:] - z_ref  # (S, K); NaN where unknown
    tan_max = np.float32(np.tan(np.radians(cfg.theta_max_deg)))
    steep = rise > tan_max * d_ref  # (S, K)
    if cfg.unknown.mode == "blocked":
        steep |= ~known[m:]
    elif r2 is not None:
        steep |= ~known[m:] & (r2 > np.float32(cfg.unknown.range_m**2))

    # --- outputs per trajectory ----------------------------------------------------------------------
    any_steep = steep.any(axis=0)  # (K,)
    s_first = np.where(any_steep, np.minimum(np.argmax(steep, axis=0) * step, length), np.inf)  # (K,) [m]
    # The waypoint that ends the segment holding the first colliding sample.
    wp_steep = np.minimum((cum[:, 1:] < s_first[:, None] - 1e-9).sum(axis=1), T - 1)
    wp_steep = np.where(any_steep, wp_steep, T)
    wp_bad = np.where(bad_wp.any(axis=1), np.argmax(bad_wp, axis=1), T)
    first = np.minimum(wp_steep, wp_bad)
    hit = first < T
    max_tan = np.fmax.reduce(rise[1:] / d_ref[1:], axis=0) if S > 1 else np.full(K, np.nan)
    max_slope = np.arctan(max_tan.astype(np.float64))
    return CollisionResult(~hit, np.where(hit, first, -1).astype(np.int64), max_slope, step, m * step, S)


def collision_filter_map(
    trajs_xy: ArrayLike,
    emap: ElevationMap,
    footprint_m: float,
    cfg: CollisionConfig,
) -> CollisionResult:
    """`collision_filter` with the footprint max filter computed here (one map, one batch)."""
    return collision_filter(trajs_xy, footprint_max_map(emap, footprint_m), cfg)
