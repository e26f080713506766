"""Bench cases of semnav.models: `navae` (K = 200 candidates) and `obs_processing`.

navae           PointNet features + I_seg given, then the prior encoder, K = 200 prior samples
                decoded in one batch, and both filters (NavaeGenerator.generate).
                Baseline: the same network drawing the K samples one at a time.
obs_processing  3 raw OS1-64-sized clouds (65,536 points each) voxelised to N_p = 2,560, PointNet
                on the three clouds in one batch, and I_seg (scatter-mean + separable Gaussian).
                Baseline: the straightforward path: a shuffle + np.unique voxeliser, PointNet cloud
                by cloud, a per-point Python rasterisation loop and a dense 2-D (31 x 31) Gaussian
                convolution.
The shipped checkpoint (generator.checkpoint) is used when present, random weights otherwise
(the notes say which); timing does not depend on the weights.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from semnav.bench import BenchCase, BenchContext, Fn, median_ms
from semnav.models.heatmap import gaussian_kernel1d, segmentation_heatmap
from semnav.models.inference import GeneratorSettings, NavaeGenerator
from semnav.models.navae import NaVAE, NavaeConfig
from semnav.models.pointnet import PointNet


def _generator(ctx: BenchContext) -> tuple[NavaeGenerator, str]:
    cfg = ctx.cfg
    settings = GeneratorSettings.from_config(cfg.generator, cfg.robot.height_m, cfg.elevation.canopy_factor)
    settings = dataclasses.replace(settings, samples=cfg.generator.samples)
    path = Path(cfg.generator.checkpoint)
    if (path / "weights.safetensors").exists():
        return NavaeGenerator.from_checkpoint(
            path, settings=settings, device=ctx.device
        ), f"checkpoint {path}"
    torch.manual_seed(0)
    nv_cfg = NavaeConfig.from_model_config(cfg.model, cfg.robot.max_speed_mps)
    return NavaeGenerator(PointNet(nv_cfg.pointnet), NaVAE(nv_cfg), settings, ctx.device), "random weights"


def _inputs(ctx: BenchContext, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    m = ctx.cfg.model
    clouds = rng.uniform([-10, -10, -0.5, 0], [20, 10, 3, 1], (m.n_clouds, m.n_points, 4)).astype(np.float32)
    states = np.zeros((m.history_states, 4), np.float32)
    states[:, 0] = np.arange(-m.history_states + 1, 1) * 0.5
    states[:, 2] = 1.0
    return clouds, states, np.array([20.0, 0.3], np.float32)


def _navae_setup(ctx: BenchContext) -> tuple[Fn, Fn]:
    gen, _ = _generator(ctx)
    clouds, states, goal = _inputs(ctx, np.random.default_rng(0))
    obs = gen.process_observation(clouds)
    k = gen.settings.samples
    one = dataclasses.replace(gen.settings, samples=1)
    single = NavaeGenerator(gen.pointnet, gen.navae, one, str(gen.device))

    def fast() -> object:
        return gen.generate(obs, states, goal, seed=0)

    def baseline() -> object:
        return [single.generate(obs, states, goal, seed=i) for i in range(k)]

    return fast, baseline


def _raw_clouds(ctx: BenchContext, rng: np.random.Generator) -> list[np.ndarray]:
    """OS1-64-sized scans (64 x 1024 points): ground around the robot plus some walls."""
    n = ctx.cfg.lidar.beams * ctx.cfg.lidar.columns
    out = []
    for _ in range(ctx.cfg.model.n_clouds):
        r = rng.uniform(0.5, 40.0, n)
        a = rng.uniform(-np.pi, np.pi, n)
        z = np.where(rng.random(n) < 0.8, rng.normal(0, 0.05, n), rng.uniform(0, 3, n))
        out.append(np.stack([r * np.cos(a), r * np.sin(a), z, rng.random(n)], 1).astype(np.float32))
    return out


def voxelise_unique(
    points: np.ndarray, voxel_m: float, n_points: int, rng: np.random.Generator
) -> np.ndarray:
    """The straightforward voxeliser (the baseline): shuffle, np.unique over the (N, 3) integer
    cells, keep each voxel's first point, then subsample or pad with rng.choice."""
    pts = points[np.isfinite(points).all(axis=1)]
    shuffled = pts[rng.permutation(len(pts))]
    cells = np.floor(shuffled[:, :3] / voxel_m).astype(np.int64)
    _, first = np.unique(cells, axis=0, return_index=True)
    reps = shuffled[first]
    pick = rng.choice(len(reps), size=n_points, replace=len(reps) < n_points)
    return reps[pick].astype(np.float32)


