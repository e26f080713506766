"""Waypoints on the terrain the camera sees (ours; `selection.terrain_placement`).

Sec. III-B.3 places each waypoint on the ground before it is projected into the image. Without
heights every waypoint sits on z = 0 of the base frame: on a slope ahead (or behind a crest) that
point is not the ground the waypoint lies on, and its pixel, read from the cost image, is some
other ground, nearer or farther, often of another class.

`Terrain` gives the height under a waypoint from the elevation map of the observation task: each
cell's lowest return (the ground under a bush or at a wall's foot, not its top), and for cells the
map does not know the least-squares plane through the known ground cells (a slope continues past
the last return). The map is in the base frame of its own odometry pose; the waypoints are in the
base frame of the image's pose, so they are moved into the map's frame first. The height of one
base frame over the other is not known with planar odometry; between a scan and an image (at most
a few tenths of a metre of travel) it is taken as zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from semnav.geometry import Pose2D
from semnav.selection.elevation import ElevationMap

FloatArray = NDArray[np.float64]

#: A known cell whose lowest return is farther than this from the plane is not ground for the fit.
_PLANE_OUTLIER_M = 0.3
#: Fewer known ground cells than this: no plane (unknown cells sit on z = 0).
_PLANE_MIN_CELLS = 30


def _ground_cells(emap: ElevationMap) -> tuple[FloatArray, FloatArray]:
    """(M, 2) base-frame centres and (M,) lowest-return heights of the known cells."""
    low = emap.low_m if emap.low_m is not None else emap.height_m
    ok = np.isfinite(low)
    i, j = np.nonzero(ok)
    x0, y0 = emap.origin_m
    r = emap.resolution_m
    xy = np.stack([x0 + (i + 0.5) * r, y0 + (j + 0.5) * r], axis=1)
    return xy, low[ok].astype(np.float64)


def fit_plane(xy: FloatArray, z: FloatArray) -> FloatArray | None:
    """(3,) a, b, c of z = a + b x + c y through the points, refitted once without those farther
    than `_PLANE_OUTLIER_M` from the first fit; None with too few points."""
    if len(z) < _PLANE_MIN_CELLS:
        return None
    A = np.column_stack([np.ones(len(z)), xy])
    coef, *_ = np.linalg.lstsq(A, z, rcond=None)
    keep = np.abs(A @ coef - z) <= _PLANE_OUTLIER_M
    if keep.sum() >= _PLANE_MIN_CELLS:
        coef, *_ = np.linalg.lstsq(A[keep], z[keep], rcond=None)
    return coef


@dataclass(frozen=True)
class Terrain:
    """Ground heights from one elevation map, for waypoints given in any odometry pose's frame."""

    emap: ElevationMap  # in the base frame of `pose`
    pose: Pose2D  # the odometry pose the map was built at
    plane: FloatArray | None  # (3,) z = a + b x + c y in the map's frame; None: z = 0

    @classmethod
    def of(cls, emap: ElevationMap, pose: Pose2D) -> Terrain:
        return cls(emap, pose, fit_plane(*_ground_cells(emap)))

    def heights(self, xy: ArrayLike, frame: Pose2D | None = None) -> FloatArray:
        """(N, 2) points in the base frame of `frame` (None: the map's own) -> (N,) ground z [m]."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if frame is not None and frame != self.pose:
            p = self.pose.to_base(frame.to_odom(p))
        low = self.emap.low_m if self.emap.low_m is not None else self.emap.height_m
        i, j, inside = self.emap.cells(p)
        z = low[i, j].astype(np.float64)
        z[~inside] = np.nan
        if self.plane is None:
            fill = np.zeros(len(p))
        else:
            a, b, c = self.plane
            fill = a + b * p[:, 0] + c * p[:, 1]
        return np.where(np.isnan(z), fill, z)
