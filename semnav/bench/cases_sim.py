"""Bench cases of the simulator and the data generator: `sim_lidar`, `sim_camera`, `datagen`.

Baselines are the straightforward version of the same computation, measured in the same run:
a vectorised 3-D ray march of every ray at the grid resolution (no column trick), on a subset of
the rays and scaled to the full count (the march costs the same per ray); for datagen, the same
sample builder with the LiDAR cast to its full 60 m range before the crop.
"""

from __future__ import annotations

import math
import statistics
import time
from typing import Any

import numpy as np

from semnav.bench import BenchCase, BenchContext
from semnav.config import RootConfig

_WORLD_SIZE_M = 120.0


def _world(cfg: RootConfig) -> Any:
    from semnav.sim.worldgen import generate_world

    return generate_world(cfg.sim, "campus", 11, size_m=_WORLD_SIZE_M)


def _busy_pose(world: Any) -> tuple[float, float, float]:
    """A pose in the middle of the world looking across the most trees (a fair, hard view)."""
    cx, cy = world.size_m[0] / 2, world.size_m[1] / 2
    return (cx, cy, 0.5)


def naive_march(
    world: Any, origin: np.ndarray, dirs: np.ndarray, max_range_m: float, step_m: float, chunk: int = 4096
) -> np.ndarray:
    """Baseline: march every ray (R, 3) in 3-D at a fixed step; first sample inside a solid column
    or a canopy. Returns the hit distance (R,), inf on a miss."""
    res = world.resolution_m
    h, w = world.shape
    surf = world.surface_m.ravel()
    bot = world.canopy_bottom_m.ravel()
    top = world.canopy_top_m.ravel()
    t = np.arange(step_m, max_range_m, step_m)  # (S,)
    out = np.full(dirs.shape[0], np.inf)
    for a in range(0, dirs.shape[0], chunk):
        d = dirs[a : a + chunk]
        p = origin[None, None, :] + d[:, None, :] * t[None, :, None]  # (r, S, 3)
        i = np.clip((p[..., 1] / res).astype(np.int64), 0, h - 1)
        j = np.clip((p[..., 0] / res).astype(np.int64), 0, w - 1)
        f = i * w + j
        inside = (p[..., 2] <= surf[f]) | ((p[..., 2] >= bot[f]) & (p[..., 2] <= top[f]))
        first = inside.argmax(axis=1)
        hit = inside[np.arange(len(d)), first]
        out[a : a + chunk] = np.where(hit, t[first], np.inf)
    return out


def _timed(fn: Any, repeats: int) -> float:
    return _timed2(fn, repeats)[0]


def _timed2(fn: Any, repeats: int) -> tuple[float, float]:
    """Median wall-clock and median CPU (process) time of `fn` [ms].

    The simulator is single-threaded numpy, so its CPU time is its cost on one core; on a shared
    machine the wall-clock time also counts the waits for a core, the CPU time does not.
    """
    fn()
    wall, cpu = [], []
    for _ in range(max(1, repeats)):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        cpu.append((time.process_time() - c0) * 1e3)
        wall.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(wall), statistics.median(cpu)


def _lidar(ctx: BenchContext) -> dict[str, Any]:
    from semnav.sim.lidar import LidarSim

    cfg = ctx.cfg
    world = _world(cfg)
    lidar = LidarSim(cfg.lidar, cfg.sim)
    pose = _busy_pose(world)
    rng = np.random.default_rng(0)
    ms, cpu_ms = _timed2(lambda: lidar.scan(world, pose, 0.0, rng), 3 if ctx.quick else ctx.repeats)
    # Baseline on every 16th column (all beams), scaled to the whole scan.
    cols = np.arange(0, cfg.lidar.columns, 16)
    az = lidar.col_az[cols] + pose[2]
    m = lidar.slope[cols]  # (c, B)
    horiz = 1.0 / np.sqrt(1.0 + m * m)
    dirs = np.stack([np.cos(az)[:, None] * horiz, np.sin(az)[:, None] * horiz, m * horiz], axis=-1).reshape(
        -1, 3
    )
    o = np.array(
        [
            pose[0] + 0.1 * math.cos(pose[2]),
            pose[1] + 0.1 * math.sin(pose[2]),
            float(world.ground_at(np.array(pose[:2]))) + 0.85,
        ]
    )
    base = _timed(
        lambda: naive_march(world, o, dirs, cfg.lidar.max_range_m, world.resolution_m), 1 if ctx.quick else 3
    )
    n = len(lidar.scan(world, pose, 0.0, rng))
    return {
        "ms": ms,
        "baseline_ms": base * cfg.lidar.columns / len(cols),
        "baseline": f"naive 3-D march of every ray at {world.resolution_m:g} m steps (1/16 of the columns, scaled)",
        "notes": f"{cfg.lidar.beams}x{cfg.lidar.columns} rays, {cfg.lidar.max_range_m:g} m, campus world {_WORLD_SIZE_M:g} m; {n} returns",
        "returns": n,
        "cpu_ms": round(cpu_ms, 2),
    }


