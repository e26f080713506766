"""Bench cases of trajectory selection (Sec. III-B): `elevation_map`, `collision_filter`, `costs`,
and this project's `keep_out`.

elevation_map     An OS1-64-sized scan (64 beams x 2,048 columns = 131,072 points, 2% NaN dropouts)
                  in the base frame -> max-height map, 18 m x 18 m at 0.1 m (build_elevation_map).
                  Baseline: a per-point Python loop doing the same (finite check, cell, canopy, max).
collision_filter  K = 200 x 12 waypoints (speeds 0.5-2 m/s) on that map: the footprint max filter
                  (cv2.dilate; it is per map and not shared, so it is timed here) plus Eq.
                  (filtro-col) densified every 0.1 m. Baseline: a per-trajectory Python loop with
                  the same densification, reading each sample's footprint max by slicing the map.
costs             The cost map from C = 8 class maps at the segmenter's output size, 352 x 352
                  (Eq. vlm_costmap), nearest-resized to the 640 x 480 image as the segmenter does,
                  ground placement, projection of the 200 x 12 waypoints, J(y') with the occlusion
                  mask, J_goal, the scorer sum and the feasible argmin. Baseline: np.argmax over the
                  classes, then a per-trajectory loop (project its waypoints, per-waypoint terms,
                  goal cost) and a Python min.
keep_out          Ours, not the paper's: one frame's keep-out pixels (a 1.5 m x 1.5 m hole 4-6 m ahead,
                  a 160 x 120 class map as the oracle's) put on the ground, merged into a memory
                  that holds the 10 frames before, and the 200 x 12 candidates' segments and side
                  lines looked up in it. Baseline: a Python dict of cells updated point by point,
                  and a per-candidate, per-sample loop of set look-ups.
The fast path and its baseline are checked to agree before timing.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from semnav.bench import BenchCase, BenchContext, Fn
from semnav.camera import CameraModel
from semnav.config.schema import RootConfig
from semnav.geometry import Pose2D
from semnav.selection.arcs import arc_fan
from semnav.selection.collision import collision_filter, footprint_max_map
from semnav.selection.costmap import cost_image
from semnav.selection.elevation import ElevationMap, build_elevation_map, grid_shape
from semnav.selection.keepout import KeepOutMemory, KeepOutProjector, ground_hits, keep_out_hits
from semnav.selection.scoring import score_candidates, select

SPEEDS_MPS = (0.5, 1.0, 1.5, 2.0)


def synthetic_scan(cfg: RootConfig, rng: np.random.Generator, columns: int = 2048) -> np.ndarray:
    """(64 * columns, 4) a spinning-LiDAR scan in the base frame: ground, boxes, a far tree line."""
    lid = cfg.lidar
    T = np.asarray(lid.T_base_lidar)
    h = T[2, 3]
    elev = np.radians(np.linspace(-lid.vertical_fov_deg / 2, lid.vertical_fov_deg / 2, lid.beams))
    az = np.linspace(-math.pi, math.pi, columns, endpoint=False)
    e, a = np.meshgrid(elev, az, indexing="ij")  # (64, columns)
    # Range to the ground for downward beams, to a tree line 25 m away otherwise.
    r = np.where(e < -1e-3, h / np.tan(-np.minimum(e, -1e-3)), 25.0)
    r = np.minimum(r, 25.0 / np.maximum(np.cos(e), 1e-3))
    # A few boxes: beams towards them stop at their face.
    for cx, cy, half, top in [
        (6.0, 1.5, 0.6, 1.0),
        (9.0, -3.0, 1.0, 0.4),
        (4.0, -1.0, 0.2, 2.0),
        (12.0, 4.0, 1.5, 3.0),
    ]:
        d = math.hypot(cx, cy) - half
        hit = (np.abs(np.angle(np.exp(1j * (a - math.atan2(cy, cx))))) < half / d) & (r > d)
        z_at = h + d * np.tan(e)
        r = np.where(hit & (z_at < top), d, r)
    r = r + rng.normal(0.0, lid.range_noise_m, r.shape)
    pts = np.stack([r * np.cos(e) * np.cos(a), r * np.cos(e) * np.sin(a), r * np.sin(e)], axis=-1).reshape(
        -1, 3
    )
    pts = pts @ T[:3, :3].T + T[:3, 3]
    cloud = np.concatenate([pts, rng.uniform(0, 1, (len(pts), 1))], axis=1).astype(np.float32)
    cloud[rng.random(len(cloud)) < 0.02, :3] = np.nan
    return cloud


# --------------------------------------------------------------------------------------------------
# Baselines: the straightforward per-point / per-trajectory loops
# --------------------------------------------------------------------------------------------------
def elevation_loop(points: np.ndarray, cfg: RootConfig) -> np.ndarray:
    e = cfg.elevation
    n_x, n_y = grid_shape(e)
    x0, y0, res = e.x_min_m, -e.width_m / 2.0, e.resolution_m
    cut = e.canopy_factor * cfg.robot.height_m
    height = np.full((n_x, n_y), np.nan, np.float32)
    for x, y, z in points[:, :3].tolist():
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)) or z > cut:
            continue
        i = math.floor((np.float32(x) - np.float32(x0)) * np.float32(1.0 / res))
        j = math.floor((np.float32(y) - np.float32(y0)) * np.float32(1.0 / res))
        if 0 <= i < n_x and 0 <= j < n_y:
            cur = height[i, j]
            if not cur >= z:  # also when cur is NaN
                height[i, j] = z
    return height


def collision_loop(trajs: np.ndarray, emap: ElevationMap, cfg: RootConfig) -> np.ndarray:
    """Per trajectory: densify, read the footprint max by slicing, test the slope over the baseline."""
    c = cfg.collision
    step = c.densify_step_m
    m = max(1, round(c.slope_baseline_m / step))
    tan_max = math.tan(math.radians(c.theta_max_deg))
    half = footprint_max_map(emap, cfg.robot.footprint_m).kernel_cells // 2
    h = emap.height_m
    n_x, n_y = h.shape
    x0, y0 = emap.origin_m
    feasible = np.ones(len(trajs), bool)
    for k, traj in enumerate(trajs):
        pts = np.vstack([[0.0, 0.0], traj])
        seg = np.diff(pts, axis=0)
        lens = np.hypot(seg[:, 0], seg[:, 1])
        cum = np.concatenate([[0.0], np.cumsum(lens)])
        zs: list[float] = []  # NaN where unknown
        n = math.floor(cum[-1] / step + 1e-9) + 1
        for s_i in range(n):
            s = s_i * step
            j = min(int(np.searchsorted(cum, s, side="right")) - 1, len(seg) - 1)
            t = (s - cum[j]) / lens[j] if lens[j] > 0 else 0.0
            x, y = pts[j] + t * seg[j]
            if s_i == 0:
                zs.append(0.0)
                continue
            i = math.floor((x - x0) / emap.resolution_m)
            jj = math.floor((y - y0) / emap.resolution_m)
            if not (0 <= i < n_x and 0 <= jj < n_y):
                zs.append(math.nan)
                continue
            win = h[max(0, i - half) : i + half + 1, max(0, jj - half) : jj + half + 1]
            zs.append(float(np.nanmax(win)) if np.isfinite(win).any() else math.nan)
        last_known = 0
        known_idx = [0] * n
        for s_i, z in enumerate(zs):
            if not math.isnan(z):
                last_known = s_i
            known_idx[s_i] = last_known
        for s_i, z in enumerate(zs):
            if math.isnan(z):
                continue
            r = s_i - m
            z_ref, d = (0.0, m * step) if r < 0 else (zs[known_idx[r]], (s_i - known_idx[r]) * step)
            if z - z_ref > tan_max * d:
                feasible[k] = False
                break
    return feasible


def costs_loop(
    probs: np.ndarray,
    class_costs: np.ndarray,
    trajs: np.ndarray,
    feasible: np.ndarray,
    camera: CameraModel,
    emap: ElevationMap,
    goal: np.ndarray,
    cfg: RootConfig,
) -> int | None:
    s = cfg.selection
    H, W = camera.image_shape
    img = cv2.resize(class_costs[np.argmax(probs, axis=0)], (W, H), interpolation=cv2.INTER_NEAREST)
    best, best_cost = None, math.inf
    for k, traj in enumerate(trajs):
        xyz = np.column_stack([traj, emap.ground_height(traj)])
        proj = camera.project(xyz)
        j_sem = 0.0
        for j in range(len(traj)):
            if proj.valid[j]:
                c = float(img[math.floor(proj.uv[j, 1] + 0.5), math.floor(proj.uv[j, 0] + 0.5)])
                c = s.occlusion_cost if c > s.occlusion_threshold else c
            else:
                c = s.out_of_image_cost
            j_sem += s.gamma ** (j + 1) * c
        end, prev = traj[-1], traj[-2]
        d = math.hypot(*(goal - end))
        err = math.atan2(goal[1] - end[1], goal[0] - end[0]) - math.atan2(end[1] - prev[1], end[0] - prev[0])
        err = (err + math.pi) % (2 * math.pi) - math.pi
        total = j_sem + s.alpha1 * math.log1p(d) + s.alpha2 * abs(err) / math.pi
        if feasible[k] and total < best_cost:
            best, best_cost = k, total
    return best


# --------------------------------------------------------------------------------------------------
# Cases
# --------------------------------------------------------------------------------------------------
def _scan_and_map(ctx: BenchContext) -> tuple[np.ndarray, ElevationMap]:
    cloud = synthetic_scan(ctx.cfg, np.random.default_rng(0))
    return cloud, build_elevation_map(cloud, ctx.cfg.elevation, ctx.cfg.robot.height_m)


def _candidates(cfg: RootConfig) -> np.ndarray:
    return arc_fan(cfg.generator.samples, cfg.model.n_waypoints, cfg.model.waypoint_dt_s, SPEEDS_MPS)


def _elevation_setup(ctx: BenchContext) -> tuple[Fn, Fn]:
    cloud, emap = _scan_and_map(ctx)
    ref = elevation_loop(cloud, ctx.cfg)
    if (
        not np.array_equal(np.isnan(ref), np.isnan(emap.height_m))
        or np.nanmax(np.abs(ref - emap.height_m)) > 0
    ):
        raise AssertionError("elevation_map: fast path and baseline disagree")
    cfg = ctx.cfg

    def fast() -> object:
        return build_elevation_map(cloud, cfg.elevation, cfg.robot.height_m)

    return fast, lambda: elevation_loop(cloud, cfg)


def _collision_setup(ctx: BenchContext) -> tuple[Fn, Fn]:
    _, emap = _scan_and_map(ctx)
    cfg = ctx.cfg
    trajs = _candidates(cfg)

    def fast() -> np.ndarray:
        fmap = footprint_max_map(emap, cfg.robot.footprint_m)
        return collision_filter(trajs, fmap, cfg.collision).feasible

    ok = fast()
    if not np.array_equal(ok, collision_loop(trajs, emap, cfg)):
        raise AssertionError("collision_filter: fast path and baseline disagree")
    if ok.all() or not ok.any():
        raise AssertionError("collision_filter: the bench scene should have both feasible and colliding arcs")
    return fast, lambda: collision_loop(trajs, emap, cfg)


def _costs_setup(ctx: BenchContext) -> tuple[Fn, Fn]:
    cfg = ctx.cfg
    _, emap = _scan_and_map(ctx)
    camera = CameraModel.from_config(cfg.camera)
    trajs = _candidates(cfg)
    feasible = collision_filter(trajs, footprint_max_map(emap, cfg.robot.footprint_m), cfg.collision).feasible
    rng = np.random.default_rng(1)
    H, W = camera.image_shape
    C = len(cfg.segmentation.classes)
    side = cfg.segmentation.clipseg.output_size_px
    # Smooth, CLIPSeg-like class maps at the segmenter's output size: coarse noise, upsampled,
    # through a sigmoid.
    low = rng.normal(0, 3, (C, 11, 11)).astype(np.float32)
    probs = np.stack([cv2.resize(m, (side, side), interpolation=cv2.INTER_CUBIC) for m in low])
    probs = (1.0 / (1.0 + np.exp(-probs))).astype(np.float32)  # (C, side, side)
    class_costs = np.array([c.cost for c in cfg.segmentation.classes], np.float32)
    goal = np.array([15.0, 4.0])

    def fast() -> int | None:
        # As the segmenter does: I_c at its output size, then nearest-resized to the image.
        img = cv2.resize(cost_image(probs, class_costs), (W, H), interpolation=cv2.INTER_NEAREST)
        scores = score_candidates(trajs, camera, img, goal, cfg.selection, emap)
        return select(scores.total, feasible)

    if fast() != costs_loop(probs, class_costs, trajs, feasible, camera, emap, goal, cfg):
        raise AssertionError("costs: fast path and baseline select different candidates")
    return fast, lambda: costs_loop(probs, class_costs, trajs, feasible, camera, emap, goal, cfg)


def _ground_rect_mask(
    camera: CameraModel, hw: tuple[int, int], x: tuple[float, float], y: tuple[float, float]
) -> np.ndarray:
    """(h, w) map pixels whose centre ray meets the ground inside the base-frame rectangle."""
    h, w = hw
    H, W = camera.image_shape
    uu, vv = np.meshgrid((np.arange(w) + 0.5) * W / w - 0.5, (np.arange(h) + 0.5) * H / h - 0.5)
    g, down = ground_hits(camera, np.stack([uu.ravel(), vv.ravel()], axis=1))
    inside = (g[:, 0] > x[0]) & (g[:, 0] < x[1]) & (g[:, 1] > y[0]) & (g[:, 1] < y[1])
    return (down & inside).reshape(h, w)


def keep_out_loop(
    cells: dict[tuple[int, int], tuple[float, int]],
    points: np.ndarray,
    pose: Pose2D,
    now: float,
    trajs: np.ndarray,
    n_samples: int,
    cfg: RootConfig,
) -> np.ndarray:
    """Baseline of the keep-out term: update the {cell: (last seen, frames)} dict point by point,
    then per candidate, per segment, per sample and side line, a set look-up. (K, T) hits."""
    sc = cfg.selection
    res = sc.keep_out_cell_m
    seen = {(math.floor(x / res), math.floor(y / res)) for x, y in pose.to_odom(points)}
    for cell in seen:
        cells[cell] = (now, cells.get(cell, (now, 0))[1] + 1)
    live = {
        c for c, (t, n) in cells.items() if t >= now - sc.keep_out_memory_s and n >= sc.keep_out_min_frames
    }
    c, s_ = math.cos(pose.yaw_rad), math.sin(pose.yaw_rad)
    K, T, _ = trajs.shape
    hits = np.zeros((K, T), bool)
    for i in range(K):
        ax, ay = 0.0, 0.0
        for j in range(T):
            bx, by = float(trajs[i, j, 0]), float(trajs[i, j, 1])
            dx, dy = bx - ax, by - ay
            length = max(math.hypot(dx, dy), 1e-9)
            nx, ny = -dy / length, dx / length
            for f in range(1, n_samples + 1):
                px, py = ax + f / n_samples * dx, ay + f / n_samples * dy
                for side in (0.0, -sc.keep_out_margin_m, sc.keep_out_margin_m):
                    qx, qy = px + side * nx, py + side * ny
                    ox, oy = pose.x_m + c * qx - s_ * qy, pose.y_m + s_ * qx + c * qy
                    if (math.floor(ox / res), math.floor(oy / res)) in live:
                        hits[i, j] = True
            ax, ay = bx, by
    return hits


def _keep_out_setup(ctx: BenchContext) -> tuple[Fn, Fn]:
    cfg = ctx.cfg
    sc = cfg.selection
    camera = CameraModel.from_config(cfg.camera)
    trajs = _candidates(cfg)
    proj = KeepOutProjector(camera, sc.keep_out_range_m)
    hole_odom = ((6.5, 8.0), (-0.75, 0.75))  # fixed on the ground; the robot drives toward it
    frames = []
    for k in range(11):
        pose = Pose2D(0.4 * k, 0.0, 0.0)
        x = (hole_odom[0][0] - pose.x_m, hole_odom[0][1] - pose.x_m)
        frames.append(
            (proj.ground_points(_ground_rect_mask(camera, (120, 160), x, hole_odom[1])), pose, 0.4 * k)
        )
    memory = KeepOutMemory(sc.keep_out_cell_m, sc.keep_out_memory_s, sc.keep_out_min_frames)
    cells: dict[tuple[int, int], tuple[float, int]] = {}
    for pts, pose, now in frames[:-1]:
        memory.update(pts, pose, now)
        keep_out_loop(cells, pts, pose, now, trajs[:1], 1, cfg)
    pts, pose, now = frames[-1]
    paths = np.concatenate([np.zeros((len(trajs), 1, 2)), trajs], axis=1)
    seg = np.diff(paths, axis=1)
    n_samples = max(1, math.ceil(float(np.hypot(seg[..., 0], seg[..., 1]).max()) / sc.keep_out_step_m))

    def fast() -> np.ndarray:
        return keep_out_hits(paths, memory.update(pts, pose, now), pose, sc)

    def baseline() -> np.ndarray:
        return keep_out_loop(dict(cells), pts, pose, now, trajs, n_samples, cfg)

    got, want = fast(), baseline()
    if not np.array_equal(got, want):
        raise AssertionError("keep_out: fast path and baseline disagree")
    if got.all() or not got.any():
        raise AssertionError("keep_out: the bench scene should have candidates over the hole and clear of it")
    return fast, baseline


CASES: list[BenchCase] = [
    BenchCase(
        "elevation_map",
        "per-point Python loop",
        _elevation_setup,
        notes="131,072-point OS1-64-like scan, 2% NaN; 18 m x 18 m at 0.1 m",
        baseline_repeats=3,
    ),
    BenchCase(
        "collision_filter",
        "per-trajectory Python loop, same densification",
        _collision_setup,
        notes="K=200 x 12, 0.5-2 m/s, step collision.densify_step_m (default 0.1 m); footprint max filter included",
        baseline_repeats=3,
    ),
    BenchCase(
        "costs",
        "np.argmax cost map + per-trajectory Python loop",
        _costs_setup,
        notes="C=8 class maps at 352x352 -> 640x480 cost image; projection, J, J_goal, argmin for K=200",
        baseline_repeats=6,
    ),
    BenchCase(
        "keep_out",
        "dict of cells + per-sample Python loop",
        _keep_out_setup,
        notes="ours: a hole's pixels on the ground, memory of 11 frames, K=200 x 12 segments x 3 lines",
        baseline_repeats=3,
    ),
]
