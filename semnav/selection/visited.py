"""Visited places (ours; the ``visited`` scorer): ground the robot has already driven over.

A dead end the robot has driven into and turned out of looks as good as before from outside:
the same cheap pavement, the same progress toward the goal. `VisitedMemory` (owned by the
observation task) marks the odometry-frame cells (``selection.visited_cell_m``) the robot stands
in, each with the last time it was there, and forgets them after ``visited_memory_s``. The
``visited`` scorer counts a candidate's waypoints in cells visited at least ``visited_min_age_s``
ago (the trail just behind the robot and the cell it stands in are not held against it),
discounted as J(y') is: sum_j gamma^j [cell of waypoint j visited]. With a weight of the order of
a grass waypoint's cost, ground driven over a while ago costs like grass.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from semnav.geometry import Pose2D
from semnav.selection.keepout import _cell_keys

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class VisitedCells:
    """The visited odometry-frame cells and when the robot was last in each: a snapshot."""

    keys: NDArray[np.int64]  # (M,) sorted `_cell_keys` of floor(odom xy / cell_m)
    seen_s: FloatArray  # (M,) [s]
    cell_m: float
    now_s: float  # when the snapshot was taken [s]

    def __len__(self) -> int:
        return len(self.keys)

    def visited(self, xy: ArrayLike, frame: Pose2D, min_age_s: float) -> NDArray[np.bool_]:
        """(N, 2) points in the base frame of ``frame`` -> (N,) in a cell visited at least
        ``min_age_s`` before the snapshot (and not since)."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        out = np.zeros(len(p), bool)
        if len(self.keys) == 0 or len(p) == 0:
            return out
        key = _cell_keys(np.floor(frame.to_odom(p) / self.cell_m).astype(np.int64))
        at = np.minimum(np.searchsorted(self.keys, key), len(self.keys) - 1)
        hit = self.keys[at] == key
        out[hit] = self.seen_s[at[hit]] <= self.now_s - min_age_s
        return out


class VisitedMemory:
    """Cells the robot stood in, each kept ``memory_s`` after it was last there."""

    def __init__(self, cell_m: float, memory_s: float):
        self.cell_m = float(cell_m)
        self.memory_s = float(memory_s)
        self._keys = np.zeros(0, np.int64)
        self._seen = np.zeros(0)

    def update(self, pose: Pose2D, now_s: float) -> VisitedCells:
        key = _cell_keys(np.floor(np.array([[pose.x_m, pose.y_m]]) / self.cell_m).astype(np.int64))
        keys = np.union1d(self._keys, key)
        seen = np.full(len(keys), -np.inf)
        seen[np.searchsorted(keys, self._keys)] = self._seen
        seen[np.searchsorted(keys, key)] = float(now_s)
        keep = seen >= now_s - self.memory_s
        self._keys, self._seen = keys[keep], seen[keep]
        return VisitedCells(self._keys, self._seen, self.cell_m, float(now_s))
