"""Keep-out classes: ground-level classes the robot must not enter (holes, ditches, water).

This is the project's addition to Sec. III-B.3. The paper's occlusion mask treats every class
costlier than T_occ as an occluder, so a hole (cost 3) reads C_u = 2, the price of grass, and
pixels are read only at the waypoints, ~1 m apart. A hole is also seen only for a moment: the
camera's view starts ~1.25 m ahead, and a turning robot loses it to the side.

So the keep-out pixels of each segmented frame (`keep_out_mask`, opened 3 x 3 so that isolated
misread pixels drop out) are put on the ground plane (`KeepOutProjector`), kept in the odometry
frame for ``keep_out_memory_s`` once seen in ``keep_out_min_frames`` frames (`KeepOutMemory`, cells
of ``keep_out_cell_m``; a misread region lands elsewhere in every frame), and every candidate is
checked against them along each segment and the footprint's two sides (`keep_out_hits`). A
segment that touches one adds ``keep_out_cost`` to its c_j.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from semnav.camera import CameraModel
from semnav.geometry import Pose2D
from semnav.jit import njit
from semnav.selection.costmap import class_index_image

if TYPE_CHECKING:
    from semnav.config.schema import SelectionConfig

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

_OPEN = np.ones((3, 3), np.uint8)


def keep_out_mask(
    probs: NDArray[np.floating], class_names: Sequence[str], keep_out: Iterable[str]
) -> BoolArray | None:
    """(h, w) True where the winning class of Eq. (vlm_costmap) is a keep-out class, at the
    resolution of ``probs``, after a 3 x 3 opening (a region narrower than 3 map pixels is noise);
    None when no keep-out class is among ``class_names`` (a prompt update may remove one)."""
    if len(class_names) != probs.shape[0]:
        raise ValueError(
            f"class_names: expected {probs.shape[0]} names to match probs, got {len(class_names)}"
        )
    wanted = set(keep_out)
    ids = [i for i, n in enumerate(class_names) if n in wanted]
    if not ids:
        return None
    raw = np.isin(class_index_image(probs), ids).astype(np.uint8)
    return cv2.morphologyEx(raw, cv2.MORPH_OPEN, _OPEN).astype(bool)


def ground_hits(camera: CameraModel, uv: ArrayLike) -> tuple[FloatArray, BoolArray]:
    """Where the rays through pixels ``uv`` (N, 2) meet the ground plane z = 0 of the robot frame:
    (N, 2) x, y [m] and (N,) True for rays that point down (the others' x, y are the camera's)."""
    rays = camera.pixel_rays(np.asarray(uv, dtype=np.float64))  # (N, 3)
    c = camera.center_robot
    down = rays[:, 2] < -1e-6
    t = np.where(down, -c[2] / np.where(down, rays[:, 2], -1.0), 0.0)
    return c[:2] + t[:, None] * rays[:, :2], down


class KeepOutProjector:
    """Mask pixels -> base-frame ground points: the rays through every camera pixel a mask pixel
    covers (a coarse map pixel far away spans many cells), met with z = 0 (the robot's ground plane,
    as `place_on_ground` without an elevation map), within ``range_m``."""

    def __init__(self, camera: CameraModel, range_m: float):
        self.camera = camera
        self.range_m = float(range_m)
        self._grids: dict[tuple[int, int], tuple[FloatArray, BoolArray]] = {}

    def _grid(self, hw: tuple[int, int]) -> tuple[FloatArray, BoolArray]:
        """(h, w, S, 2) ground points of each map pixel's S camera pixels and (h, w, S) validity."""
        if hw not in self._grids:
            h, w = hw
            H, W = self.camera.image_shape
            sv, su = max(1, -(-H // h)), max(1, -(-W // w))  # camera pixels per map pixel (ceil)
            fv = (np.arange(h)[:, None] + (np.arange(sv) + 0.5)[None] / sv).ravel()  # (h sv,)
            fu = (np.arange(w)[:, None] + (np.arange(su) + 0.5)[None] / su).ravel()  # (w su,)
            uu, vv = np.meshgrid(fu * (W / w) - 0.5, fv * (H / h) - 0.5)  # (h sv, w su)
            xy, down = ground_hits(self.camera, np.stack([uu.ravel(), vv.ravel()], axis=1))
            ok = down & (np.hypot(xy[:, 0], xy[:, 1]) <= self.range_m)
            xy = xy.reshape(h, sv, w, su, 2).transpose(0, 2, 1, 3, 4).reshape(h, w, sv * su, 2)
            ok = ok.reshape(h, sv, w, su).transpose(0, 2, 1, 3).reshape(h, w, sv * su)
            self._grids[hw] = (xy, ok)
        return self._grids[hw]

    def ground_points(self, mask: BoolArray) -> FloatArray:
        """(M, 2) base-frame ground points [m] under the True pixels of ``mask`` (h, w)."""
        xy, ok = self._grid(tuple(mask.shape))  # type: ignore[arg-type]
        return xy[mask][ok[mask]]


def _cell_keys(ij: NDArray[np.int64]) -> NDArray[np.int64]:
    """(M, 2) cell indices -> (M,) one int64 each (row in the high 32 bits), for sorting and
    membership tests without a dense grid (odometry can run far from its origin)."""
    return (ij[:, 0] << 32) + (ij[:, 1] & 0xFFFFFFFF)


@dataclass(frozen=True)
class KeepOutCells:
    """Confirmed keep-out cells of the odometry frame's grid and when each was last seen."""

    keys: NDArray[np.int64]  # (M,) sorted `_cell_keys` of floor(odom xy / cell_m)
    seen_s: FloatArray  # (M,) [s]
    cell_m: float

    def __len__(self) -> int:
        return len(self.seen_s)

    @property
    def xy_odom(self) -> FloatArray:
        """(M, 2) cell centres in the odometry frame [m]."""
        i = self.keys >> 32
        j = (self.keys & 0xFFFFFFFF).astype(np.uint32).astype(np.int32)  # the low half, signed
        return (np.stack([i, j], axis=1) + 0.5) * self.cell_m


class KeepOutMemory:
    """Keep-out ground cells in the odometry frame, each kept ``memory_s`` after it was last seen.

    A cell counts once it was seen in ``min_frames`` frames: a misread region (a shadow read as a
    hole) lands somewhere else in every frame, a real hole in the same place. Owned by the
    segmentation task; every frame's `update` returns an immutable `KeepOutCells`.
    """

    def __init__(self, cell_m: float, memory_s: float, min_frames: int = 2):
        self.cell_m = float(cell_m)
        self.memory_s = float(memory_s)
        self.min_frames = int(min_frames)
        self._keys = np.zeros(0, np.int64)  # sorted
        self._seen = np.zeros(0)
        self._count = np.zeros(0, np.int64)

    def update(self, points_base: ArrayLike, pose: Pose2D, now_s: float) -> KeepOutCells:
        """Add ground points seen from ``pose`` (base frame, (M, 2)) at ``now_s``; drop old cells."""
        p = np.asarray(points_base, dtype=np.float64).reshape(-1, 2)
        new = np.unique(_cell_keys(np.floor(pose.to_odom(p) / self.cell_m).astype(np.int64)))
        keys = np.union1d(self._keys, new)  # sorted
        seen = np.full(len(keys), -np.inf)
        count = np.zeros(len(keys), np.int64)
        old = np.searchsorted(keys, self._keys)
        seen[old], count[old] = self._seen, self._count
        at = np.searchsorted(keys, new)
        seen[at] = float(now_s)
        count[at] += 1
        keep = seen >= now_s - self.memory_s
        self._keys, self._seen, self._count = keys[keep], seen[keep], count[keep]
        ok = self._count >= self.min_frames
        return KeepOutCells(self._keys[ok], self._seen[ok], self.cell_m)


class KeepOutTracker:
    """Everything the keep-out term needs from the segmenter: each frame's mask of the configured
    classes, put on the ground and into the memory. One per segmentation task (`semnav frame` uses
    one for its single frame, with ``min_frames=1``)."""

    def __init__(self, camera: CameraModel, cfg: SelectionConfig, min_frames: int | None = None):
        self.classes = tuple(cfg.keep_out_classes)
        self.projector = KeepOutProjector(camera, cfg.keep_out_range_m)
        frames = cfg.keep_out_min_frames if min_frames is None else min_frames
        self.memory = KeepOutMemory(cfg.keep_out_cell_m, cfg.keep_out_memory_s, frames)

    def update(
        self, probs: NDArray[np.floating], class_names: Sequence[str], pose: Pose2D, now_s: float
    ) -> KeepOutCells:
        """One segmented frame (the class maps S_i and their names), seen from odometry ``pose``."""
        mask = keep_out_mask(probs, class_names, self.classes)
        seen = self.projector.ground_points(mask) if mask is not None else np.zeros((0, 2))
        return self.memory.update(seen, pose, now_s)


def keep_out_hits(
    polylines_xy: ArrayLike, cells: KeepOutCells, frame: Pose2D, cfg: SelectionConfig
) -> BoolArray:
    """Which segments come near a keep-out cell, (K, T).

    Args:
        polylines_xy: (K, T+1, 2): where each path starts, then its T waypoints, in the base frame
            of ``frame`` (an odometry pose) [m].
        cells: the remembered keep-out cells (odometry frame).
    Segment j (point j-1 to waypoint j) is sampled every <= ``keep_out_step_m`` on the path and on
    two lines ``keep_out_margin_m`` to either side; it hits when a sample falls in a cell. One
    compiled pass (`_hits_kernel`), a segment's samples stopping at its first hit; the arithmetic is
    the numpy formulation's (tests/selection/test_keep_out.py), in the same order, so the cells
    (and the hits) are the same.
    """
    p = np.asarray(polylines_xy, dtype=np.float64)[..., :2]
    if p.ndim != 3 or p.shape[1] < 2:
        raise ValueError(f"polylines_xy: expected shape (K, T+1, 2), got {p.shape}")
    K, T = p.shape[0], p.shape[1] - 1
    out = np.zeros((K, T), bool)
    if len(cells) == 0 or K == 0:
        return out
    length = np.hypot(*(p[:, 1:] - p[:, :-1]).transpose(2, 0, 1))  # (K, T), as numpy rounds it
    n = max(1, int(np.ceil(float(length.max(initial=0.0)) / cfg.keep_out_step_m)))
    c, s = math.cos(frame.yaw_rad), math.sin(frame.yaw_rad)
    keys = np.ascontiguousarray(cells.keys, dtype=np.int64)
    _hits_kernel(
        np.ascontiguousarray(p), length, n, float(cfg.keep_out_margin_m), frame.x_m, frame.y_m, c, s,
        float(cells.cell_m), keys, out,
    )  # fmt: skip
    return out


@njit
def _hits_kernel(p, length, n, margin, fx, fy, c, s, cell_m, keys, out):  # pragma: no cover
    """`keep_out_hits` for (K, T+1, 2) paths `p` with (K, T) segment lengths: out[k, j] = True when
    one of segment j's 3 n samples (fractions i / n on the path and at -margin, +margin along its
    normal), moved into the odometry frame, falls in a cell of the sorted `keys`."""
    side = (0.0, -margin, margin)
    for k in range(p.shape[0]):
        for j in range(p.shape[1] - 1):
            sx = p[k, j + 1, 0] - p[k, j, 0]
            sy = p[k, j + 1, 1] - p[k, j, 1]
            d = max(length[k, j], 1e-9)
            nx = -sy / d
            ny = sx / d
            hit = False
            for i in range(1, n + 1):
                f = i / n
                ax = p[k, j, 0] + f * sx
                ay = p[k, j, 1] + f * sy
                for q in range(3):
                    x = ax + side[q] * nx
                    y = ay + side[q] * ny
                    ox = fx + c * x - s * y
                    oy = fy + s * x + c * y
                    key = (np.int64(math.floor(ox / cell_m)) << 32) + (
                        np.int64(math.floor(oy / cell_m)) & 0xFFFFFFFF
                    )
                    # First key >= key; written out because numba's np.searchsorted on a scalar
                    # made the bench's keep_out case slower (0.78 against 0.67 ms a call).
                    lo, hi = 0, keys.shape[0]
                    while lo < hi:
                        mid = (lo + hi) >> 1
                        if keys[mid] < key:
                            lo = mid + 1
                        else:
                            hi = mid
                    if lo < keys.shape[0] and keys[lo] == key:
                        hit = True
                        break
                if hit:
                    break
            out[k, j] = hit


def keep_out_terms(
    polylines_xy: ArrayLike, cells: KeepOutCells | None, frame: Pose2D, cfg: SelectionConfig
) -> FloatArray | None:
    """The keep-out addition to each segment's c_j, (K, T): ``keep_out_cost`` where
    `keep_out_hits`; None when there is nothing to add (no cells, or a zero cost)."""
    if cells is None or len(cells) == 0 or cfg.keep_out_cost <= 0:
        return None
    return cfg.keep_out_cost * keep_out_hits(polylines_xy, cells, frame, cfg)
