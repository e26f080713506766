"""The column march shared by the LiDAR and the camera: first solid hit of every ray, compiled.

All rays of one column (a LiDAR column, a camera slice) share one vertical plane, so the world is
sampled once per column along a 2-D ray at the horizontal ranges ``r`` (S,). Seen from the sensor
at height ``z0``, sample s has slope ``t_s = (surface_s - z0) / r_s``; a ray of slope ``m`` first
hits the solid surface at the first sample where the running maximum ``cm_s = max_{u <= s} t_u``
reaches ``m``. With the column's rays sorted by slope, one walk along the samples answers them all:
a pointer moves up the sorted slopes while ``cm_s >= m``. The walk stops early once no sample ahead
can reach the next slope (``m r_s > z_max - z0``, since ``t_s <= (z_max - z0) / r_s``), so a ray
pointing into the sky costs as far as the tallest thing in the world can be seen, not to max range.

People are discs (radius `PERSON_RADIUS_M`) of height `PERSON_HEIGHT_M` above the ground, raised
into the column profile where the column's plane crosses them. Each hit's range is refined by the
linear crossing of ``t(r) = m`` between samples s-1 and s; a hit whose sample rises more than 5 cm
above the one before is on a vertical face and takes that sample's class, otherwise the class of
the cell under the refined ground point. A face met from over a hole is the hole's far wall, and
reads as the hole (a camera looking into a ditch sees mostly its far wall, not its floor).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from semnav.jit import njit
from semnav.sim.classes import SimClass
from semnav.sim.world import PERSON_HEIGHT_M, PERSON_RADIUS_M, World

#: A hit whose sample rises more than this above the sample before is on a vertical face [m].
VERTICAL_STEP_M = 0.05
_PERSON = int(SimClass.PERSON)
_HOLE = int(SimClass.HOLE)


@njit
def _march_kernel(
    surface,  # (H * W,) float32 top of the solid column
    ground,  # (H * W,) float32 terrain height
    cls_grid,  # (H * W,) uint8
    h,
    w,
    inv_res,
    clip,
    ox,
    oy,
    z0,
    z_top,  # highest point of the world (people included) above z0 [m], at least 0
    cw,  # (C,) column directions in the world
    sw,
    r,  # (S,) horizontal ranges [m], ascending
    inv_r,  # (S,)
    people,  # (P, 2) person centres in the world [m]
    q_bounds,  # (C + 1,) column c owns queries q_bounds[c] : q_bounds[c + 1]
    q_slope,  # (Q,) ray slopes, ascending within each column
    q_out,  # (Q,) output index of each query
    out_r,  # (N,) float64, refined horizontal range; left as it is for a miss
    out_cls,  # (N,) uint8; left as it is for a miss
    out_vert,  # (N,) bool
):
    n_c = cw.shape[0]
    n_s = r.shape[0]
    n_p = people.shape[0]
    rad2 = PERSON_RADIUS_M * PERSON_RADIUS_M
    lo_p = np.empty(n_p)
    hi_p = np.empty(n_p)
    n_hits = 0
    for c in range(n_c):
        k = q_bounds[c]
        k_end = q_bounds[c + 1]
        if k >= k_end:
            continue
        dxi = sw[c] * inv_res
        dxj = cw[c] * inv_res
        oi = oy * inv_res
        oj = ox * inv_res
        # The range interval of each person this column's plane crosses (ahead of the sensor).
        m = 0
        for p in range(n_p):
            dx = people[p, 0] - ox
            dy = people[p, 1] - oy
            along = cw[c] * dx + sw[c] * dy
            perp = cw[c] * dy - sw[c] * dx
            if perp * perp < rad2 and along > 0.0:
                half = math.sqrt(rad2 - perp * perp)
                lo_p[m] = along - half
                hi_p[m] = along + half
                m += 1
        cm = -np.inf
        z_prev = 0.0
        f_prev = 0
        for s in range(n_s):
            ii = int(dxi * r[s] + oi)
            jj = int(dxj * r[s] + oj)
            if clip:
                ii = min(max(ii, 0), h - 1)
                jj = min(max(jj, 0), w - 1)
            f = ii * w + jj
            z = np.float64(surface[f])
            person = False
            for p in range(m):
                if lo_p[p] <= r[s] <= hi_p[p]:
                    person = True
                    zp = np.float64(ground[f]) + PERSON_HEIGHT_M
                    if zp > z:
                        z = zp
            t = (z - z0) * inv_r[s]
            cm_prev = cm
            if t > cm or s == 0:
                cm = t
            while k < k_end and cm >= q_slope[k]:
                # Linear crossing of t(r) = slope between samples s-1 and s.
                if s > 0:
                    frac = (q_slope[k] - cm_prev) / max(t - cm_prev, 1e-9)
                    frac = min(max(frac, 0.0), 1.0)
                    if not math.isfinite(frac):
                        frac = 1.0
                    r_h = r[s - 1] + frac * (r[s] - r[s - 1])
                    vert = (z - z_prev) > VERTICAL_STEP_M
                else:
                    r_h = r[0]
                    vert = False
                if vert:
                    cell = f_prev if cls_grid[f_prev] == _HOLE else f  # a hole's far wall: the hole
                else:
                    gi = int((oy + sw[c] * r_h) * inv_res)
                    gj = int((ox + cw[c] * r_h) * inv_res)
                    if clip:
                        gi = min(max(gi, 0), h - 1)
                        gj = min(max(gj, 0), w - 1)
                    cell = gi * w + gj
                o = q_out[k]
                out_r[o] = r_h
                out_vert[o] = vert
                out_cls[o] = _PERSON if person else cls_grid[cell]
                n_hits += 1
                k += 1
            # No sample ahead can reach the next slope: t <= z_top / r and r only grows.
            if k >= k_end or q_slope[k] * r[s] > z_top:
                break
            z_prev = z
            f_prev = f
    return n_hits


class ColumnMarch:
    """First solid hit of fixed rays grouped in columns; one instance per sensor.

    `column_of` (Q,) and `slope` (Q,) describe the rays; results come back in the rays' own order.
    """

    def __init__(self, column_of: NDArray[np.integer], slope: NDArray[np.floating], n_columns: int) -> None:
        column_of = np.asarray(column_of).ravel()
        slope = np.asarray(slope, dtype=np.float64).ravel()
        order = np.lexsort((slope, column_of))  # sorted position -> ray
        self.n_rays = int(slope.size)
        self._q_out = order.astype(np.int64)
        self._q_slope = np.ascontiguousarray(slope[order])
        self._q_bounds = np.searchsorted(column_of[order], np.arange(n_columns + 1)).astype(np.int64)
        self._z_world: tuple[object, float] | None = None

    def _z_max(self, world: World) -> float:
        """Highest solid point of `world` [m], people included (cached per surface array)."""
        if self._z_world is None or self._z_world[0] is not world.surface_m:
            z = max(float(world.surface_m.max()), float(world.ground_m.max()) + PERSON_HEIGHT_M)
            self._z_world = (world.surface_m, z)
        return self._z_world[1]

    def cast(
        self,
        world: World,
        ox: float,
        oy: float,
        z0: float,
        cw: NDArray[np.float64],
        sw: NDArray[np.float64],
        r: NDArray[np.float64],
        people_xy: NDArray[np.floating],
        miss_cls: int,
    ) -> tuple[NDArray[np.float64], NDArray[np.uint8], NDArray[np.bool_]]:
        """(range [m], class, vertical) of every ray's first solid hit; range inf = miss; a hit on a
        person has class PERSON.

        The sensor is at world (ox, oy, z0); column c points along (cw[c], sw[c]).
        """
        res = world.resolution_m
        h, w = world.shape
        r_max = float(r[-1]) + res
        inside = ox - r_max >= 0.0 and oy - r_max >= 0.0 and ox + r_max < w * res and oy + r_max < h * res
        n = self.n_rays
        out_r = np.full(n, np.inf)
        out_cls = np.full(n, miss_cls, dtype=np.uint8)
        out_vert = np.zeros(n, dtype=bool)
        _march_kernel(
            world.surface_m.reshape(-1),
            world.ground_m.reshape(-1),
            world.cls.reshape(-1),
            h,
            w,
            1.0 / res,
            not inside,
            float(ox),
            float(oy),
            float(z0),
            max(self._z_max(world) - float(z0), 0.0),
            np.ascontiguousarray(cw, dtype=np.float64),
            np.ascontiguousarray(sw, dtype=np.float64),
            np.ascontiguousarray(r, dtype=np.float64),
            1.0 / np.ascontiguousarray(r, dtype=np.float64),
            np.ascontiguousarray(people_xy, dtype=np.float64).reshape(-1, 2),
            self._q_bounds,
            self._q_slope,
            self._q_out,
            out_r,
            out_cls,
            out_vert,
        )
        return out_r, out_cls, out_vert
