"""First-person RGB and ground-truth class images, ray-cast with the project's one camera model.

Every pixel ray comes from `semnav.camera.CameraModel.pixel_rays` (distortion removed), so a world
point drawn here lands where `CameraModel.project` puts it. Rendering reuses the LiDAR's column
trick: the horizontal field of view is cut into azimuth *slices* (about one per image column); the
world is sampled once per slice along a 2-D ray, and each pixel finds its first solid hit with one
`searchsorted` on the running maximum of the slice's elevation profile. Canopies are intersected
exactly (spheroids), only for the pixels inside each canopy's angular box. Appearance: per-class
colour, procedural texture (tiles, bricks, windows, grass blades, leaves, noise), a low-frequency
colour variation, a sun term on vertical faces, distance fog, and a sky gradient.

Approximation: a pixel samples the world along its slice's azimuth (error < half a slice, about
0.07 degrees at 640 px across 90 degrees).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from semnav.camera import CameraModel
from semnav.config.schema import SimConfig
from semnav.sim.classes import ClassTable, SimClass
from semnav.sim.lidar import RowSearch, _hit_cells, add_people_to_profiles, canopy_pairs, range_samples
from semnav.sim.world import World

F32 = NDArray[np.float32]

_TEX = 256  # side of the tiled noise textures
_SUN_AZ = math.radians(135.0)


@dataclass(frozen=True)
class CameraFrame:
    rgb: NDArray[np.uint8]  # (H, W, 3)
    classes: NDArray[np.uint8]  # (H, W) ground-truth class id (sky = 0)
    depth_m: F32  # (H, W) distance along the ray [m], inf for sky


def _tiled_noise(rng: np.random.Generator, sigma: float) -> F32:
    z = ndimage.gaussian_filter(rng.normal(size=(_TEX, _TEX)), sigma, mode="wrap")
    return ((z - z.mean()) / (z.std() + 1e-9)).astype(np.float32)


class CameraRenderer:
    """Renders `CameraFrame`s of a `World` for one camera; per-pixel ray tables are built once."""

    def __init__(self, camera: CameraModel, sim: SimConfig, n_slices: int | None = None) -> None:
        self.camera = camera
        self.table = ClassTable(sim)
        self.max_range_m = float(sim.camera_max_range_m)
        self.fog_m = float(sim.fog_range_m)
        h, w = camera.image_shape
        rays = camera.pixel_rays().reshape(-1, 3)  # (N, 3) robot frame
        self.centre = camera.center_robot  # (3,)
        horiz = np.hypot(rays[:, 0], rays[:, 1])
        self.slope = rays[:, 2] / np.maximum(horiz, 1e-9)  # (N,) tan(elevation)
        self.sec = np.sqrt(1.0 + self.slope**2)  # 3-D range / horizontal range
        az = np.arctan2(rays[:, 1], rays[:, 0])
        self.az_mid = float(np.arctan2(np.sin(az).mean(), np.cos(az).mean()))
        rel = (az - self.az_mid + np.pi) % (2 * np.pi) - np.pi
        n_sl = n_slices or w
        lo, hi = float(rel.min()), float(rel.max())
        self.slice_rel = np.linspace(lo, hi, n_sl)  # (K,) azimuths relative to az_mid
        step = (hi - lo) / max(n_sl - 1, 1)
        pix_slice = np.clip(np.rint((rel - lo) / max(step, 1e-12)), 0, n_sl - 1).astype(np.intp)
        # Every per-pixel array is kept in (slice, slope) order: queries sorted like the keys make
        # the searches and gathers cache-friendly; `order` scatters the result back to the image.
        self.order = np.lexsort((self.slope, pix_slice))  # (N,) sorted position -> pixel
        self.slope = self.slope[self.order]
        self.sec = self.sec[self.order]
        self.pix_slice = pix_slice[self.order]
        self.pix_az = az[self.order]
        self.r = range_samples(0.1, self.max_range_m, sim.lidar_step_m)  # (S,)
        self.row_base = self.pix_slice * self.r.size  # (N,) flat offset of each pixel's slice row
        self.inv_order = np.argsort(self.order)  # (N,) pixel -> sorted position
        self._search = RowSearch(self.pix_slice, self.slope, n_sl)
        self.r32 = self.r.astype(np.float32)
        self.inv_r = (1.0 / self.r).astype(np.float32)
        self.dr32 = np.diff(self.r, append=self.r[-1]).astype(np.float32)
        rng = np.random.default_rng(12345)
        self.tex_fine = _tiled_noise(rng, 1.0)
        self.tex_mid = _tiled_noise(rng, 4.0)
        self.tex_coarse = _tiled_noise(rng, 24.0)
        tb = self.table
        tex = np.array([_TEXTURES.index(t) for t in tb.texture])
        jit = tb.color_jitter
        # Per-class weights of the fine / mid / coarse noise in the brightness.
        self.w_fine = (
            jit * (tex == _TEXTURES.index("noise"))
            + 0.22 * (tex == _TEXTURES.index("blades"))
            + 0.3 * (tex == _TEXTURES.index("leaves"))
            + 0.2 * (tex == _TEXTURES.index("bark"))
        ).astype(np.float32)
        self.w_mid = (0.5 * jit + 0.15 * (tex == _TEXTURES.index("leaves"))).astype(np.float32)
        self.w_coarse = (0.6 * jit).astype(np.float32)
        self.tex_id = tex
        self.inv_scale = (1.0 / tb.texture_scale_m).astype(np.float32)
        self.cos_az = np.cos(self.pix_az).astype(np.float32)
        self.sin_az = np.sin(self.pix_az).astype(np.float32)
        self.slope32 = self.slope.astype(np.float32)
        self.sec32 = self.sec.astype(np.float32)
        self.rgb_lut = tb.rgb.astype(np.float32)
        el = np.arctan(self.slope)
        self.horizon = np.array([0.80, 0.86, 0.92], dtype=np.float32)
        k = np.clip(el / 0.6, 0.0, 1.0)[:, None]
        sky = self.horizon * (1 - k) + tb.rgb[SimClass.SKY] * 0.85 * k  # (N, 3)
        self.sky_u8 = (np.clip(sky, 0, 1) * 255).astype(np.uint8)
        self.shape = (h, w)

    # ----------------------------------------------------------------------------------------------
    def render(self, world: World, pose_xy_yaw: tuple[float, float, float], t_s: float = 0.0) -> CameraFrame:
        x, y, yaw = (float(v) for v in pose_xy_yaw)
        c, s = math.cos(yaw), math.sin(yaw)
        ox = x + c * self.centre[0] - s * self.centre[1]
        oy = y + s * self.centre[0] + c * self.centre[1]
        z0 = float(world.ground_at(np.array([x, y]))) + float(self.centre[2])
        sl_az = yaw + self.az_mid + self.slice_rel  # (K,) world azimuth of each slice
        cw, sw = np.cos(sl_az), np.sin(sl_az)
        r = self.r
        res = world.resolution_m
        hh, ww = world.shape
        ii = np.clip(((oy + sw[:, None] * r[None, :]) * (1.0 / res)).astype(np.int32), 0, hh - 1)
        jj = np.clip(((ox + cw[:, None] * r[None, :]) * (1.0 / res)).astype(np.int32), 0, ww - 1)
        flat = ii * ww + jj  # (K, S)
        surf = world.surface_m.ravel()[flat]
        person = add_people_to_profiles(world, t_s, ox, oy, cw, sw, r, surf, flat, self.max_range_m)
        t = (surf - np.float32(z0)) * self.inv_r[None, :]  # (K, S) float32
        cm = np.maximum.accumulate(t, axis=1)
        idx = self._search.first(cm)  # (N,)
        n_s = r.size
        hit = idx < n_s
        safe = np.minimum(idx, n_s - 1)
        prev = np.maximum(idx - 1, 0)
        f1 = self.row_base + safe  # flat (slice, sample) index of the hit sample
        f0 = self.row_base + prev
        t1 = t.ravel()[f1]
        t0 = cm.ravel()[f0]
        frac = np.clip((self.slope32 - t0) / np.maximum(t1 - t0, np.float32(1e-6)), 0.0, 1.0)
        frac[idx == 0] = 1.0
        r_hit = self.r32[prev] + frac * self.dr32[prev]  # (N,) float32
        surf_f = surf.ravel()
        vertical = (surf_f[f1] - surf_f[f0]) > 0.05
        ps = self.pix_slice
        cls = world.cls.ravel()[_hit_cells(world, ox, oy, cw[ps], sw[ps], r_hit, flat.ravel()[f1], vertical)]
        if person.any():
            cls = np.where(person.ravel()[f1], np.uint8(SimClass.PERSON), cls)
        # Canopies (exact spheroids), only in each canopy's angular box.
        rc = self._canopy(world, ox, oy, yaw, z0, np.where(hit, r_hit, np.inf))
        canopy = rc < np.where(hit, r_hit, np.inf)
        r_hit = np.where(canopy, rc, r_hit)
        hit |= canopy
        cls = np.where(canopy, np.uint8(SimClass.CANOPY), cls)
        vertical &= ~canopy
        hit &= r_hit <= self.max_range_m
        cls = np.where(hit, cls, np.uint8(SimClass.SKY)).astype(np.uint8)
        rgb_s = self._shade(cls, hit, vertical, r_hit, ox, oy, z0, yaw)
        h, w = self.shape
        inv = self.inv_order
        rgb = rgb_s[inv]
        cls_img = cls[inv]
        depth = np.where(hit, r_hit * self.sec32, np.float32(np.inf))[inv]
        return CameraFrame(rgb.reshape(h, w, 3), cls_img.reshape(h, w), depth.reshape(h, w))

    # ----------------------------------------------------------------------------------------------
    def _canopy(
        self, world: World, ox: float, oy: float, yaw: float, z0: float, r_solid: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        out = np.full(self.slope.shape, np.inf)
        n_sl = self.slice_rel.size
        # canopy_pairs wants uniformly spaced azimuths relative to yaw; the slices are.
        pairs = canopy_pairs(
            world.trees, ox, oy, yaw, self.az_mid + self.slice_rel, self.max_range_m, wrap=False
        )
        if pairs is None:
            return out
        col, along, perp2, rad, zc, hh = pairs
        col = col.astype(np.intp)
        valid = col < n_sl
        near = np.maximum(along - rad, 0.1)
        far = np.maximum(along + rad, 0.2)
        zb, zt = zc - hh - z0, zc + hh - z0
        lo = np.where(zb > 0, zb / far, zb / near)
        hi = np.where(zt > 0, zt / near, zt / far)
        col, along, perp2, rad, zc, hh, lo, hi = (a[valid] for a in (col, along, perp2, rad, zc, hh, lo, hi))
        if col.size == 0:
            return out
        span = float(max(np.abs(self.slope).max(), np.abs(lo).max(), np.abs(hi).max())) * 2 + 1
        keys = self.slope + self.pix_slice * span
        a = np.searchsorted(keys, lo + col * span, side="left")
        b = np.searchsorted(keys, hi + col * span, side="right")
        counts = np.maximum(b - a, 0)
        if counts.sum() == 0:
            return out
        pair = np.repeat(np.arange(col.size), counts)
        pos = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts) + a[pair]
        pix = pos
        m = self.slope[pix]
        ia = 1.0 / rad[pair] ** 2
        ih = 1.0 / hh[pair] ** 2
        dz = z0 - zc[pair]
        A = ia + m * m * ih
        B = -2.0 * along[pair] * ia + 2.0 * m * dz * ih
        C = (along[pair] ** 2 + perp2[pair]) * ia + dz * dz * ih - 1.0
        disc = B * B - 4 * A * C
        r1 = (-B - np.sqrt(np.maximum(disc, 0.0))) / (2 * A)
        ok = (disc >= 0) & (r1 > 0.1) & (r1 < r_solid[pix])
        np.minimum.at(out, pix[ok], r1[ok])
        return out

    def _shade(
        self,
        cls: NDArray[np.uint8],
        hit: NDArray[np.bool_],
        vertical: NDArray[np.bool_],
        r_h: NDArray[np.float64],
        ox: float,
        oy: float,
        z0: float,
        yaw: float,
    ) -> NDArray[np.uint8]:
        """(N, 3) uint8 colours in sorted pixel order; only hit pixels are textured."""
        out = self.sky_u8.copy()
        px = np.flatnonzero(hit)
        if px.size == 0:
            return out
        c = cls[px]
        vert = vertical[px]
        rr = r_h[px]
        cy, sy = math.cos(yaw), math.sin(yaw)
        ca, sa = self.cos_az[px], self.sin_az[px]
        hx = np.float32(ox) + rr * (ca * cy - sa * sy)
        hy = np.float32(oy) + rr * (sa * cy + ca * sy)
        hz = np.float32(z0) + rr * self.slope32[px]
        inv = self.inv_scale[c]
        # Texture coordinates: ground uses (x, y); vertical faces use (along-face, z).
        u = np.where(vert, hx + hy, hx) * inv
        v = np.where(vert, hz, hy) * inv
        t_uv = ((v * 16).astype(np.int32) & (_TEX - 1)) * _TEX + ((u * 16).astype(np.int32) & (_TEX - 1))
        t_c = ((hy * 2).astype(np.int32) & (_TEX - 1)) * _TEX + ((hx * 2).astype(np.int32) & (_TEX - 1))
        bright = 1.0 + self.w_fine[c] * self.tex_fine.ravel()[t_uv]
        bright += self.w_mid[c] * self.tex_mid.ravel()[t_uv]
        bright += self.w_coarse[c] * self.tex_coarse.ravel()[t_c]
        tid = self.tex_id[c]
        # Joints of tiles and bricks, treads of stairs, windows of buildings: only where present.
        for name, factor in (("tiles", 0.72), ("bricks", 0.75)):
            k = np.flatnonzero(tid == _TEXTURES.index(name))
            if k.size:
                fu, fv = u[k] % 1.0, v[k] % 1.0
                if name == "tiles":
                    joint = (fu < 0.06) | (fv < 0.06)
                else:
                    joint = (fv < 0.08) | (((u[k] + 0.5 * np.floor(v[k])) % 1.0) < 0.05)
                bright[k[joint]] *= factor
        col = self.rgb_lut[c] * bright[:, None]  # (M, 3)
        k = np.flatnonzero(vert & (c == SimClass.BUILDING))
        if k.size:
            fu = u[k] % 1.0
            fz = (hz[k] / 3.0) % 1.0
            win = k[(fu > 0.25) & (fu < 0.75) & (fz > 0.35) & (fz < 0.8)]
            col[win] = np.array([0.32, 0.38, 0.46], dtype=np.float32)
        k = np.flatnonzero(vert)
        if k.size:  # vertical faces lit by the sun according to the way they face
            sun = 0.72 - 0.22 * (
                (ca[k] * cy - sa[k] * sy) * math.cos(_SUN_AZ) + (sa[k] * cy + ca[k] * sy) * math.sin(_SUN_AZ)
            )
            sun = np.where(c[k] == SimClass.STAIRS, sun * 0.7, sun)
            col[k] *= sun[:, None]
        fog = (1.0 - np.exp(rr * self.sec32[px] * np.float32(-1.0 / self.fog_m)))[:, None]
        col += (self.horizon - col) * fog
        np.clip(col, 0.0, 1.0, out=col)
        col *= 255.0
        out[px] = col.astype(np.uint8)
        return out


_TEXTURES = ("plain", "noise", "tiles", "stripes", "blades", "leaves", "bark", "bricks", "sky")
