"""A tiny datagen-format data set with known geometry, for the NaVAE tests (no simulator needed).

Each sample: flat ground (traversable, class pavement) with a wall (strict) across part of the
map ahead; LiDAR points on the ground and on the wall face; ground-truth futures that fan out
through the free side of the map at 1 m/s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from semnav.data.format import (
    FORMAT_NAME,
    FORMAT_VERSION,
    SampleDims,
    sample_schema,
    write_manifest,
    write_shard,
)
from semnav.sim.classes import SimClass

DIMS = SampleDims(n_clouds=3, n_points=256, history_states=10, max_paths=4, n_waypoints=12, semmap_cells=90)


def wall_cells(side: float) -> np.ndarray:
    """(90, 90) bool: a wall from x = 5 to 6 m, covering y on one side (side = +1: y > -1 m)."""
    res, x_min, y_min = 0.2, -1.0, -9.0
    xc = x_min + (np.arange(90) + 0.5) * res
    yc = y_min + (np.arange(90) + 0.5) * res
    x, y = np.meshgrid(xc, yc, indexing="ij")
    return (x > 5.0) & (x < 6.0) & (side * y > -1.0)


def make_sample(rng: np.random.Generator, world: int, d: SampleDims = DIMS) -> dict[str, np.ndarray]:
    side = 1.0 if rng.random() < 0.5 else -1.0
    wall = wall_cells(side)
    p = d.n_points
    n_wall = p // 4
    clouds = np.zeros((d.n_clouds, p, 4), np.float32)
    labels = np.zeros((d.n_clouds, p), np.uint8)
    for c in range(d.n_clouds):
        gx = rng.uniform(-1, 17, p - n_wall)
        gy = rng.uniform(-9, 9, p - n_wall)
        wx = rng.uniform(5.0, 5.2, n_wall)
        wy = side * rng.uniform(-1.0, 9.0, n_wall)
        wz = rng.uniform(0.0, 1.0, n_wall)
        clouds[c, :, 0] = np.concatenate([gx, wx])
        clouds[c, :, 1] = np.concatenate([gy, wy])
        clouds[c, :, 2] = np.concatenate([rng.normal(0, 0.02, p - n_wall), wz])
        clouds[c, :, 3] = rng.uniform(0, 1, p)
        labels[c] = np.concatenate([np.ones(p - n_wall), np.zeros(n_wall)]).astype(np.uint8)
    t = np.arange(1, d.n_waypoints + 1, dtype=np.float32)
    # futures pass the wall on its open side: heading away from the wall's side
    headings = -side * rng.uniform(0.25, 0.7, d.max_paths)
    n_fut = int(rng.integers(1, d.max_paths + 1))
    futures = np.zeros((d.max_paths, d.n_waypoints, 2), np.float32)
    for m in range(n_fut):
        futures[m, :, 0] = np.cos(headings[m]) * t
        futures[m, :, 1] = np.sin(headings[m]) * t
    vel = np.diff(futures, axis=1, prepend=np.zeros((d.max_paths, 1, 2), np.float32))
    mask = np.arange(d.max_paths) < n_fut
    states = np.zeros((d.history_states, 4), np.float32)
    states[:, 0] = np.arange(-d.history_states + 1, 1) * 0.5
    states[:, 2] = 1.0
    classes = np.where(wall, int(SimClass.WALL), int(SimClass.PAVEMENT)).astype(np.uint8)
    return {
        "clouds": clouds,
        "cloud_labels": labels,
        "cloud_label_mask": np.ones((d.n_clouds, p), bool),
        "cloud_classes": np.where(labels == 1, int(SimClass.PAVEMENT), int(SimClass.WALL)).astype(np.uint8),
        "states": states,
        "goal_polar": np.array([15.0, -side * 0.4], np.float32),
        "futures": futures,
        "future_vel": vel.astype(np.float32),
        "future_mask": mask,
        "n_futures": np.int32(n_fut),
        "driven_future": futures[0].copy(),
        "semmap_cost": np.where(wall, 3.0, 0.0).astype(np.float32),
        "semmap_classes": classes,
        "pose_world": np.zeros(3, np.float32),
        "world_index": np.int32(world),
        "route_index": np.int32(0),
        "t_s": np.float32(0.0),
    }


def write_dataset(
    out: Path, n_samples: int = 24, n_worlds: int = 4, seed: int = 0, shard_size: int = 12
) -> Path:
    rng = np.random.default_rng(seed)
    out.mkdir(parents=True, exist_ok=True)
    samples = [make_sample(rng, i % n_worlds) for i in range(n_samples)]
    shards = []
    for k in range(0, n_samples, shard_size):
        name = f"shard_{k // shard_size:05d}.npz"
        n = write_shard(out / name, samples[k : k + shard_size], DIMS, compress=False)
        shards.append({"file": name, "n_samples": n})
    schema = {k: {"dtype": dt, "shape": list(sh)} for k, (dt, sh) in sample_schema(DIMS).items()}
    write_manifest(
        out,
        {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "schema": schema,
            "shards": shards,
            "semmap": {"resolution_m": 0.2, "size_m": 18.0, "x_min_m": -1.0},
        },
    )
    return out
