"""A fixed fan of straight and curved constant-(v, omega) arcs: the candidate source when no NaVAE
checkpoint is given (`semnav frame`, tests)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray


def arc_fan(
    k: int = 200,
    n_waypoints: int = 12,
    dt_s: float = 1.0,
    speeds_mps: Sequence[float] = (0.4, 0.8, 1.2),
    max_turn_rad: float = 2.0 * math.pi / 3.0,
) -> NDArray[np.float64]:
    """K unicycle arcs from the origin along +x, sampled every ``dt_s`` (the first at t = dt_s).

    The fan is a grid of the given speeds by an odd number of yaw rates in
    [-omega_max, omega_max], with omega_max turning the heading by ``max_turn_rad`` over the horizon;
    omega = 0 (straight) is always in it. Surplus arcs are dropped from the sharpest turns, leaving exactly K.

    Returns:
        (K, n_waypoints, 2) base-frame waypoints [m], ordered by speed, then right to left.
    """
    if k < 1 or n_waypoints < 1 or dt_s <= 0 or not speeds_mps:
        raise ValueError(
            f"arc_fan: need k >= 1, n_waypoints >= 1, dt_s > 0, speeds; got {k}, {n_waypoints}, {dt_s}"
        )
    speeds = np.asarray(speeds_mps, dtype=np.float64)
    n_w = max(1, math.ceil(k / len(speeds)))
    n_w += 1 - n_w % 2  # odd, so that the straight arc is there
    horizon_s = n_waypoints * dt_s
    omegas = np.linspace(-1.0, 1.0, n_w) * (max_turn_rad / horizon_s) if n_w > 1 else np.zeros(1)
    v, w = (a.ravel() for a in np.meshgrid(speeds, omegas, indexing="ij"))  # (n_s * n_w,)
    # Keep the K gentlest arcs (drops the sharpest turns of the surplus), in grid order.
    keep = np.sort(np.lexsort((v, np.abs(w)))[:k])
    v, w = v[keep], w[keep]
    t = np.arange(1, n_waypoints + 1) * dt_s  # (T,)
    theta = w[:, None] * t[None, :]  # (K, T)
    small = np.abs(w) < 1e-9
    w_safe = np.where(small, 1.0, w)[:, None]
    x = np.where(small[:, None], v[:, None] * t, v[:, None] / w_safe * np.sin(theta))
    y = np.where(small[:, None], 0.0, v[:, None] / w_safe * (1.0 - np.cos(theta)))
    return np.stack([x, y], axis=-1)