def _obs_parts(ctx: BenchContext) -> tuple[Fn, Fn, Fn, Fn]:
    from semnav.data.voxel import voxelise

    gen, _ = _generator(ctx)
    rng = np.random.default_rng(0)
    raw = _raw_clouds(ctx, rng)
    m = ctx.cfg.model
    geo = gen.geometry
    sigma = gen.cfg.heatmap_sigma_px

    def voxelised() -> np.ndarray:
        vrng = np.random.default_rng(1)
        return np.stack([voxelise(c, m.voxel_m, m.n_points, vrng)[0] for c in raw])

    def fast() -> object:
        return gen.process_observation(voxelised())

    k2d = torch.outer(gaussian_kernel1d(sigma), gaussian_kernel1d(sigma))[None, None]
    r = (k2d.shape[-1] - 1) // 2

    @torch.inference_mode()
    def baseline(clouds_np: np.ndarray | None = None) -> object:
        if clouds_np is None:
            vrng = np.random.default_rng(1)
            clouds_np = np.stack([voxelise_unique(c, m.voxel_m, m.n_points, vrng) for c in raw])
        clouds = torch.from_numpy(clouds_np)
        margins, feats = [], []
        for c in clouds:  # one PointNet call per cloud
            out = gen.pointnet(c.unsqueeze(0))
            margins.append(out.margin[0])
            feats.append(out.global_feature)
        xy = clouds[..., :2].reshape(-1, 2).tolist()
        mg = torch.cat(margins).tolist()
        h = geo.cells
        total = np.zeros((h, h))
        count = np.zeros((h, h))
        for (x, y), v in zip(xy, mg, strict=True):  # per-point rasterisation
            i = int(np.floor((x - geo.x_min_m) / geo.resolution_m))
            j = int(np.floor((y - geo.y_min_m) / geo.resolution_m))
            if 0 <= i < h and 0 <= j < h:
                total[i, j] += v
                count[i, j] += 1
        mean = total / np.maximum(count, 1)
        signed = np.where(count > 0, np.where(mean > 0, 1.0, -1.0), 0.0)
        grid = torch.from_numpy(signed).float()[None, None]
        return F.conv2d(grid, k2d, padding=r)[0, 0] + 1.0, feats

    # sanity: both paths give the same heatmap
    with torch.inference_mode():
        v = torch.from_numpy(voxelised())
        out = gen.pointnet(v)
        a = segmentation_heatmap(v[..., :2].reshape(1, -1, 2), out.margin.reshape(1, -1), geo, sigma)[0]
    b = baseline(voxelised())[0]  # the same clouds: the networks and the heatmaps must agree
    if not torch.allclose(a, b, atol=1e-4):
        raise AssertionError("obs_processing: fast and baseline heatmaps differ")
    pre = voxelised()
    return fast, baseline, voxelised, lambda: gen.process_observation(pre)


def _obs_custom(ctx: BenchContext) -> dict[str, object]:
    """Total, baseline, and the split: semnav.data.voxel for 3 clouds vs PointNet + I_seg."""
    fast, baseline, vox, net = _obs_parts(ctx)
    reps = 3 if ctx.quick else ctx.repeats
    base_reps = 1 if ctx.quick else 3
    ms = median_ms(fast, reps)
    base_ms = median_ms(baseline, base_reps, warmup=0 if ctx.quick else 1)
    return {
        "ms": ms,
        "baseline_ms": base_ms,
        "baseline": "np.unique voxeliser + PointNet per cloud + per-point Python rasterisation + dense 31x31 Gaussian",
        "voxelise_3_clouds_ms": round(median_ms(vox, reps), 3),
        "pointnet_and_iseg_ms": round(median_ms(net, reps), 3),
    }


CASES: list[BenchCase] = [
    BenchCase(
        name="navae",
        baseline="K = 200 prior samples drawn one at a time",
        setup=_navae_setup,
        notes="K = 200 in one batch: prior encoder + GRU decoder + both filters; weights: generator.checkpoint",
        baseline_repeats=3,
    ),
    BenchCase(
        name="obs_processing",
        baseline="np.unique voxeliser + PointNet per cloud + per-point Python rasterisation + dense 31x31 Gaussian",
        custom=_obs_custom,
        notes="voxelise 3 x 65,536-point clouds to 2,560 (semnav.data.voxel) + PointNet (one batch) + I_seg",
    ),
]
