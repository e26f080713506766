"""Collision filter, Eq. (filtro-col), for all K candidates at once.

    theta_i = atan2(z_i - z_{i-1}, sqrt(dx^2 + dy^2)),   discard the trajectory if any theta_i > theta_max,

with z_i the maximum elevation inside the robot's square footprint d_foot centred on the path.

How this module applies the equation
------------------------------------
* **Footprint max.** ``z`` at a path point is the maximum of the elevation map over the axis-aligned
  square of side d_foot centred on it, read from `footprint_max_map`, a max filter of the map
  computed once per map (cv2.dilate). A footprint with no known cell is *unknown*; a partly known
  one uses its known cells.
* **Densification.** Each path (the robot's position, then its T waypoints) is resampled every
  ``densify_step_m`` of arc length (0.1 m by default, one map cell), so a thin pole between two
  waypoints 1 s (up to 2 m) apart is inside some sample's footprint and is not skipped.
* **Slope baseline.** The paper takes theta between consecutive waypoints, which makes the blocked
  step height scale with speed (a 0.5 m wall passes a 1.5 m segment at theta_max = 25 deg). Here
  z_{i-1} is the footprint max ``slope_baseline_m`` (default 0.9 m, one robot length) behind along
  the path, i.e. the pitch the robot would take with its rear there and its front at z_i. On a
  uniform ramp this gives exactly the ramp angle; a step of height h is blocked when
  atan(h / slope_baseline_m) > theta_max (h > 0.42 m at 25 deg). Behind the robot's start the
  ground is taken at z = 0 (the base frame's ground plane), and the robot's own footprint at the
  start counts as ground (the LiDAR does not see under the robot; any return there is the robot).
* **A face after unseen ground.** A LiDAR high on a vehicle sees no ground within its blind ring
  (~3.7 m for an HDL-64 at 1.73 m), nor in the shadow behind an obstacle, so a wall first seen
  3 m ahead has no known sample a baseline before it. Measured from the last known sample (the
  robot's own cell) over the whole gap, a 1 m wall 3 m ahead climbs at 18 deg and passes, and
  once past its face the baseline falls on the wall itself. What the LiDAR does see is the face:
  returns stacked in height within one cell (the map keeps each cell's lowest return, and
  `FootprintMap.span_max_m` holds the largest span in each footprint). A ramp never looks like
  that: its returns spread along the ground, a few cm of height per 0.1 m cell. So where the
  baseline point is unknown and the footprint holds a cell spanning more than
  ``face_min_m`` (0.1 m: steeper than 45 deg within one cell), the rise is measured from the last
  known height (the ground the robot stands on, z = 0, in the blind ring) over the baseline: the
  face's foot is hidden, and the ground is taken to run level up to it. A step is then blocked
  at the same height as when its foot is seen (h > 0.42 m at 25 deg); a 15 cm curb or 30 cm
  grass, also faces, climb 9 and 18 deg and pass; a ramp whose foot is unseen (no face) keeps the
  slope over the true distance, which is its own angle or less.
* **One pass per path.** `_filter_kernel` (numba, semnav.jit) walks each path sample by sample:
  position, footprint max, slope test, with no (samples x K) temporaries; 200 paths x 12 waypoints
  take ~0.3 ms. Samples off the map are unknown.
* **Unknown footprints** follow ``CollisionConfig.unknown``: ``free`` skips them and measures the
  next slope from the last known point, over the true distance; ``blocked`` makes them collide;
  ``blocked_beyond`` makes them collide only farther than ``range_m`` from the robot;
  ``blocked_near`` makes them collide between ``near_m[0]`` and ``near_m[1]`` from the robot, where
  the LiDAR sees flat ground in every footprint, so that a footprint with no return is a drop
  (a hole, a ditch: a negative obstacle shows only as the shadow beyond its rim) or the shadow of
  an obstacle; ``holes`` makes a footprint collide where `FootprintMap.hole` finds a drop in it (cells the
  LiDAR would have put a ring on had the ground been there, `gap_cells`, or a return from below a
  rim its beam passed over, `seen_into_cells`), known or not: a hole
  narrower than the footprint leaves returns around it. Points off the map are unknown.
* Only climbs are tested (theta > theta_max, signed as in the paper); drops are not.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import TYPE_CHECKING

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from semnav.jit import njit
from semnav.selection.elevation import ElevationMap

if TYPE_CHECKING:
    from semnav.config.schema import CollisionConfig


@dataclass(frozen=True)
class FootprintMap:
    """Max filter of an elevation map over the robot's square footprint (computed once per map)."""

    z_max_m: NDArray[np.float32]  # (n_x, n_y) max known height in the footprint [m]; NaN = none known
    origin_m: tuple[float, float]  # as the source `ElevationMap`
    resolution_m: float
    footprint_m: float  # d_foot [m]
    kernel_cells: int  # odd side of the square kernel [cells]
    # (n_x, n_y) largest height span of one cell in the footprint [m] (a vertical face); NaN =
    # none known; None: the map kept no lowest returns
    span_max_m: NDArray[np.float32] | None = None
    blind_m: float = 0.0  # as the source `ElevationMap`: the LiDAR's blind ring [m]
    sensor_xy_m: tuple[float, float] = (0.0, 0.0)
    source: ElevationMap | None = field(default=None, repr=False, compare=False)  # for `hole`
    # (n_x, n_y) hole cells earlier scans found, moved into this map (`with_remembered`); None: none
    remembered: NDArray[np.bool_] | None = field(default=None, repr=False, compare=False)

    def with_remembered(self, cells: NDArray[np.bool_]) -> FootprintMap:
        """This map with the hole cells earlier scans found (`cells`, in this map's grid) counted as
        drop cells: a hole inside the blind ring, where no scan sees it, stays a hole. The drops
        this scan found are not searched again."""
        out = replace(self, remembered=cells)
        for name in ("_drops", "ground_m"):  # cached_property slots that do not read `remembered`
            if name in self.__dict__:
                out.__dict__[name] = self.__dict__[name]
        return out

    @cached_property
    def _drops(self) -> tuple[NDArray[np.bool_], NDArray[np.bool_]] | None:
        """(drop cells `gap_cells`, footprints with a drop seen into); None without the LiDAR's geometry."""
        emap = self.source
        if emap is None or emap.ring_step_rad <= 0 or emap.sensor_z_m <= 0:
            return None
        seen = np.zeros(emap.shape, np.bool_)
        if emap.low_m is not None:
            # A drop seen: a footprint holding a return from below a rim the beam passed over (a
            # ditch whose floor or far wall the beams reach, `seen_into_cells`).
            kernel = np.ones((self.kernel_cells, self.kernel_cells), np.uint8)
            floor = seen_into_cells(emap, self.ground_m)
            seen = cv2.dilate(floor.view(np.uint8), kernel).astype(np.bool_)
        return gap_cells(emap, self.ground_m), seen

    @cached_property
    def ground_m(self) -> NDArray[np.float32]:
        """(n_x, n_y) the ground level around each cell (`local_ground`), where a drop's floor is
        measured from; the base frame's z = 0 where the map has no lowest returns."""
        if self.source is None:
            return np.zeros(self.z_max_m.shape, np.float32)
        return ground_around(self.source)

    @cached_property
    def hole(self) -> NDArray[np.bool_] | None:
        """(n_x, n_y) hole footprints: those holding a drop cell (`gap_cells`, or a remembered one), and those with a drop
        seen into; None without the LiDAR's geometry. Computed on first use (unknown.mode holes only)."""
        drops = self._drops
        if drops is None:
            return None
        gap, seen = drops
        if self.remembered is not None:
            gap = gap | self.remembered
        kernel = np.ones((self.kernel_cells, self.kernel_cells), np.uint8)
        return cv2.dilate(gap.view(np.uint8), kernel).astype(np.bool_) | seen

    @cached_property
    def hole_cells(self) -> NDArray[np.bool_] | None:
        """(n_x, n_y) the map cells of the holes `hole` found, for the local planner's obstacle map
        (which tests the robot's centre against a clearance, not a footprint): the drop cells, and
        the cells a footprint with a drop seen into covers that hold no return or one far below the
        ground around it (a ditch's floor), and the remembered ones. None where `hole` is None."""
        drops = self._drops
        if drops is None or self.source is None:
            return None
        gap, seen = drops
        kernel = np.ones((self.kernel_cells, self.kernel_cells), np.uint8)
        covered = cv2.dilate(seen.view(np.uint8), kernel).astype(np.bool_)
        with np.errstate(invalid="ignore"):
            floor = ~(self.source.height_m > self.ground_m - DROP_M)  # NaN (no return) counts
            cells = gap | (covered & floor)
        return cells if self.remembered is None else cells | self.remembered


