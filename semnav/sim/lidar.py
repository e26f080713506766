"""OS1-64-like spinning LiDAR, ray-cast against the 2.5-D world, vectorised with numpy.

The trick that makes a 64 x 1024 scan cheap: all beams of one column share one vertical plane, so
the world is sampled once per column along a 2-D ray (``S`` range samples), and a beam of slope
``m = tan(elevation)`` first hits the solid surface at the first sample where the running maximum
of ``(surface - z_sensor) / r`` reaches ``m`` -- a `searchsorted` on a monotone array. Canopies
(the floating layer) are tested only at the samples that have one. People are discs added to the
column profiles. Cost: O(columns x samples) gathers + O(rays log samples).

Approximations, documented: the mount may be tilted (any rigid ``T_base_lidar``), but each column's
beams are cast in the vertical plane of the column's base-frame azimuth, each with its own slope
(exact for a level mount, sub-degree azimuth error for small tilts); a scan is instantaneous (no
motion distortion); range resolution is the march step (0.1 m, 0.2 m past 20 m), refined by linear
interpolation of the crossing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from semnav.config.schema import LidarConfig, SimConfig
from semnav.sim.classes import ClassTable, SimClass
from semnav.sim.world import PERSON_HEIGHT_M, PERSON_RADIUS_M, World

F32 = NDArray[np.float32]


@dataclass(frozen=True)
class LidarScan:
    """One scan. Points are in the robot base frame (x forward, y left, z up from the ground)."""

    points: F32  # (N, 4) x, y, z [m], intensity [0, 1]
    classes: NDArray[np.uint8]  # (N,) ground-truth class of each return
    ring: NDArray[np.uint16]  # (N,) beam index, 0 = top beam
    column: NDArray[np.uint16]  # (N,) column index, 0 = azimuth 0 (forward), counter-clockwise
    range_m: F32  # (N,) sensor-to-point distance [m]

    def __len__(self) -> int:
        return int(self.points.shape[0])


def range_samples(min_range_m: float, max_range_m: float, step_m: float) -> NDArray[np.float64]:
    """Horizontal range samples [m]: `step_m` up to 20 m, twice that beyond."""
    near = np.arange(min_range_m, min(max_range_m, 20.0), step_m)
    far = np.arange(
        max(20.0, near[-1] + step_m if near.size else min_range_m), max_range_m + 1e-9, 2 * step_m
    )
    return np.concatenate([near, far])


class LidarSim:
    """Ray-casts scans of a `World` from a robot pose; one instance per sensor configuration."""

    def __init__(self, lidar: LidarConfig, sim: SimConfig, max_range_m: float | None = None) -> None:
        self.cfg = lidar
        self.table = ClassTable(sim)
        T = np.asarray(lidar.T_base_lidar, dtype=np.float64)
        self.origin_base = T[:3, 3].copy()  # (3,) sensor position in the base frame [m]
        half = np.deg2rad(lidar.vertical_fov_deg) / 2
        elev = np.linspace(half, -half, lidar.beams)  # (B,) ring 0 at the top, like Ouster
        az = 2 * np.pi * np.arange(lidar.columns) / lidar.columns  # (C,)
        d_l = np.stack(
            [
                np.cos(elev)[None, :] * np.cos(az)[:, None],
                np.cos(elev)[None, :] * np.sin(az)[:, None],
                np.broadcast_to(np.sin(elev)[None, :], (az.size, elev.size)),
            ],
            axis=-1,
        )  # (C, B, 3) in the LiDAR frame
        d_b = d_l @ T[:3, :3].T  # (C, B, 3) in the base frame
        horiz = np.hypot(d_b[..., 0], d_b[..., 1])
        # (C,) column azimuth in the base frame [rad]: mean horizontal direction of its beams.
        self.col_az = np.arctan2(d_b[..., 1].sum(axis=1), d_b[..., 0].sum(axis=1))
        self.slope = d_b[..., 2] / np.maximum(horiz, 1e-9)  # (C, B) tan(elevation) in the base frame
        self.max_range_m = float(
            lidar.max_range_m if max_range_m is None else min(max_range_m, lidar.max_range_m)
        )
        self.r = range_samples(max(lidar.min_range_m, 0.05), self.max_range_m, sim.lidar_step_m)  # (S,)
        self._search = RowSearch(
            np.broadcast_to(np.arange(lidar.columns)[:, None], self.slope.shape), self.slope, lidar.columns
        )
        self._sec = np.sqrt(1.0 + self.slope**2)  # (C, B) 3-D range / horizontal range
        self._inv_r = 1.0 / self.r  # (S,)
        self._cos_az = np.cos(self.col_az)
        self._sin_az = np.sin(self.col_az)

    @property
    def n_rays(self) -> int:
        return int(self.slope.size)

    def scan(
        self,
        world: World,
        pose_xy_yaw: tuple[float, float, float],
        t_s: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> LidarScan:
        """Cast every ray from the robot at world pose (x [m], y [m], yaw [rad]) at time `t_s`."""
        x, y, yaw = (float(v) for v in pose_xy_yaw)
        c, s = np.cos(yaw), np.sin(yaw)
        ox = x + c * self.origin_base[0] - s * self.origin_base[1]
        oy = y + s * self.origin_base[0] + c * self.origin_base[1]
        ground0 = float(world.ground_at(np.array([x, y])))
        z0 = ground0 + self.origin_base[2]  # sensor height in the world [m]
        cw = c * self._cos_az - s * self._sin_az  # (C,) column directions in the world
        sw = s * self._cos_az + c * self._sin_az
        r = self.r  # (S,)
        res = world.resolution_m
        h, w = world.shape
        # Every sample (and so every hit) lies inside the world when the scan disc does: no clipping.
        inside = _disc_inside(world, ox, oy, float(r[-1]))
        inv = 1.0 / res
        ii = grid_cells(oy * inv, sw * inv, r)  # (C, S) row of each sample
        jj = grid_cells(ox * inv, cw * inv, r)
        if not inside:
            np.clip(ii, 0, h - 1, out=ii)
            np.clip(jj, 0, w - 1, out=jj)
        flat = ii * np.int32(w) + jj  # (C, S)
        surf = world.surface_m.ravel()[flat]  # (C, S)
        person = add_people_to_profiles(world, t_s, ox, oy, cw, sw, self.r, surf, flat, self.max_range_m)
        t = np.multiply(surf - z0, self._inv_r)  # (C, S) slope of each sample seen from the sensor
        cm = np.maximum.accumulate(t, axis=1)
        idx = self._search.first(cm)  # (C, B), S = no solid hit
        n_s = r.size
        n_c, n_b = idx.shape
        # Per-ray work only on the rays that hit something solid (H of them, column-major order).
        rays = np.flatnonzero(idx < n_s)  # (H,) ray index = col * B + beam
        col_h = rays // n_b
        i_h = idx.ravel()[rays]
        # Refine the range: linear crossing of t(r) = slope between samples i-1 and i.
        prev = np.maximum(i_h - 1, 0)
        f1 = col_h * n_s + i_h  # (H,) flat (column, sample) index of the hit sample
        f0 = f1 - (i_h > 0)
        t1 = t.ravel()[f1]
        t0 = np.where(i_h > 0, cm.ravel()[f0], t1 - 1.0)
        frac = np.clip((self.slope.ravel()[rays] - t0) / np.maximum(t1 - t0, 1e-9), 0.0, 1.0)
        frac = np.where(np.isfinite(frac), frac, 1.0)
        r_prev = r[prev]
        r_h = r_prev + frac * (r[i_h] - r_prev)  # i == 0: r[0] (prev == i)
        surf_f = surf.ravel()
        vert_h = (surf_f[f1] - surf_f[f0]) > 0.05  # hit a vertical face
        cell = _hit_cells(world, ox, oy, cw[col_h], sw[col_h], r_h, flat.ravel()[f1], vert_h, clip=not inside)
        cls_h = np.where(person.ravel()[f1], np.uint8(SimClass.PERSON), world.cls.ravel()[cell])
        # Back to (C, B) arrays for the canopy pass; misses are at infinite range.
        r_hit = np.full(n_c * n_b, np.inf)
        r_hit[rays] = r_h
        hit = np.zeros(n_c * n_b, dtype=bool)
        hit[rays] = True
        cls = np.zeros(n_c * n_b, dtype=np.uint8)
        cls[rays] = cls_h
        vertical = np.zeros(n_c * n_b, dtype=bool)
        vertical[rays] = vert_h
        r_hit, hit, cls, vertical = (a.reshape(n_c, n_b) for a in (r_hit, hit, cls, vertical))
        r_hit, hit, cls, vertical = self._canopy(world, ox, oy, yaw, z0, r_hit, hit, cls, vertical)
        return self._points(r_hit, hit, cls, vertical, z0 - ground0, rng)

    # ----------------------------------------------------------------------------------------------
    def _canopy(
        self,
        world: World,
        ox: float,
        oy: float,
        yaw: float,
        z0: float,
        r_hit: NDArray[np.float64],
        hit: NDArray[np.bool_],
        cls: NDArray[np.uint8],
        vertical: NDArray[np.bool_],
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], NDArray[np.uint8], NDArray[np.bool_]]:
        """Nearest canopy hit of each ray, where it comes before the solid hit.

        Canopies are the trees' spheroids, intersected exactly: for every (tree, column) pair whose
        vertical plane cuts the canopy, all beams solve one quadratic in the horizontal range r:
        ((r - a_long)^2 + d_perp^2) / R^2 + (z0 + m r - z_c)^2 / h^2 = 1.
        """
        pairs = canopy_pairs(world.trees, ox, oy, yaw, self.col_az, self.max_range_m)
        if pairs is None:
            return r_hit, hit, cls, vertical
        col, along, perp2, rad, zc, hh = pairs  # (P,) each, sorted by column
        # Only the beams inside each canopy's slope box can enter it: a point of the canopy in the
        # column plane lies at a horizontal range in [near, far] and a height in [bottom, top].
        r0 = float(self.r[0])
        near = np.maximum(along - rad, r0)
        far = np.maximum(along + rad, near)
        zb, zt = zc - hh - z0, zc + hh - z0
        lo = np.where(zb > 0, zb / far, zb / near) - 1e-9
        hi = np.where(zt > 0, zt / near, zt / far) + 1e-9
        m = self.slope[col]  # (P, B)
        pi, bi = np.nonzero((m >= lo[:, None]) & (m <= hi[:, None]))  # (K,) candidate (pair, beam)
        if pi.size == 0:
            return r_hit, hit, cls, vertical
        r1 = spheroid_entry(along[pi], perp2[pi], rad[pi], zc[pi], hh[pi], z0, m[pi, bi][:, None])[:, 0]
        n_b = self.slope.shape[1]
        r_min = np.full(r_hit.size, np.inf)
        np.minimum.at(r_min, col[pi] * n_b + bi, r1)  # nearest canopy entry of each ray
        take = (r_min < np.where(hit, r_hit, np.inf).ravel()) & (r_min >= r0)
        if not take.any():
            return r_hit, hit, cls, vertical
        t = np.flatnonzero(take)
        r_hit, hit, cls, vertical = r_hit.copy(), hit.copy(), cls.copy(), vertical.copy()
        r_hit.ravel()[t] = r_min[t]
        hit.ravel()[t] = True
        cls.ravel()[t] = SimClass.CANOPY
        vertical.ravel()[t] = False
        return r_hit, hit, cls, vertical

    def _points(
        self,
        r_h: NDArray[np.float64],
        hit: NDArray[np.bool_],
        cls: NDArray[np.uint8],
        vertical: NDArray[np.bool_],
        z_sensor_base: float,
        rng: np.random.Generator | None,
    ) -> LidarScan:
        cfg = self.cfg
        sec_all = self._sec
        r3 = r_h * sec_all
        keep = hit & (r3 >= cfg.min_range_m) & (r3 <= self.max_range_m)
        flat = np.flatnonzero(keep)  # (N,) ray index = col * B + beam
        if rng is not None and cfg.dropout > 0:
            flat = flat[rng.random(flat.size) >= cfg.dropout]
        col, beam = np.divmod(flat, self.slope.shape[1])
        sec = sec_all.ravel()[flat]
        rng3 = r3.ravel()[flat]  # (N,) 3-D range
        if rng is not None and cfg.range_noise_m > 0:
            rng3 = rng3 + rng.normal(0.0, cfg.range_noise_m, rng3.shape)
        rh = rng3 / sec
        mm = self.slope.ravel()[flat]
        x = self.origin_base[0] + rh * self._cos_az[col]
        y = self.origin_base[1] + rh * self._sin_az[col]
        z = z_sensor_base + rh * mm
        c = cls.ravel()[flat]
        # Intensity: reflectivity x incidence x a gentle range fall-off.
        cos_inc = np.where(vertical.ravel()[flat], 1.0, np.abs(mm)) / sec
        inten = self.table.reflectivity[c] * (0.35 + 0.65 * cos_inc) * (1.0 - 0.4 * rh / self.max_range_m)
        if rng is not None:
            inten = inten + rng.normal(0.0, 0.02, inten.shape)
        pts = np.empty((flat.size, 4), dtype=np.float32)
        pts[:, 0], pts[:, 1], pts[:, 2] = x, y, z
        pts[:, 3] = np.clip(inten, 0.0, 1.0)
        return LidarScan(
            points=pts,
            classes=c.astype(np.uint8),
            ring=beam.astype(np.uint16),
            column=col.astype(np.uint16),
            range_m=rng3.astype(np.float32),
        )


def add_people_to_profiles(
    world: World,
    t_s: float,
    ox: float,
    oy: float,
    cw: NDArray[np.float64],
    sw: NDArray[np.float64],
    r: NDArray[np.float64],
    surf: NDArray[np.float32],
    flat: NDArray[np.int32],
    max_range_m: float,
) -> NDArray[np.bool_]:
    """Raise the (C, S) column profiles inside every person's disc in place; returns the person mask."""
    mask = np.zeros(surf.shape, dtype=bool)
    if len(world.people) == 0:
        return mask
    pos, _ = world.people_at(t_s)
    for px, py in pos:
        dx, dy = float(px) - ox, float(py) - oy
        if dx * dx + dy * dy > (max_range_m + PERSON_RADIUS_M) ** 2:
            continue
        along = cw * dx + sw * dy  # (C,)
        perp2 = (cw * dy - sw * dx) ** 2
        cols = np.flatnonzero((perp2 < PERSON_RADIUS_M**2) & (along > 0))
        if cols.size == 0:
            continue
        half = np.sqrt(PERSON_RADIUS_M**2 - perp2[cols])
        inside = (r[None, :] >= (along[cols] - half)[:, None]) & (r[None, :] <= (along[cols] + half)[:, None])
        g = world.ground_m.ravel()[flat[cols]]
        sub = surf[cols]
        surf[cols] = np.where(inside, np.maximum(sub, g + PERSON_HEIGHT_M), sub)
        mask[cols] |= inside
    return mask


