"""Ground cost memory (ours; `selection.ground_memory_s`): what the camera saw of the ground, kept.

Eq. 8 gives a waypoint behind the camera or off the image C_out (``out_of_image_cost``, 2, the
price of grass), so a candidate that turns along a walkway the camera saw a second ago, now to
the side, costs as if it crossed grass; 27-36 % of walkway candidates' waypoints were out of view
in the instrumented run of issue 25.

`GroundMemory` (owned by the segmentation task) keeps, for the cells of an odometry-frame grid
(``ground_memory_cell_m``) within ``ground_memory_range_m`` ahead of the camera, the c_j a waypoint
at the cell's centre read in the newest frame that saw it: its pixel's I_c with the occlusion mask
(`semantic_terms`), the cell placed on the terrain as the waypoints are (`Terrain`) when heights are
given. A cell is forgotten ``ground_memory_s`` after it was last seen. The scorers read it
(`GroundCosts.lookup`) only for waypoints the current image does not see; C_out stays for ground
not seen within the memory's time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from semnav.camera import CameraModel
from semnav.geometry import Pose2D
from semnav.selection.keepout import _cell_keys

if TYPE_CHECKING:
    from semnav.config.schema import SelectionConfig
    from semnav.selection.terrain import Terrain

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class GroundCosts:
    """Remembered c_j per odometry-frame cell: an immutable snapshot for the scorers."""

    keys: NDArray[np.int64]  # (M,) sorted `_cell_keys` of floor(odom xy / cell_m)
    terms: FloatArray  # (M,) c_j read there
    seen_s: FloatArray  # (M,) when [s]
    cell_m: float

    def __len__(self) -> int:
        return len(self.keys)

    def lookup(self, xy: ArrayLike, frame: Pose2D) -> FloatArray:
        """(N, 2) points in the base frame of ``frame`` -> (N,) remembered c_j; NaN where none."""
        p = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        out = np.full(len(p), np.nan)
        if len(self.keys) == 0 or len(p) == 0:
            return out
        key = _cell_keys(np.floor(frame.to_odom(p) / self.cell_m).astype(np.int64))
        at = np.minimum(np.searchsorted(self.keys, key), len(self.keys) - 1)
        hit = self.keys[at] == key
        out[hit] = self.terms[at[hit]]
        return out


class GroundMemory:
    """The segmentation task's ground cost memory: `update` once per segmented frame."""

    def __init__(self, camera: CameraModel, cfg: SelectionConfig):
        self.camera = camera
        self.cfg = cfg
        self.cell_m = float(cfg.ground_memory_cell_m)
        self.memory_s = float(cfg.ground_memory_s)
        self.range_m = float(cfg.ground_memory_range_m)
        self._keys = np.zeros(0, np.int64)
        self._terms = np.zeros(0)
        self._seen = np.zeros(0)

    def cells_in_range(self, pose: Pose2D) -> tuple[NDArray[np.int64], FloatArray]:
        """The odometry-frame cells whose centres lie ahead of the robot within range: (M, 2)
        indices and (M, 2) their centres in the base frame of ``pose``."""
        c = self.cell_m
        r = self.range_m
        lo = np.floor((np.array([pose.x_m, pose.y_m]) - r) / c).astype(np.int64)
        n = math.ceil(2 * r / c) + 1
        ii, jj = np.meshgrid(np.arange(n) + lo[0], np.arange(n) + lo[1], indexing="ij")
        ij = np.stack([ii.ravel(), jj.ravel()], axis=1)
        base = pose.to_base((ij + 0.5) * c)
        ok = (base[:, 0] > 0.0) & (np.hypot(base[:, 0], base[:, 1]) <= r)
        return ij[ok], base[ok]

    def update(
        self, cost_img: NDArray[np.floating], pose: Pose2D, now_s: float, terrain: Terrain | None = None
    ) -> GroundCosts:
        """Read the frame's I_c (taken at odometry ``pose``) at every cell in range; forget cells
        not seen for ``ground_memory_s``."""
        from semnav.selection.scoring import (
            place_on_ground,
            project_waypoints,
            sample_cost_image,
            semantic_terms,
        )

        ij, base = self.cells_in_range(pose)
        if len(ij):
            xyz = place_on_ground(base[None], None, terrain=terrain, frame=pose)
            pixels = project_waypoints(xyz, self.camera)
            sampled = sample_cost_image(cost_img, pixels, self.camera.image_shape)[0]
            seen = np.isfinite(sampled)
            new_keys = _cell_keys(ij[seen])
            new_terms = semantic_terms(sampled[seen], self.cfg)
        else:
            new_keys, new_terms = np.zeros(0, np.int64), np.zeros(0)
        keys = np.union1d(self._keys, new_keys)  # sorted, unique
        terms = np.full(len(keys), np.nan)
        seen_s = np.full(len(keys), -np.inf)
        old = np.searchsorted(keys, self._keys)
        terms[old], seen_s[old] = self._terms, self._seen
        at = np.searchsorted(keys, new_keys)
        terms[at], seen_s[at] = new_terms, float(now_s)
        keep = seen_s >= now_s - self.memory_s
        self._keys, self._terms, self._seen = keys[keep], terms[keep], seen_s[keep]
        return GroundCosts(self._keys, self._terms, self._seen, self.cell_m)