#: The ground level around a cell is read over this square [m] (`local_ground`): wider than the
#: worlds' widest ditch (1.2 m) so that its rims outvote its floor.
GROUND_WINDOW_M = 3.0
#: ... and is this percentile of the lowest returns there: the ground wherever a quarter of the
#: window's returns come from it (an obstacle's tops can fill the rest), while a ditch's floor, which
#: the beams reach only at its far wall, stays under it.
GROUND_PERCENTILE = 25.0


def local_ground(low_m: NDArray[np.float32], resolution_m: float) -> NDArray[np.float32]:
    """(n_x, n_y) the ground level around each cell (ours): the `GROUND_PERCENTILE` of the lowest
    returns in the `GROUND_WINDOW_M` square of ~1 m blocks about the cell's block, so a ditch's
    floor lies below its rims and a bush's base does not, on a slope as on level ground. NaN where
    the window holds no return.

    Against the base frame's z = 0, a downhill 1 m below the robot made every bush a drop seen into;
    with the median, a hedge or a building whose tops filled half the window lifted the ground to
    them, and the ground in front of them was a drop (eval route 5: 200-1600 false hole cells).
    """
    n_x, n_y = low_m.shape
    b = max(1, round(1.0 / resolution_m))  # block side [cells]
    nbx, nby = -(-n_x // b), -(-n_y // b)
    padded = np.full((nbx * b, nby * b), np.inf, np.float32)  # inf: no return (sorts last)
    padded[:n_x, :n_y] = np.where(np.isnan(low_m), np.inf, low_m)
    blocks = padded.reshape(nbx, b, nby, b).transpose(0, 2, 1, 3).reshape(nbx, nby, b * b)
    k = max(1, round(GROUND_WINDOW_M / (b * resolution_m))) // 2  # blocks each side
    edge = np.pad(blocks, ((k, k), (k, k), (0, 0)), constant_values=np.inf)
    window = np.concatenate(
        [
            edge[k + di : k + di + nbx, k + dj : k + dj + nby]
            for di in range(-k, k + 1)
            for dj in range(-k, k + 1)
        ],
        axis=2,
    )  # (nbx, nby, (2k+1)^2 b^2) every lowest return in the window
    n = np.isfinite(window).sum(axis=2)  # (nbx, nby) returns in each window
    rank = np.maximum((GROUND_PERCENTILE / 100.0 * (n - 1)).astype(np.int64), 0)
    coarse = np.take_along_axis(np.sort(window, axis=2), rank[..., None], axis=2)[..., 0]
    coarse[n == 0] = np.nan
    return np.repeat(np.repeat(coarse, b, 0), b, 1)[:n_x, :n_y].astype(np.float32)


def ground_around(emap: ElevationMap) -> NDArray[np.float32]:
    """(n_x, n_y) `local_ground` of the map's lowest returns; the base frame's z = 0 where it kept none."""
    if emap.low_m is None:
        return np.zeros(emap.shape, np.float32)
    return local_ground(emap.low_m, emap.resolution_m)


def footprint_max_map(emap: ElevationMap, footprint_m: float) -> FootprintMap:
    """z_i of Eq. (filtro-col) for every cell: max elevation in the d_foot square centred there.

    The kernel is the odd number of cells closest to d_foot / resolution (9 for 0.9 m at 0.1 m).
    """
    if footprint_m <= 0:
        raise ValueError(f"footprint_m must be positive, got {footprint_m}")
    n = max(1, 2 * round(footprint_m / emap.resolution_m / 2.0 - 0.5) + 1)
    lowest = np.finfo(np.float32).min  # unknown; also cv2's border value for dilate
    filled = np.where(np.isnan(emap.height_m), lowest, emap.height_m).astype(np.float32)
    kernel = np.ones((n, n), np.uint8)
    z = cv2.dilate(filled, kernel)
    z[z <= lowest] = np.nan
    span: NDArray[np.float32] | None = None
    if emap.span_m is not None:
        filled_span = np.where(np.isnan(emap.span_m), lowest, emap.span_m).astype(np.float32)
        span = np.asarray(cv2.dilate(filled_span, kernel), np.float32)
        span[span <= lowest] = np.nan
    return FootprintMap(
        z,
        emap.origin_m,
        emap.resolution_m,
        float(footprint_m),
        int(n),
        span,
        emap.blind_m,
        emap.sensor_xy_m,
        emap,
    )


@njit
def _ray_cell(x0, y0, res, sx, sy, ux, uy, rr, n_x, n_y):  # pragma: no cover - compiled
    """(i, j) of the map cell at range rr along the unit ray (ux, uy) from the sensor; (-1, -1) off the map."""
    ci = int(np.floor((sx + rr * ux - x0) / res))
    cj = int(np.floor((sy + rr * uy - y0) / res))
    if 0 <= ci < n_x and 0 <= cj < n_y:
        return ci, cj
    return -1, -1


@njit
def _on_arc(h, ci, cj):  # pragma: no cover - compiled
    """Whether known cell (ci, cj) lies on a ring's arc: at least two of its 8 neighbours known.
    A full scan's ring is a continuous arc of returns; a thinned or voxel-filtered cloud leaves
    lone returns, between which every ray would see a long gap."""
    n_x, n_y = h.shape
    k = 0
    for di in range(-1, 2):
        for dj in range(-1, 2):
            a, b = ci + di, cj + dj
            if (di != 0 or dj != 0) and 0 <= a < n_x and 0 <= b < n_y and not np.isnan(h[a, b]):
                k += 1
    return k >= 2


@njit
def _grade_before(h, x0, y0, res, sx, sy, ux, uy, rn, zn, back_m, n_x, n_y):  # pragma: no cover - compiled
    """The ground's rise per metre toward a near side N (range rn, height zn) along the ray (ux,
    uy), from the first known cell 0.8 m to `back_m` before it; NaN where none is known."""
    step = 0.5 * res
    rr = rn - 0.8
    while rr > max(rn - back_m, step):
        ci, cj = _ray_cell(x0, y0, res, sx, sy, ux, uy, rr, n_x, n_y)
        if ci >= 0 and not np.isnan(h[ci, cj]):
            return (zn - h[ci, cj]) / (rn - rr)
        rr -= step
    return np.nan


@njit
def _gap_kernel(
    h, g, rim, x0, y0, res, sx, sy, H, d_el, r_lo, r_hi, reach, tol, out
):  # pragma: no cover - compiled
    """Per unknown cell in the band: the gap along its ray, from the last known cell before it (N,
    range r_n, height z_n, no more than `rim` above the ground g there) to the first one after it
    (F, r_f); a drop where that gap is longer than
    the level ground's ring spacing allows, the ground beyond comes back up to z_n, and no known
    cell in front hides the ground there (each casts its line of sight over the ground
    interpolated from N to the far side)."""
    n_x, n_y = h.shape
    step = 0.5 * res
    for i in range(n_x):
        for j in range(n_y):
            out[i, j] = False
            if not np.isnan(h[i, j]):
                continue
            dx = x0 + (i + 0.5) * res - sx
            dy = y0 + (j + 0.5) * res - sy
            r = np.sqrt(dx * dx + dy * dy)
            if not (r_lo < r <= r_hi):
                continue
            ux, uy = dx / r, dy / r
            rn, zn = -1.0, np.nan  # N: the last known cell before this one
            rr = r - step
            while rr > step:
                ci, cj = _ray_cell(x0, y0, res, sx, sy, ux, uy, rr, n_x, n_y)
                if ci >= 0 and not np.isnan(h[ci, cj]):
                    rn, zn = rr, h[ci, cj]
                    break
                rr -= step
            if rn < 0 or zn >= H or zn > g[ci, cj] + rim or not _on_arc(h, ci, cj):
                continue  # nothing before it, or N is an obstacle's top (its shadow), or a lone return
            grade = _grade_before(h, x0, y0, res, sx, sy, ux, uy, rn, zn, 2.0, n_x, n_y)  # toward N
            grade = 0.0 if np.isnan(grade) else min(max(grade, -0.3), 0.3)
            rf = -1.0  # F: the first known cell after it
            rr = r + step
            while rr <= r + reach:
                ci, cj = _ray_cell(x0, y0, res, sx, sy, ux, uy, rr, n_x, n_y)
                if ci < 0:
                    break
                if not np.isnan(h[ci, cj]):
                    rf = rr if _on_arc(h, ci, cj) else -1.0  # a lone return tells nothing
                    break
                rr += step
            if rf < 0:
                continue  # no far side seen (the world's edge, out of range): no drop to tell
            dive = (H - zn) / rn + grade  # the beam's descent relative to the ground at N
            if dive <= 0.02:
                continue  # grazing: the rings may lie any distance apart
            spacing = rn * d_el / dive  # ring spacing on that ground [m]
            if rf - rn <= 2.0 * spacing + 2.0 * res:
                continue  # one missing ring at most: ground
            # The ground beyond, were there no drop: the highest return within 0.5 m past F, against
            # the ground at N carried on at its grade.
            ok = False
            zr = -np.inf
            rr = rf
            while rr <= rf + 0.5:
                ci, cj = _ray_cell(x0, y0, res, sx, sy, ux, uy, rr, n_x, n_y)
                if ci >= 0 and not np.isnan(h[ci, cj]):
                    ok = ok or h[ci, cj] >= zn + grade * (rr - rn) - tol
                    zr = max(zr, h[ci, cj])
                rr += step
            if not ok:
                continue  # the ground falls away (a crest, a shadow behind an obstacle's top)
            zg = zn + (zr - zn) * (r - rn) / (rf - rn)  # the ground here, were it there
            hidden = False
            rr = rn
            while rr > step:
                ci, cj = _ray_cell(x0, y0, res, sx, sy, ux, uy, rr, n_x, n_y)
                if ci >= 0:
                    zo = h[ci, cj]
                    if not np.isnan(zo) and (zo >= H or H - (H - zo) * r / rr >= zg - res):
                        hidden = True
                        break
                rr -= step
            out[i, j] = not hidden


@njit
def _front_kernel(h, g, rim, x0, y0, res, sx, sy, r_lo, ii, jj, out):  # pragma: no cover - compiled
    """Per cell (ii[k], jj[k]): whether the last known cell before it on its ray lies past r_lo and
    at ground level (no more than `rim` above g there): a near side `_gap_kernel` could start from."""
    n_x, n_y = h.shape
    step = 0.5 * res
    for k in range(ii.shape[0]):
        dx = x0 + (ii[k] + 0.5) * res - sx
        dy = y0 + (jj[k] + 0.5) * res - sy
        r = np.sqrt(dx * dx + dy * dy)
        out[k] = False
        if r <= r_lo:
            continue
        ux, uy = dx / r, dy / r
        rr = r - step
        while rr > r_lo:
            ci, cj = _ray_cell(x0, y0, res, sx, sy, ux, uy, rr, n_x, n_y)
            if ci >= 0 and not np.isnan(h[ci, cj]):
                out[k] = h[ci, cj] <= g[ci, cj] + rim
                break
            rr -= step


@njit
def _seen_kernel(
    h, g, rim, x0, y0, res, sx, sy, low, H, r_lo, reach, drop, tol, shadow, out
):  # pragma: no cover - compiled
    """Per cell with a lowest return L (height z_l, range r): whether it lies in a drop seen into
    past a near rim N on its ray. Back from L the walk passes unknown cells (the rim's shadow) and
    returns within drop / 2 of z_l (the drop's floor) up to the first other return: N. z_l lies
    more than `drop` below N carried on at the ground's grade before it, and below the ground
    around L (g there); N is ground (no more than `rim` above g there), and the beam that returned
    from L passed over it (within `tol`), not under it (a canopy). Where the walk reaches the blind ring (past r_lo, within `reach`) over
    unknown cells at least `shadow` long, N is the ground the robot stands on (z = 0, or the ground
    around L where that is lower: a downhill), and the ground past L comes back up to it within
    `reach` (a far rim). A return counts as the floor where its cell's lowest return does (a far
    wall's face spans from its foot to its top in one cell)."""
    n_x, n_y = h.shape
    step = 0.5 * res
    for i in range(n_x):
        for j in range(n_y):
            out[i, j] = False
            zl = low[i, j]
            if np.isnan(zl) or zl >= H or not zl < g[i, j] - drop:
                continue  # (both rims below are no higher than g: only a return below it can be in a drop)
            dx = x0 + (i + 0.5) * res - sx
            dy = y0 + (j + 0.5) * res - sy
            r = np.sqrt(dx * dx + dy * dy)
            if r <= r_lo:
                continue
            ux, uy = dx / r, dy / r
            rn, zn = -1.0, 0.0
            rk = r  # the nearest return the walk passed (the floor's near end)
            stop = max(r - reach, r_lo)
            rr = r - step
            while rr > stop:
                ci, cj = _ray_cell(x0, y0, res, sx, sy, ux, uy, rr, n_x, n_y)
                if ci >= 0 and not np.isnan(h[ci, cj]):
                    if low[ci, cj] >= zl + 0.5 * drop:  # (a far wall's face reaches its floor)
                        rn, zn = rr, h[ci, cj]
                        break
                    rk = rr
                rr -= step
            if rn < 0:
                if stop > r_lo:
                    continue  # no rim within reach: a slope, or level ground
                # The walk reached the blind ring: N is the ground the robot stands on, where the
                # rim's shadow runs unseen from the blind ring to the floor (a slope has rings there).
                # A downhill from the robot's feet widens the blind ring too: the rim is taken no
                # higher than the ground around L (`local_ground`, the slope there), and the ground
                # past L must come back up to it (within `tol`), as a hole's far rim does.
                zn = min(g[i, j], 0.0)
                if rk - r_lo < shadow or zl >= zn - drop:
                    continue
                rr = r + step
                while rr <= r + reach and not out[i, j]:
                    ci, cj = _ray_cell(x0, y0, res, sx, sy, ux, uy, rr, n_x, n_y)
                    out[i, j] = ci >= 0 and h[ci, cj] >= zn - tol  # NaN: False
                    rr += step
                continue
            if zn > g[ci, cj] + rim:
                continue  # N is an obstacle's top (a bush): what lies behind it is its shadow
            if H - (H - zl) * rn / r < zn - tol:
                continue  # the beam passed under N (a canopy), not over a rim
            grade = _grade_before(h, x0, y0, res, sx, sy, ux, uy, rn, zn, 3.0, n_x, n_y)  # toward N
            if np.isnan(grade):  # none seen (the blind ring, sparse rings): from the robot's feet
                grade = zn / rn
            grade = min(max(grade, -0.3), 0.3)
            # ... and below the ground around L as well (`local_ground`): a bump's top was N, and
            # the grade up to it rose
            out[i, j] = zl < min(zn + grade * (r - rn), g[i, j]) - drop


def _ray_args(emap: ElevationMap, ground_m: NDArray[np.float32]) -> tuple:
    """The arguments `_gap_kernel`, `_front_kernel` and `_seen_kernel` open with: heights, the ground around each
    cell (NaN: no limit on the near side), `GAP_RIM_M`, the grid's origin and resolution, and the
    sensor's place."""
    sx, sy = emap.sensor_xy_m
    return (
        np.ascontiguousarray(emap.height_m, dtype=np.float32),
        np.ascontiguousarray(np.nan_to_num(ground_m, nan=np.inf), dtype=np.float32),
        GAP_RIM_M,
        float(emap.origin_m[0]),
        float(emap.origin_m[1]),
        float(emap.resolution_m),
        float(sx),
        float(sy),
    )


def ground_in_front(
    emap: ElevationMap, ground_m: NDArray[np.float32], cells: NDArray[np.bool_]
) -> NDArray[np.bool_]:
    """(n_x, n_y) of `cells`, those `gap_cells` could have found a drop in this scan: the last
    return before each on its ray lies past the blind ring and at ground level (`GAP_RIM_M`). A
    cell whose near side is inside the blind ring, or behind an obstacle's top, is not one: no
    scan tells there whether ground is missing."""
    out = np.zeros(emap.shape, np.bool_)
    if emap.sensor_z_m <= 0 or emap.ring_step_rad <= 0 or not cells.any():
        return out
    ii, jj = np.nonzero(cells)
    hit = np.zeros(ii.shape[0], np.bool_)
    _front_kernel(*_ray_args(emap, ground_m), _band(emap)[0], ii.astype(np.int64), jj.astype(np.int64), hit)
    out[ii[hit], jj[hit]] = True
    return out


#: A drop seen into: its rim lies at most this far before the return from below it, along the
#: ray [m]: wider than the worlds' widest hole (1.2 m) with its far wall.
SEEN_REACH_M = 2.0
#: ... and where its rim lies in the blind ring, the unseen run from the blind ring to the floor
#: is at least this long [m]: level ground puts its rings there ~0.1 m apart.
SEEN_SHADOW_M = 0.4


def seen_into_cells(emap: ElevationMap, ground_m: NDArray[np.float32] | None = None) -> NDArray[np.bool_]:
    """(n_x, n_y) cells holding a return from inside a drop seen into (ours): the lowest return
    lies more than `DROP_M` below the ground around it and below a near rim on its ray, within
    `SEEN_REACH_M` before it (`_seen_kernel`). The rim is ground (within `GAP_RIM_M` of the ground
    around it), and the beam that returned from below passed over it, not under it. Where the
    ray's near side lies in the blind ring, the rim is the ground the robot stands on, and the
    ground past the return must come back up to it (a far rim).

    Against the ground around the cell (`local_ground`) alone, a window of tree canopies over a
    downhill whose sparse grazing rings were the only ground lifted the ground 2.3 m above the
    slope, and the slope 15-17 m out was a drop (eval episode map-upper-bound_route3_rep0:
    300-450 false cells a scan and a stall). Measured from the rim the beam passed over, the
    slope falls as the grade before the rim says it should, and the canopy lies above the beam."""
    out = np.zeros(emap.shape, np.bool_)
    H = float(emap.sensor_z_m)
    if H <= 0 or emap.low_m is None:
        return out
    _seen_kernel(
        *_ray_args(emap, ground_around(emap) if ground_m is None else ground_m),
        np.ascontiguousarray(emap.low_m, dtype=np.float32),
        H,
        _band(emap)[0],
        SEEN_REACH_M,
        DROP_M,
        emap.resolution_m,
        SEEN_SHADOW_M,
        out,
    )
    return out


#: Unknown cells along a ray are looked through this far for the far side of a drop [m].
GAP_REACH_M = 3.0
#: A drop cell needs this many drop cells in its 5x5 cells (itself included).
GAP_MIN_CELLS = 6
#: The ground beyond a drop comes back to within this of the near side's height [m].
GAP_TOL_M = 0.15
#: A drop's near rim (N) is ground: its highest return at most this above the ground around it
#: (`local_ground`) [m]. Higher, N is an obstacle's top (a bush, a low wall) and the unknown cells
#: behind it are its shadow, whatever the far side: behind a 0.7 m bush, a 1.5 m wall's face came
#: back "up to the rim" and its grass was a drop (eval route 4, NoCol: 50-200 false cells a scan).
GAP_RIM_M = 0.3


def _band(emap: ElevationMap) -> tuple[float, float]:
    """(r_lo, r_hi) the ranges from the sensor where `gap_cells` can tell a drop [m]: past the
    blind ring, while level ground's rings lie under 0.8 d_foot (at 0.9 m) apart."""
    return float(emap.blind_m) + emap.resolution_m, float(
        np.sqrt(0.8 * 0.9 * emap.sensor_z_m / emap.ring_step_rad)
    )


def drop_band(emap: ElevationMap) -> NDArray[np.bool_]:
    """(n_x, n_y) the cells this scan can tell a drop in (`gap_cells`' band of ranges); all False
    without the LiDAR's geometry. A remembered hole outside it (inside the blind ring) stays."""
    if emap.sensor_z_m <= 0 or emap.ring_step_rad <= 0:
        return np.zeros(emap.shape, np.bool_)
    r_lo, r_hi = _band(emap)
    (x0, y0), res = emap.origin_m, emap.resolution_m
    sx, sy = emap.sensor_xy_m
    x = x0 + (np.arange(emap.shape[0]) + 0.5) * res - sx
    y = y0 + (np.arange(emap.shape[1]) + 0.5) * res - sy
    r = np.hypot(x[:, None], y[None, :])
    return (r > r_lo) & (r <= r_hi)


def gap_cells(emap: ElevationMap, ground_m: NDArray[np.float32] | None = None) -> NDArray[np.bool_]:
    """(n_x, n_y) unknown cells that lie in a drop (ours): cells the LiDAR would have put a ring
    on, had the ground been there. `ground_m` (n_x, n_y) is the ground around each cell
    (`ground_around` when None).

    On level ground a spinning LiDAR at height H lays its rings r^2 d_el / (H - z) apart at range
    r on ground at height z. Along each ray from the sensor, a run of unknown cells from the last
    return before it (N) to the first one after (F) longer than two ring spacings is a drop
    (a hole or ditch whose near rim is N and whose far wall or far rim is F) when the ground past F
    comes back up to N's height (within `GAP_TOL_M`: not a slope falling away), N is ground (within
    `GAP_RIM_M` of the ground there: not an obstacle's top, behind which lies its shadow) and no known cell in front hides it (a line of sight over
    the ground interpolated between N and the far side). Only past the blind ring and while the
    ring spacing stays under 0.8 d_foot at 0.9 m (`_band`). A hole narrower than the
    robot's footprint counts as well: the footprint-wide "no return at all" test never sees it.
    """
    H = float(emap.sensor_z_m)
    out = np.zeros(emap.shape, np.bool_)
    if H <= 0 or emap.ring_step_rad <= 0:
        return out
    r_lo, r_hi = _band(emap)
    _gap_kernel(
        *_ray_args(emap, ground_around(emap) if ground_m is None else ground_m),
        H,
        float(emap.ring_step_rad),
        r_lo,
        r_hi,
        GAP_REACH_M,
        GAP_TOL_M,
        out,
    )
    # A lone gap cell is a cell the support rule left unknown, or a dropped return: a drop holds
    # several within 0.25 m (a 0.6 m ditch, the narrowest the worlds hold, ~40 % of its cells).
    near = cv2.boxFilter(
        out.view(np.uint8), cv2.CV_16U, (5, 5), normalize=False, borderType=cv2.BORDER_CONSTANT
    )
    return out & (near >= GAP_MIN_CELLS)


@dataclass(frozen=True)
class CollisionResult:
    feasible: NDArray[np.bool_]  # (K,) no tested slope above theta_max and no blocking unknown
    first_collision: NDArray[np.int64]  # (K,) index of the first waypoint whose segment collides; -1 none
    max_slope_rad: NDArray[np.float64]  # (K,) steepest measured climb [rad]; NaN if no known sample
    step_m: float  # densification step along the path [m]
    baseline_m: float  # slope baseline actually used (a whole number of steps) [m]
    n_samples: int  # samples per trajectory, S
    # (K,) why each path collides: REASON_NONE, _SLOPE, _FACE, _UNKNOWN or _WAYPOINT
    reason: NDArray[np.int8] | None = None
    # (K,) distance of the first colliding sample from the start, along the path [m]; NaN none
    collision_s_m: NDArray[np.float64] | None = None


#: Arc length beyond which a path is not sampled and its waypoints collide [m]. Twelve waypoints at
#: 2 m/s span 24 m; a longer path is malformed, and this bounds the work per call.
MAX_PATH_LENGTH_M = 100.0


def _check_trajectories(trajs_xy: ArrayLike) -> NDArray[np.float64]:
    t = np.asarray(trajs_xy, dtype=np.float64)
    if t.ndim != 3 or t.shape[2] < 2 or t.shape[1] < 1:
        raise ValueError(f"trajectories: expected shape (K, T >= 1, 2 or 3) in the base frame, got {t.shape}")
    return t[:, :, :2]


_FREE, _BLOCKED, _BLOCKED_BEYOND, _BLOCKED_NEAR, _HOLES = 0, 1, 2, 3, 4  # `unknown.mode`, as the kernel's int
_MODES = {
    "free": _FREE,
    "blocked": _BLOCKED,
    "blocked_beyond": _BLOCKED_BEYOND,
    "blocked_near": _BLOCKED_NEAR,
    "holes": _HOLES,
}


#: A footprint whose lowest return lies this far below both the ground around it (`local_ground`)
#: and its highest return holds a drop: a hole or ditch seen into (unknown.mode holes) [m]. Lower
#: than the 0.42 m step Eq. (filtro-col) blocks upwards (25 deg over the 0.9 m baseline): a sheer
#: drop tips the robot where a ramp of the same rise does not, and a hole's floor reads high (the
#: highest return per cell, the far wall's foot): the worlds' shallowest holes, 0.5 m deep, read
#: 0.38-0.40 m, and at 0.42 m one became ground as the robot came up to it (eval route 4, BaseL).
DROP_M = 0.3

#: `CollisionResult.reason` codes.
REASON_NONE, REASON_SLOPE, REASON_UNSEEN_GROUND, REASON_UNKNOWN, REASON_WAYPOINT = 0, 1, 2, 3, 4
REASON_HOLE = 5
REASON_NAMES = ("none", "slope", "step_from_unseen_ground", "unknown_policy", "bad_waypoint", "hole")


@njit
def _filter_kernel(
    pts: NDArray[np.float64],  # (K, T+1, 2) the start, then the T waypoints [m] (finite)
    cum: NDArray[np.float64],  # (K, T+1) arc length at each path point [m]
    length: NDArray[np.float64],  # (K,) arc length sampled [m]
    z_max: NDArray[np.float32],  # (n_x, n_y) footprint max; NaN = unknown
    span: NDArray[np.float32],  # (n_x, n_y) footprint's largest cell span [m]; NaN = none
    hole: NDArray[np.bool_],  # (n_x, n_y) hole footprints (`FootprintMap.hole`), for unknown.mode holes
    x0: float,
    y0: float,
    res: float,
    step: float,
    m: int,
    tan_max: float,
    face_min: float,
    blind: tuple[float, float, float],  # sensor x, y [m], squared blind-ring radius [m^2] (0: none)
    mode: int,
    range2: float,
    near2: tuple[float, float],
    s_first: NDArray[np.float64],  # out (K,) arc length of the first steep sample [m]; inf = none
    max_tan: NDArray[np.float64],  # out (K,) steepest tan(theta) measured; NaN = none known
    reason: NDArray[np.int8],  # out (K,) why the first steep sample is steep (REASON_*)
) -> None:
    """One pass along each path, sample by sample (see the module notes); no per-sample arrays."""
    K, T1, _ = pts.shape
    n_x, n_y = z_max.shape
    inv_res = 1.0 / res
    n_max = int(np.floor(length.max() / step + 1e-9)) + 1
    z = np.empty(n_max)  # z of each sample; NaN = unknown
    xs = np.empty(n_max)  # position of each sample [m]
    ys = np.empty(n_max)
    last = np.empty(n_max, np.int64)  # last known sample at or before each
    for k in range(K):
        s_first[k] = np.inf
        max_tan[k] = np.nan
        reason[k] = 0
        n = int(np.floor(length[k] / step + 1e-9)) + 1
        j = 0  # segment holding the sample: from point j to point j + 1
        # the first sample past point j + 1 is ceil(cum / step - 1e-9)
        nxt = np.ceil(cum[k, 1] / step - 1e-9) if T1 > 2 else np.inf
        for i in range(n):
            s = min(i * step, length[k])
            while i >= nxt:
                j += 1
                nxt = np.ceil(cum[k, j + 1] / step - 1e-9) if j + 2 < T1 else np.inf
            seg_len = cum[k, j + 1] - cum[k, j]
            t = (s - cum[k, j]) / seg_len if seg_len > 0 else 0.0
            x = pts[k, j, 0] + t * (pts[k, j + 1, 0] - pts[k, j, 0])
            y = pts[k, j, 1] + t * (pts[k, j + 1, 1] - pts[k, j, 1])
            face = False
            in_hole = False
            if i == 0:
                zi = 0.0  # the robot's own footprint is the ground it stands on
            else:
                r = np.floor((x - x0) * inv_res)
                c = np.floor((y - y0) * inv_res)
                inside = 0 <= r < n_x and 0 <= c < n_y
                zi = z_max[int(r), int(c)] if inside else np.nan
                face = inside and span[int(r), int(c)] > face_min  # False for NaN
                in_hole = inside and hole[int(r), int(c)]
            z[i] = zi
            xs[i] = x
            ys[i] = y
            known = not np.isnan(zi)
            last[i] = i if known or i == 0 else last[i - 1]
            why = 0
            if known:
                # Reference: the last known sample at or before i - m, or the ground behind the start.
                ref = i - m
                from_face = False
                if ref < 0:
                    z_ref, d = 0.0, m * step
                else:
                    ref_k = last[ref]
                    z_ref = z[ref_k]
                    # The baseline point is unseen, and this footprint holds a vertical face (its
                    # foot hidden) or the baseline point lies in the blind ring (its ground never
                    # seen): the ground last seen is taken to run level to one baseline back.
                    if ref_k < ref:
                        bx, by = xs[ref] - blind[0], ys[ref] - blind[1]
                        from_face = face or bx * bx + by * by < blind[2]
                    d = m * step if from_face else (i - ref_k) * step
                rise = zi - z_ref
                if i > 0 and not rise / d <= max_tan[k]:  # fmax: NaN never wins
                    max_tan[k] = rise / d
                steep = rise > tan_max * d
                why = 2 if from_face else 1
                if not steep and mode == _HOLES and in_hole:
                    steep, why = True, 5  # a drop cell in a footprint that holds returns too
            else:
                r2 = x * x + y * y
                steep = (
                    mode == _BLOCKED
                    or (mode == _BLOCKED_BEYOND and r2 > range2)
                    or (mode == _BLOCKED_NEAR and near2[0] < r2 <= near2[1])
                    or (mode == _HOLES and in_hole)
                )
                why = 5 if mode == _HOLES else 3
            if steep and s_first[k] == np.inf:
                s_first[k] = s
                reason[k] = why


def collision_filter(
    trajs_xy: ArrayLike,
    fmap: FootprintMap,
    cfg: CollisionConfig,
    start_xy: tuple[float, float] = (0.0, 0.0),
) -> CollisionResult:
    """Eq. (filtro-col) over all K trajectories, densified along the path (see the module notes).

    Args:
        trajs_xy: (K, T, 2) waypoints in the base frame [m] (a 3rd column, if any, is ignored),
            excluding the robot's current position, which is ``start_xy``.
        fmap: `footprint_max_map` of the current elevation map.
        cfg: theta_max, densification step, slope baseline and unknown-cell policy.
    Returns:
        `CollisionResult`. A NaN/Inf waypoint, or one farther than `MAX_PATH_LENGTH_M` along the
        path, collides.
    """
    w = _check_trajectories(trajs_xy)  # (K, T, 2)
    K, T, _ = w.shape
    step = float(cfg.densify_step_m)
    m = max(1, round(cfg.slope_baseline_m / step))  # slope baseline [samples]
    if K == 0:
        empty = np.zeros(0)
        return CollisionResult(empty.astype(bool), empty.astype(np.int64), empty, step, m * step, 0)

    # --- path geometry, (K, T+1) ------------------------------------------------------------------
    bad_wp = ~np.isfinite(w).all(axis=-1)  # (K, T)
    if bad_wp.any():
        w = np.where(bad_wp[:, :, None], 0.0, w)
    pts = np.concatenate([np.broadcast_to(np.asarray(start_xy, float), (K, 1, 2)), w], axis=1)  # (K, T+1, 2)
    cum = np.zeros((K, T + 1))
    with np.errstate(over="ignore", invalid="ignore"):  # absurd waypoints: inf lengths, which collide
        seg = np.diff(pts, axis=1)  # (K, T, 2)
        np.cumsum(np.hypot(seg[..., 0], seg[..., 1]), axis=1, out=cum[:, 1:])  # arc length at each point [m]
    bad_wp |= cum[:, 1:] > MAX_PATH_LENGTH_M
    length = np.minimum(cum[:, -1], MAX_PATH_LENGTH_M)  # (K,)

    # --- densify and test, Eq. (filtro-col) -----------------------------------------------------------
    s_first = np.empty(K)
    max_tan = np.empty(K)
    reason = np.empty(K, np.int8)
    span = fmap.span_max_m if fmap.span_max_m is not None else np.full_like(fmap.z_max_m, np.nan)
    hole = fmap.hole if cfg.unknown.mode == "holes" else None
    if hole is None:
        hole = np.zeros(fmap.z_max_m.shape, np.bool_)
    _filter_kernel(
        pts,
        cum,
        length,
        fmap.z_max_m,
        span,
        hole,
        float(fmap.origin_m[0]),
        float(fmap.origin_m[1]),
        float(fmap.resolution_m),
        step,
        m,
        float(np.tan(np.radians(cfg.theta_max_deg))),
        float(cfg.face_min_m),
        (
            float(fmap.sensor_xy_m[0]),
            float(fmap.sensor_xy_m[1]),
            float(fmap.blind_m) ** 2 if cfg.blind_ring_level else 0.0,
        ),
        _MODES[cfg.unknown.mode],
        float(cfg.unknown.range_m) ** 2,
        (float(cfg.unknown.near_m[0]) ** 2, float(cfg.unknown.near_m[1]) ** 2),
        s_first,
        max_tan,
        reason,
    )

    # --- outputs per trajectory ----------------------------------------------------------------------
    any_steep = np.isfinite(s_first)  # (K,)
    # The waypoint that ends the segment holding the first colliding sample.
    wp_steep = np.minimum((cum[:, 1:] < s_first[:, None] - 1e-9).sum(axis=1), T - 1)
    wp_steep = np.where(any_steep, wp_steep, T)
    wp_bad = np.where(bad_wp.any(axis=1), np.argmax(bad_wp, axis=1), T)
    first = np.minimum(wp_steep, wp_bad)
    hit = first < T
    n_samples = int(np.floor(length.max() / step + 1e-9)) + 1
    reason = np.where(wp_bad < wp_steep, np.int8(REASON_WAYPOINT), np.where(hit, reason, np.int8(0)))
    return CollisionResult(
        ~hit,
        np.where(hit, first, -1).astype(np.int64),
        np.arctan(max_tan),
        step,
        m * step,
        n_samples,
        reason.astype(np.int8),
        np.where(any_steep, s_first, np.nan),
    )


def infeasible_summary(res: CollisionResult, near_m: float = 5.0) -> dict[str, int]:
    """Colliding paths counted by reason, a slope split by where along the path it is met
    (within `near_m` or beyond): what to log when none of the K is feasible."""
    out = {name: 0 for name in REASON_NAMES[1:]}
    if res.reason is None or res.collision_s_m is None:
        return out
    for code in range(1, len(REASON_NAMES)):
        out[REASON_NAMES[code]] = int((res.reason == code).sum())
    slope = res.reason == REASON_SLOPE
    near = slope & (res.collision_s_m <= near_m)
    out[f"slope_within_{near_m:g}m"] = int(near.sum())
    out[f"slope_beyond_{near_m:g}m"] = int((slope & ~near).sum())
    return out


def collision_filter_map(
    trajs_xy: ArrayLike,
    emap: ElevationMap,
    footprint_m: float,
    cfg: CollisionConfig,
) -> CollisionResult:
    """`collision_filter` with the footprint max filter computed here (one map, one batch)."""
    return collision_filter(trajs_xy, footprint_max_map(emap, footprint_m), cfg)