def _hit_cells(
    world: World,
    ox: float,
    oy: float,
    cw: NDArray[np.floating],
    sw: NDArray[np.floating],
    r_hit: NDArray[np.floating],
    sample_cell: NDArray[np.integer],
    vertical: NDArray[np.bool_],
    clip: bool = True,
) -> NDArray[np.integer]:
    """Flat cell of each hit: the refined ground point, or the face's own sample for a vertical hit.

    `clip=False` only when every hit is known to lie inside the world (see `_disc_inside`).
    """
    res = world.resolution_m
    h, w = world.shape
    i = ((oy + sw * r_hit) * (1.0 / res)).astype(np.int32)
    j = ((ox + cw * r_hit) * (1.0 / res)).astype(np.int32)
    if clip:
        np.clip(i, 0, h - 1, out=i)
        np.clip(j, 0, w - 1, out=j)
    return np.where(vertical, sample_cell, i * np.int32(w) + j)


def grid_cells(o: float, d: NDArray[np.float64], r: NDArray[np.float64]) -> NDArray[np.int32]:
    """(C, S) int32 ``o + d[c] * r[s]`` truncated: a grid coordinate of every column sample."""
    p = np.multiply.outer(d, r)
    p += o
    return p.astype(np.int32)


def _disc_inside(world: World, ox: float, oy: float, radius_m: float) -> bool:
    """Whether the disc of `radius_m` around (ox, oy) lies inside the world, one cell of margin."""
    res = world.resolution_m
    sx, sy = world.size_m
    m = radius_m + res
    return ox - m >= 0.0 and oy - m >= 0.0 and ox + m < sx and oy + m < sy


