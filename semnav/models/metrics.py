"""Offline generator metrics (Sec. IV-B, NTR as defined in MTG), vectorised over samples and K.

All take candidate trajectories (B, K, T, 2) and ground-truth futures (B, M, T, 2) with a validity
mask (B, M), in metres in the base frame.
"""

from __future__ import annotations

import torch

from semnav.models.heatmap import MapGeometry


def displacement_errors(traj: torch.Tensor, futures: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """ADE and FDE of every candidate against every ground truth: (B, K, M) each [m]."""
    d = torch.linalg.vector_norm(traj.unsqueeze(2) - futures.unsqueeze(1), dim=-1)  # (B, K, M, T)
    return d.mean(-1), d[..., -1]


def min_errors(
    traj: torch.Tensor, futures: torch.Tensor, mask: torch.Tensor, cover_m: float = 1.0
) -> dict[str, torch.Tensor]:
    """Per ground-truth path: min-ADE, min-FDE over the K candidates, and whether some candidate
    ends within `cover_m` (coverage). Returns (B, M) tensors (invalid paths set to NaN / False)."""
    ade, fde = displacement_errors(traj, futures)
    min_ade = ade.min(dim=1).values  # (B, M)
    min_fde = fde.min(dim=1).values
    nan = torch.full_like(min_ade, float("nan"))
    return {
        "min_ade": torch.where(mask, min_ade, nan),
        "min_fde": torch.where(mask, min_fde, nan),
        "covered": mask & (min_fde < cover_m),
    }


def diversity(traj: torch.Tensor) -> torch.Tensor:
    """Mean pairwise distance between the candidates' final points [m]: (B, K, T, 2) -> (B,)."""
    end = traj[:, :, -1]  # (B, K, 2)
    k = end.shape[1]
    if k < 2:
        return end.new_zeros(end.shape[0])
    d = torch.cdist(end, end)  # (B, K, K)
    return d.sum(dim=(1, 2)) / (k * (k - 1))


def on_cells(
    traj: torch.Tensor, cells: torch.Tensor, geometry: MapGeometry
) -> tuple[torch.Tensor, torch.Tensor]:
    """Which waypoints fall on flagged cells of a (B, H, W) bool map (nearest cell).

    Returns (hit (B, K, T) bool, on_map (B, K, T) bool).
    """
    b, h, w = cells.shape
    i = torch.floor((traj[..., 0] - geometry.x_min_m) / geometry.resolution_m).long()
    j = torch.floor((traj[..., 1] - geometry.y_min_m) / geometry.resolution_m).long()
    on_map = (i >= 0) & (i < h) & (j >= 0) & (j < w)
    flat = (torch.arange(b, device=traj.device).view(b, 1, 1) * h + i.clamp(0, h - 1)) * w + j.clamp(0, w - 1)
    hit = cells.reshape(-1)[flat] & on_map
    return hit, on_map


def ntr(traj: torch.Tensor, cells: torch.Tensor, geometry: MapGeometry) -> tuple[float, int]:
    """Non-Traversable Rate: % of generated on-map waypoints on flagged cells, and the count used."""
    hit, on_map = on_cells(traj, cells, geometry)
    n = int(on_map.sum())
    return (100.0 * float(hit.sum()) / n if n else float("nan")), n
