"""Hand-built scenes with known answers, shared by the selection tests."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def ground_cloud(
    height_fn: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    x_range: tuple[float, float] = (-1.0, 17.0),
    y_range: tuple[float, float] = (-9.0, 9.0),
    spacing_m: float = 0.05,
) -> np.ndarray:
    """(N, 4) x y z intensity: a dense grid of returns with z = height_fn(x, y) (0 if None)."""
    xs = np.arange(x_range[0] + spacing_m / 2, x_range[1], spacing_m)
    ys = np.arange(y_range[0] + spacing_m / 2, y_range[1], spacing_m)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    gz = np.zeros_like(gx) if height_fn is None else height_fn(gx, gy)
    return np.stack([gx.ravel(), gy.ravel(), gz.ravel(), np.ones(gx.size)], axis=1).astype(np.float32)


def box_cloud(
    x: tuple[float, float], y: tuple[float, float], height_m: float, spacing_m: float = 0.05
) -> np.ndarray:
    """(N, 4) returns filling the top of an axis-aligned box standing on the ground."""
    return ground_cloud(lambda gx, gy: np.full_like(gx, height_m), x, y, spacing_m)


def wall_cloud(
    x: tuple[float, float], y: tuple[float, float], height_m: float, spacing_m: float = 0.05
) -> np.ndarray:
    """(N, 4) returns on a solid block's faces and top, every `spacing_m` up to `height_m`."""
    layers = [box_cloud(x, y, z, spacing_m) for z in np.arange(0.0, height_m + 1e-9, spacing_m * 2)]
    return np.concatenate(layers)


def straight(speed_mps: float = 1.0, n: int = 12, heading_rad: float = 0.0) -> np.ndarray:
    """(1, n, 2) a straight path from the origin, one waypoint per second."""
    t = np.arange(1, n + 1) * speed_mps
    return np.stack([t * np.cos(heading_rad), t * np.sin(heading_rad)], axis=-1)[None]