class RowSearch:
    """First sample where a monotone profile row reaches each ray's slope, for fixed rays.

    Ray k belongs to row ``rows[k]`` and has slope ``slope[k]``. The rows are laid end to end in
    one monotone array, each shifted past the end of the one before (``off[c]``, from the rows'
    first and last values), and the queries shifted alike, so `first(cm)` is one `searchsorted`.
    """

    def __init__(self, rows: NDArray[np.intp], slope: NDArray[np.float64], n_rows: int) -> None:
        self.rows = np.ascontiguousarray(rows)
        self.slope = np.ascontiguousarray(slope, dtype=np.float64)
        self.n_rows = n_rows
        self.shape = slope.shape
        self._slope_min = float(self.slope.min())
        self._slope_max = float(self.slope.max())
        # Queries in ascending (row, slope) order: numpy's search then narrows from the last answer.
        flat_rows, flat_slope = self.rows.ravel(), self.slope.ravel()
        self._perm = np.lexsort((flat_slope, flat_rows))  # sorted position -> ray
        self._q_rows = flat_rows[self._perm]
        self._q_slope = flat_slope[self._perm]
        self._n_s = -1
        self._row_start = np.zeros(self._q_rows.shape, dtype=np.intp)

    def first(self, cm: NDArray[np.floating]) -> NDArray[np.intp]:
        """(shape) first sample index with cm[row] >= slope; S (= cm.shape[1]) if none."""
        n_s = cm.shape[1]
        # Row c spans [cm[c, 0], cm[c, -1]]; shift it by off[c] so it starts 1 above where row c-1
        # ends (and above every slope of row c-1). Shifts change no answer: a ray of row c can
        # only land inside row c's keys, or at the end of the row (no hit).
        lo = np.minimum(cm[:, 0], self._slope_min)
        hi = np.maximum(cm[:, -1], self._slope_max)
        gap = np.empty(self.n_rows)
        gap[0] = -lo[0]
        gap[1:] = hi[:-1] - lo[1:] + 1.0
        off = np.cumsum(gap)  # (R,)
        keys = cm + off[:, None]
        pos = np.searchsorted(keys.ravel(), self._q_slope + off[self._q_rows], side="left")
        if self._n_s != n_s:
            self._n_s, self._row_start = n_s, self._q_rows * n_s
        pos -= self._row_start
        np.minimum(pos, n_s, out=pos)
        out = np.empty(pos.size, dtype=np.intp)
        out[self._perm] = pos
        return out.reshape(self.shape)


