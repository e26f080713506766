"""The segmentation heatmap I_seg and the map geometry shared by NaVAE (Sec. III-A.2).

The per-point traversability logits of PointNet are rasterised into a square grid of
`resolution_m` cells (0.2 m/px over 18 m x 18 m by default), the mean logit margin is taken per
cell (invariant to point density), and the occupancy grids of traversable (M+) and
non-traversable (M-) cells are smoothed with a Gaussian kernel:

    I_seg = G_sigma * (M+ - M- + 1),  sigma = 5 px.

So I_seg lies in [0, 2]: 2 deep inside traversable ground, 0 deep inside obstacles, 1 where the
LiDAR saw nothing. Outside the grid the map is taken as unseen (value 1), so the convolution pads
(M+ - M-) with zeros and adds 1 afterwards (the kernel sums to 1).

Map layout, used everywhere in semnav.models: array index [i, j] with i along the base-frame x
axis (forward) and j along y (left); cell (i, j) covers x in [x_min + i res, x_min + (i+1) res).
`to_grid_coords` turns metric points into the normalised (u, v) coordinates of
`torch.nn.functional.grid_sample` (align_corners=False) for such an array.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F


@dataclass(frozen=True)
class MapGeometry:
    """A square metric grid in the base frame."""

    size_m: float = 18.0
    resolution_m: float = 0.2
    x_min_m: float = -1.0  # rear edge; -size/2 would centre the grid on the robot
    y_min_m: float = -9.0  # right edge

    @property
    def cells(self) -> int:
        return round(self.size_m / self.resolution_m)

    def to_grid_coords(self, xy_m: torch.Tensor) -> torch.Tensor:
        """(..., 2) metric (x, y) -> (..., 2) grid_sample coordinates (u along j/y, v along i/x)."""
        u = (xy_m[..., 1] - self.y_min_m) / self.size_m * 2.0 - 1.0
        v = (xy_m[..., 0] - self.x_min_m) / self.size_m * 2.0 - 1.0
        return torch.stack((u, v), dim=-1)


def gaussian_kernel1d(sigma_px: float, device: torch.device | None = None) -> torch.Tensor:
    """Normalised 1-D Gaussian, radius 3 sigma: (2r+1,)."""
    radius = max(1, math.ceil(3.0 * sigma_px))
    x = torch.arange(-radius, radius + 1, dtype=torch.float32, device=device)
    k = torch.exp(-0.5 * (x / sigma_px) ** 2)
    return k / k.sum()


def gaussian_blur(grid: torch.Tensor, sigma_px: float) -> torch.Tensor:
    """Separable Gaussian smoothing G_sigma * grid with zero padding: (B, H, W) -> (B, H, W)."""
    k = gaussian_kernel1d(sigma_px, grid.device).to(grid.dtype)
    r = (k.numel() - 1) // 2
    x = grid.unsqueeze(1)  # (B, 1, H, W)
    x = F.conv2d(x, k.view(1, 1, -1, 1), padding=(r, 0))
    x = F.conv2d(x, k.view(1, 1, 1, -1), padding=(0, r))
    return x.squeeze(1)


def mean_logit_grid(
    xy_m: torch.Tensor, margin: torch.Tensor, geometry: MapGeometry, valid: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Scatter-mean of per-point logit margins into the grid.

    xy_m: (B, N, 2) point positions [m]; margin: (B, N) logit(traversable) - logit(not);
    valid: (B, N) bool, points to use. Returns (mean (B, H, W), count (B, H, W)).
    """
    b, _n = margin.shape
    h = geometry.cells
    i = torch.floor((xy_m[..., 0] - geometry.x_min_m) / geometry.resolution_m).long()  # (B, N)
    j = torch.floor((xy_m[..., 1] - geometry.y_min_m) / geometry.resolution_m).long()
    inside = (i >= 0) & (i < h) & (j >= 0) & (j < h) & torch.isfinite(margin)
    if valid is not None:
        inside = inside & valid
    flat = (torch.arange(b, device=margin.device).view(b, 1) * h + i) * h + j  # (B, N)
    flat = torch.where(inside, flat, torch.zeros_like(flat))
    w = inside.to(margin.dtype)
    total = torch.zeros(b * h * h, dtype=margin.dtype, device=margin.device)
    count = torch.zeros_like(total)
    total.index_add_(0, flat.reshape(-1), (torch.nan_to_num(margin) * w).reshape(-1))
    count.index_add_(0, flat.reshape(-1), w.reshape(-1))
    mean = total / count.clamp(min=1.0)
    return mean.view(b, h, h), count.view(b, h, h)


def segmentation_heatmap(
    xy_m: torch.Tensor,
    margin: torch.Tensor,
    geometry: MapGeometry,
    sigma_px: float = 5.0,
    valid: torch.Tensor | None = None,
) -> torch.Tensor:
    """I_seg = G_sigma * (M+ - M- + 1) (Sec. III-A.2, the heatmap equation).

    xy_m: (B, N, 2) [m] in the base frame; margin: (B, N) per-point logit margin
    (traversable minus non-traversable); valid: (B, N) optional mask. Returns (B, H, W) in [0, 2].
    A cell is in M+ when the mean margin of its points is positive, in M- when it is not, and in
    neither when it holds no point.
    """
    mean, count = mean_logit_grid(xy_m, margin, geometry, valid)
    seen = count > 0
    signed = torch.where(seen, torch.where(mean > 0, 1.0, -1.0), 0.0).to(margin.dtype)  # M+ - M-
    return gaussian_blur(signed, sigma_px) + 1.0


def sample_map(
    grid: torch.Tensor, xy_m: torch.Tensor, geometry: MapGeometry, padding: str = "border"
) -> torch.Tensor:
    """Bilinear values of a (B, H, W) map at (B, ..., 2) metric points -> (B, ...).

    Off-map points read the border value (padding="border") or 0 (padding="zeros").
    """
    b = grid.shape[0]
    shape = xy_m.shape[1:-1]
    uv = geometry.to_grid_coords(xy_m).reshape(b, 1, -1, 2)  # (B, 1, P, 2)
    out = F.grid_sample(grid.unsqueeze(1), uv, mode="bilinear", padding_mode=padding, align_corners=False)
    return out.reshape(b, *shape)