def _camera(ctx: BenchContext) -> dict[str, Any]:
    from semnav.camera import CameraModel
    from semnav.sim.camera_render import CameraRenderer, scaled_camera

    cfg = ctx.cfg
    world = _world(cfg)
    cam = CameraModel.from_config(cfg.camera)
    r = CameraRenderer(cam, cfg.sim)
    pose = _busy_pose(world)
    reps = 3 if ctx.quick else ctx.repeats
    ms, cpu_ms = _timed2(lambda: r.render(world, pose), reps)
    _, cls_cpu_ms = _timed2(lambda: r.render_classes(world, pose), reps)
    half = CameraRenderer(scaled_camera(cam, 0.5), cfg.sim)
    _, half_cpu_ms = _timed2(lambda: half.render(world, pose), reps)
    rays = cam.pixel_rays().reshape(-1, 3)[::64]
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dirs = np.stack([c * rays[:, 0] - s * rays[:, 1], s * rays[:, 0] + c * rays[:, 1], rays[:, 2]], axis=1)
    ce = cam.center_robot
    o = np.array(
        [
            pose[0] + c * ce[0] - s * ce[1],
            pose[1] + s * ce[0] + c * ce[1],
            float(world.ground_at(np.array(pose[:2]))) + ce[2],
        ]
    )
    base = _timed(
        lambda: naive_march(world, o, dirs, cfg.sim.camera_max_range_m, world.resolution_m),
        1 if ctx.quick else 3,
    )
    return {
        "ms": ms,
        "baseline_ms": base * 64,
        "baseline": "naive 3-D march of every pixel ray at 0.1 m steps, hit only, no shading (1/64 of the pixels, scaled)",
        "notes": f"{cfg.camera.width_px}x{cfg.camera.height_px} RGB + class + depth, {cfg.sim.camera_max_range_m:g} m",
        "cpu_ms": round(cpu_ms, 2),
        "classes_only_cpu_ms": round(cls_cpu_ms, 2),
        "half_res_cpu_ms": round(half_cpu_ms, 2),
    }


def _datagen(ctx: BenchContext) -> dict[str, Any]:
    from semnav.config import with_overrides
    from semnav.data.datagen import SampleBuilder

    cfg = ctx.cfg
    world = _world(cfg)
    n = 6 if ctx.quick else 40

    def per_sample_ms(c: RootConfig, lidar_range: float | None) -> float:
        b = SampleBuilder(c, world, 0, np.random.default_rng(0))
        if lidar_range is not None:
            from semnav.sim.lidar import LidarSim

            b.lidar = LidarSim(c.lidar, c.sim, max_range_m=lidar_range)
        route = None
        for k in range(20):
            route = b.route(k)
            if route is not None and route.t_s[-1] > n * c.labels.sample_dt_s:
                break
        assert route is not None, "no route found in the bench world"
        b.samples_of_route(route, 0, 2)  # warm-up: one-time tables (Dijkstra grid layout)
        t0, c0 = time.perf_counter(), time.process_time()
        made = b.samples_of_route(route, 0, n)
        cpu_ms.append((time.process_time() - c0) * 1e3 / max(1, len(made)))
        return (time.perf_counter() - t0) * 1e3 / max(1, len(made))

    cpu_ms: list[float] = []
    fast = per_sample_ms(cfg, None)
    base = per_sample_ms(with_overrides(cfg, []), cfg.lidar.max_range_m)
    return {
        "ms": fast,
        "baseline_ms": base,
        "baseline": "the same sample builder with the LiDAR cast to its full range before the crop",
        "notes": "ms per sample, one core: 3 scans + voxelising + Dijkstra futures + map crop",
        "samples_per_s": round(1e3 / fast, 1),
        "cpu_ms": round(cpu_ms[0], 2),
        "cpu_samples_per_s": round(1e3 / cpu_ms[0], 1),
    }


CASES: list[BenchCase] = [
    BenchCase("sim_lidar", baseline="naive 3-D ray march", custom=_lidar),
    BenchCase("sim_camera", baseline="naive 3-D ray march", custom=_camera),
    BenchCase("datagen", baseline="full-range LiDAR", custom=_datagen),
]