def canopy_pairs(
    trees: F32,
    ox: float,
    oy: float,
    yaw: float,
    col_az: NDArray[np.float64],
    max_range_m: float,
    wrap: bool = True,
) -> tuple[NDArray[np.intp], ...] | None:
    """(column, along, perp^2, R, z_c, h) for every column plane that cuts a canopy, by column.

    `col_az` (C,) are the column azimuths in the sensor's yaw frame, uniformly spaced from
    `col_az[0]` (one column of margin covers a tilted mount's small deviations). `wrap`: the
    columns cover the full turn (LiDAR); otherwise they span a field of view (camera slices).
    """
    if trees.shape[0] == 0:
        return None
    dx = trees[:, 0].astype(np.float64) - ox
    dy = trees[:, 1].astype(np.float64) - oy
    rad = trees[:, 3].astype(np.float64)
    d = np.hypot(dx, dy)
    near = d - rad < max_range_m
    if not near.any():
        return None
    dx, dy, rad, d = dx[near], dy[near], rad[near], d[near]
    zc = trees[near, 4].astype(np.float64)
    hh = trees[near, 5].astype(np.float64)
    n_c = col_az.size
    step = 2 * np.pi / n_c if wrap else float(col_az[-1] - col_az[0]) / max(n_c - 1, 1)
    rel = np.arctan2(dy, dx) - yaw - col_az[0]
    half = np.where(d > rad, np.arcsin(np.clip(rad / np.maximum(d, 1e-9), 0, 1)), np.pi)
    k0 = np.floor((rel - half) / step).astype(np.int64) - 1
    k1 = np.ceil((rel + half) / step).astype(np.int64) + 1
    if wrap:
        k1 = np.minimum(k1, k0 + n_c - 1)
    else:
        rel = (rel + np.pi) % (2 * np.pi) - np.pi
        k0 = np.floor((rel - half) / step).astype(np.int64) - 1
        k1 = np.ceil((rel + half) / step).astype(np.int64) + 1
        k0, k1 = np.maximum(k0, 0), np.minimum(k1, n_c - 1)
    counts = np.maximum(k1 - k0 + 1, 0)
    tree_of = np.repeat(np.arange(d.size), counts)
    offs = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    col = (k0[tree_of] + offs) % n_c
    az = col_az[col] + yaw
    cw, sw = np.cos(az), np.sin(az)
    along = cw * dx[tree_of] + sw * dy[tree_of]
    perp2 = (cw * dy[tree_of] - sw * dx[tree_of]) ** 2
    r2 = rad[tree_of] ** 2
    ok = (perp2 < r2) & (along > -rad[tree_of])
    if not ok.any():
        return None
    order = np.argsort(col[ok], kind="stable")
    sel = np.flatnonzero(ok)[order]
    t = tree_of[sel]
    return col[sel], along[sel], perp2[sel], rad[t], zc[t], hh[t]


def spheroid_entry(
    along: NDArray[np.float64],
    perp2: NDArray[np.float64],
    rad: NDArray[np.float64],
    zc: NDArray[np.float64],
    hh: NDArray[np.float64],
    z0: float,
    m: NDArray[np.float64],
) -> NDArray[np.float64]:
    """(P, B) horizontal range where rays of slope m (P, B) enter each pair's spheroid; inf = miss."""
    ia = 1.0 / rad[:, None] ** 2
    ih = 1.0 / hh[:, None] ** 2
    dz = z0 - zc[:, None]
    A = ia + m * m * ih
    B = -2.0 * along[:, None] * ia + 2.0 * m * dz * ih
    C = (along[:, None] ** 2 + perp2[:, None]) * ia + dz * dz * ih - 1.0
    disc = B * B - 4.0 * A * C
    sq = np.sqrt(np.maximum(disc, 0.0))
    r1 = (-B - sq) / (2.0 * A)
    return np.where((disc >= 0) & (r1 > 0), r1, np.inf)
