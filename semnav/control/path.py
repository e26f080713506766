"""Following a plan: the look-ahead point and progress along a polyline."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray


def closest_index(path: NDArray[np.floating], xy: NDArray[np.floating]) -> int:
    """Index of the path vertex closest to `xy`. path: (T, 2)."""
    return int(np.argmin(np.sum((path - xy) ** 2, axis=1)))


def lookahead_point(
    path: NDArray[np.floating], xy: NDArray[np.floating], lookahead_m: float
) -> NDArray[np.float64]:
    """The point `lookahead_m` of arc length beyond the path point closest to `xy`.

    path: (T, 2) waypoints in the same frame as `xy`. Past the end, the last waypoint.
    """
    path = np.asarray(path, dtype=np.float64)
    if len(path) == 1:
        return path[0].copy()
    seg = path[1:] - path[:-1]  # (T-1, 2)
    seg_len2 = np.maximum(np.sum(seg**2, axis=1), 1e-12)
    t = np.clip(np.sum((xy - path[:-1]) * seg, axis=1) / seg_len2, 0.0, 1.0)
    proj = path[:-1] + seg * t[:, None]
    i = int(np.argmin(np.sum((proj - xy) ** 2, axis=1)))
    seg_len = np.sqrt(seg_len2)
    remaining = lookahead_m + t[i] * seg_len[i]
    for j in range(i, len(seg)):
        if remaining <= seg_len[j]:
            return path[j] + seg[j] * (remaining / seg_len[j])
        remaining -= seg_len[j]
    return path[-1].copy()
