"""Training data in memory: the datagen shards (semnav.data.format) as stacked numpy arrays.

The synthetic sets are small (a few thousand samples, a few hundred MB), so they are read once
into memory; PointNet is frozen while NaVAE trains, so its global features and the heatmaps
I_seg are precomputed once per run (`precompute_lidar`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from semnav.data.format import dims_from_schema, load_shard, read_manifest
from semnav.models.heatmap import MapGeometry, segmentation_heatmap
from semnav.models.losses import smooth_cost_map
from semnav.models.pointnet import PointNet

NAVAE_KEYS = (
    "states",
    "goal_polar",
    "futures",
    "future_mask",
    "semmap_classes",
    "semmap_cost",
    "world_index",
)


def load_arrays(
    directory: str | Path, keys: Sequence[str], max_samples: int | None = None
) -> dict[str, np.ndarray]:
    """Concatenate the named arrays of every shard of a datagen directory: name -> (N, ...)."""
    d = Path(directory)
    manifest = read_manifest(d)
    dims = dims_from_schema(manifest["schema"])
    parts: dict[str, list[np.ndarray]] = {k: [] for k in keys}
    n = 0
    for shard in manifest["shards"]:
        arrays = load_shard(d / shard["file"], dims)
        for k in keys:
            parts[k].append(arrays[k])
        n += len(arrays[keys[0]])
        if max_samples is not None and n >= max_samples:
            break
    out = {k: np.concatenate(v) for k, v in parts.items()}
    if max_samples is not None:
        out = {k: v[:max_samples] for k, v in out.items()}
    return out


def semmap_geometry(directory: str | Path) -> MapGeometry:
    """The semantic-map crop geometry from the manifest (defaults of semnav.data.format)."""
    m = read_manifest(directory).get("semmap", {})
    size = float(m.get("size_m", 18.0))
    return MapGeometry(
        size_m=size,
        resolution_m=float(m.get("resolution_m", 0.2)),
        x_min_m=float(m.get("x_min_m", -1.0)),
        y_min_m=float(m.get("y_min_m", -size / 2)),
    )


def split_by_world(
    world_index: np.ndarray, val_fraction: float, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """Train/val sample indices, holding out whole worlds (no leakage between nearby poses).

    With a single world, the last `val_fraction` of the samples is held out instead.
    """
    n = len(world_index)
    if val_fraction <= 0 or n < 2:
        return np.arange(n), np.arange(0)
    worlds = np.unique(world_index)
    if len(worlds) >= 2:
        rng = np.random.default_rng(seed)
        n_val = max(1, math.ceil(val_fraction * len(worlds)))
        val_worlds = rng.choice(worlds, size=n_val, replace=False)
        is_val = np.isin(world_index, val_worlds)
    else:
        is_val = np.arange(n) >= n - max(1, round(val_fraction * n))
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


def collision_maps(
    classes: np.ndarray,
    strict: np.ndarray,
    preferred: np.ndarray,
    soft_weight: float,
    sigma_px: float,
    off_map: float = 0.0,
) -> torch.Tensor:
    """GK(M_sem) for eq. col-loss from (N, G, G) class ids: strict = 1, soft = soft_weight,
    preferred = 0, then Gaussian-smoothed with the outside of the map at `off_map`.
    `strict`/`preferred` are (C,) bool per class id."""
    m = np.where(strict[classes], 1.0, np.where(preferred[classes], 0.0, soft_weight)).astype(np.float32)
    out = []
    for i in range(0, len(m), 256):
        out.append(smooth_cost_map(torch.from_numpy(m[i : i + 256]), sigma_px, off_map))
    return torch.cat(out) if out else torch.zeros(0, *m.shape[1:])


@torch.inference_mode()
def precompute_lidar(
    directory: str | Path,
    pointnet: PointNet,
    geometry: MapGeometry,
    sigma_px: float,
    max_point_height_m: float | None,
    max_samples: int | None = None,
    batch: int = 32,
    device: torch.device | str = "cpu",
) -> tuple[torch.Tensor, torch.Tensor]:
    """Frozen-PointNet outputs of every sample: global features (N, N_l, G) and I_seg (N, H, W)."""
    pointnet = pointnet.to(device).eval()
    d = Path(directory)
    manifest = read_manifest(d)
    dims = dims_from_schema(manifest["schema"])
    feats, maps = [], []
    n = 0
    for shard in manifest["shards"]:
        clouds = load_shard(d / shard["file"], dims)["clouds"]  # (B, N_l, P, 4)
        for i in range(0, len(clouds), batch):
            c = torch.from_numpy(clouds[i : i + batch]).to(device)
            b, n_l, p, _ = c.shape
            valid = torch.isfinite(c).all(-1).reshape(b * n_l, p)
            c = torch.nan_to_num(c)
            out = pointnet(c.reshape(b * n_l, p, 4), valid)
            use = valid.reshape(b, n_l * p)
            if max_point_height_m is not None:
                use = use & (c[..., 2].reshape(b, n_l * p) <= max_point_height_m)
            iseg = segmentation_heatmap(
                c[..., :2].reshape(b, n_l * p, 2), out.margin.reshape(b, n_l * p), geometry, sigma_px, use
            )
            feats.append(out.global_feature.reshape(b, n_l, -1).cpu())
            maps.append(iseg.cpu())
        n += len(clouds)
        if max_samples is not None and n >= max_samples:
            break
    f, m = torch.cat(feats), torch.cat(maps)
    if max_samples is not None:
        f, m = f[:max_samples], m[:max_samples]
    return f, m


@dataclass
class NavaeTensors:
    """Everything one NaVAE training step reads, as tensors indexed by sample."""

    lidar_global: torch.Tensor  # (N, N_l, G)
    iseg: torch.Tensor  # (N, H, W)
    states: torch.Tensor  # (N, N_v, 4)
    goal: torch.Tensor  # (N, 2)
    futures: torch.Tensor  # (N, M, T, 2)
    future_mask: torch.Tensor  # (N, M) bool
    col_map: torch.Tensor  # (N, Hc, Wc) GK(M_sem)
    strict_map: torch.Tensor  # (N, Hc, Wc) bool, strict cells (for NTR)
    nontrav_map: torch.Tensor  # (N, Hc, Wc) bool, soft or strict cells (for NTR)

    def __len__(self) -> int:
        return len(self.states)

    def batch(
        self, idx: torch.Tensor | np.ndarray, device: torch.device | str = "cpu"
    ) -> dict[str, torch.Tensor]:
        i = torch.as_tensor(idx, dtype=torch.long)
        return {
            k: getattr(self, k)[i].to(device)
            for k in (
                "lidar_global",
                "iseg",
                "states",
                "goal",
                "futures",
                "future_mask",
                "col_map",
                "strict_map",
                "nontrav_map",
            )
        }

    def subset(self, idx: np.ndarray) -> NavaeTensors:
        i = torch.as_tensor(idx, dtype=torch.long)
        return NavaeTensors(**{k: getattr(self, k)[i] for k in self.__dataclass_fields__})


def build_navae_tensors(
    arrays: dict[str, np.ndarray],
    lidar_global: torch.Tensor,
    iseg: torch.Tensor,
    strict: np.ndarray,
    preferred: np.ndarray,
    soft_weight: float,
    sigma_px: float,
    off_map: float = 0.0,
) -> NavaeTensors:
    classes = arrays["semmap_classes"].astype(np.int64)
    return NavaeTensors(
        lidar_global=lidar_global.float(),
        iseg=iseg.float(),
        states=torch.from_numpy(np.nan_to_num(arrays["states"])).float(),
        goal=torch.from_numpy(np.nan_to_num(arrays["goal_polar"])).float(),
        futures=torch.from_numpy(np.nan_to_num(arrays["futures"])).float(),
        future_mask=torch.from_numpy(arrays["future_mask"].astype(bool)),
        col_map=collision_maps(classes, strict, preferred, soft_weight, sigma_px, off_map),
        strict_map=torch.from_numpy(strict[classes]),
        nontrav_map=torch.from_numpy(~preferred[classes]),
    )
