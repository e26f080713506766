"""Procedural campus/park worlds: terrain, path network, buildings, obstacles, vegetation, people.

`generate_world(sim_cfg, profile, seed)` is a pure function of its arguments. The recipe:

1. terrain: smooth low-frequency noise plus a few mounds (gentle slopes);
2. ground cover: grass with dirt and sand patches (`ground_mix`);
3. a path network: jittered grid nodes joined by a spanning tree plus extra edges until
   `path_fraction` of the candidate edges are built; gently curved, 1.5-4 m wide, tile or pavement
   (or gravel), some with curbs, plazas where three or more paths meet;
4. buildings with a paved apron, away from the paths;
5. obstacles near paths: garden walls, holes, ditches, raised terraces with real stairs;
6. trees (alleys along paths and free-standing) and bushes (clumps and hedges);
7. people walking the paths.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import minimum_spanning_tree

from semnav.config.schema import SimConfig, WorldProfile
from semnav.sim.classes import ClassTable, SimClass, class_id
from semnav.sim.world import TREE_COLUMNS, People, World, add_tree

F32 = NDArray[np.float32]


def _smooth_noise(rng: np.random.Generator, n: int, res: float, scale_m: float, coarse_m: float = 1.0) -> F32:
    """Unit-std smooth noise on an (n, n) grid with correlation length ~scale_m."""
    m = max(4, int(np.ceil(n * res / coarse_m)) + 1)
    z = ndimage.gaussian_filter(rng.normal(size=(m, m)), sigma=scale_m / coarse_m / 2.0, mode="wrap")
    z = (z - z.mean()) / (z.std() + 1e-9)
    up = cv2.resize(z.astype(np.float32), (n, n), interpolation=cv2.INTER_LINEAR)
    return up.astype(np.float32)


def _pick(rng: np.random.Generator, weights: dict[str, float]) -> int:
    names = list(weights)
    p = np.array([weights[k] for k in names], dtype=np.float64)
    return class_id(names[int(rng.choice(len(names), p=p / p.sum()))])


def _pts(xy: NDArray[np.floating], res: float) -> NDArray[np.int32]:
    """World points [m] -> cv2 pixel coordinates (x = column, y = row), (P, 1, 2) int32."""
    return np.round(np.asarray(xy) / res - 0.5).astype(np.int32).reshape(-1, 1, 2)


def _rect(cx: float, cy: float, w: float, h: float, ang: float) -> NDArray[np.float64]:
    c, s = np.cos(ang), np.sin(ang)
    loc = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) * 0.5
    return loc @ np.array([[c, s], [-s, c]]) + [cx, cy]


class _Builder:
    def __init__(self, cfg: SimConfig, prof: WorldProfile, seed: int) -> None:
        self.cfg, self.prof = cfg, prof
        self.rng = np.random.default_rng(seed)
        self.res = cfg.resolution_m
        self.n = round(prof.size_m / self.res)
        self.size = self.n * self.res
        self.area_ha = self.size**2 / 1e4
        self.table = ClassTable(cfg)
        n = self.n
        self.cls = np.full((n, n), SimClass.GRASS, dtype=np.uint8)
        self.ground = np.zeros((n, n), dtype=np.float32)
        self.extra_h = np.zeros((n, n), dtype=np.float32)  # obstacle height above ground
        self.path = np.zeros((n, n), dtype=bool)
        self.blocked = np.zeros((n, n), dtype=bool)  # no further placement here
        self.walkways: list[F32] = []

    # -- 1, 2 ---------------------------------------------------------------------------------------
    def terrain(self) -> None:
        p, rng, n = self.prof, self.rng, self.n
        g = p.hill_amplitude_m * _smooth_noise(rng, n, self.res, p.hill_scale_m, coarse_m=2.0)
        yy, xx = np.mgrid[0:n, 0:n].astype(np.float32) * self.res
        for _ in range(int(rng.poisson(self.area_ha * 0.4))):
            cx, cy = rng.uniform(0, self.size, 2)
            r = rng.uniform(5.0, 15.0)
            hgt = rng.uniform(0.4, 1.5)
            sl = self._window(cx, cy, 3 * r)
            g[sl] += hgt * np.exp(-((xx[sl] - cx) ** 2 + (yy[sl] - cy) ** 2) / (2 * r * r))
        self.ground = g.astype(np.float32)
        mix = {k: v for k, v in p.ground_mix.items()}
        total = sum(mix.values())
        base = class_id(max(mix, key=lambda k: mix[k]))
        self.cls[:] = base
        for name, w in mix.items():
            if class_id(name) == base or w <= 0:
                continue
            z = _smooth_noise(rng, n, self.res, rng.uniform(6.0, 14.0))
            thr = np.quantile(z[:: max(1, n // 300), :: max(1, n // 300)], 1.0 - w / total)
            self.cls[z > thr] = class_id(name)

    def _window(self, cx: float, cy: float, r: float) -> tuple[slice, slice]:
        i0 = max(0, int((cy - r) / self.res))
        i1 = min(self.n, int((cy + r) / self.res) + 1)
        j0 = max(0, int((cx - r) / self.res))
        j1 = min(self.n, int((cx + r) / self.res) + 1)
        return slice(i0, i1), slice(j0, j1)

    # -- 3 -----------------------------------------------------------------------------------------
    def paths(self) -> None:
        p, rng, res = self.prof, self.rng, self.res
        k = max(2, round(self.size / p.path_spacing_m) + 1)
        sp = self.size / (k - 1)
        gx, gy = np.meshgrid(np.arange(k), np.arange(k))
        nodes = np.stack([gx.ravel(), gy.ravel()], 1).astype(np.float64) * sp
        nodes += rng.uniform(-0.25, 0.25, nodes.shape) * sp
        nodes = np.clip(nodes, 2.0, self.size - 2.0)
        idx = np.arange(k * k).reshape(k, k)
        cand = [(idx[i, j], idx[i, j + 1]) for i in range(k) for j in range(k - 1)]
        cand += [(idx[i, j], idx[i + 1, j]) for i in range(k - 1) for j in range(k)]
        for i in range(k - 1):
            for j in range(k - 1):
                if rng.random() < 0.5:
                    cand.append(
                        (idx[i, j], idx[i + 1, j + 1])
                        if rng.random() < 0.5
                        else (idx[i + 1, j], idx[i, j + 1])
                    )
        cand_a = np.array(cand)
        wts = rng.uniform(1.0, 2.0, len(cand_a))
        g = coo_matrix((wts, (cand_a[:, 0], cand_a[:, 1])), shape=(k * k, k * k))
        mst = minimum_spanning_tree(g).tocoo()
        in_mst = {(min(a, b), max(a, b)) for a, b in zip(mst.row, mst.col, strict=True)}
        order = rng.permutation(len(cand_a))
        tree_e = [e for e in order if (min(cand_a[e]), max(cand_a[e])) in in_mst]
        other = [e for e in order if (min(cand_a[e]), max(cand_a[e])) not in in_mst]
        n_keep = round(p.path_fraction * len(cand_a))
        keep = (tree_e + other)[:n_keep]
        surf = np.zeros((self.n, self.n), dtype=np.uint8)
        curb = np.zeros((self.n, self.n), dtype=np.uint8)
        degree = np.zeros(k * k, dtype=np.int64)
        for e in keep:
            a, b = cand_a[e]
            degree[a] += 1
            degree[b] += 1
            pa, pb = nodes[a], nodes[b]
            d = pb - pa
            length = float(np.hypot(*d))
            normal = np.array([-d[1], d[0]]) / max(length, 1e-9)
            ctrl = (pa + pb) / 2 + normal * rng.normal(0.0, 0.12 * length)
            t = np.linspace(0.0, 1.0, max(8, int(length / 1.0)))[:, None]
            line = (1 - t) ** 2 * pa + 2 * (1 - t) * t * ctrl + t**2 * pb  # (P, 2) quadratic Bezier
            width = rng.uniform(*p.path_width_m)
            thick = max(1, round(width / res))
            s_id = _pick(rng, p.path_surfaces)
            if rng.random() < p.curb_fraction:
                cv2.polylines(curb, [_pts(line, res)], False, 1, thickness=thick + 4)
            cv2.polylines(surf, [_pts(line, res)], False, int(s_id), thickness=thick)
            self.walkways.append(line.astype(np.float32))
        # Plazas where three or more paths meet.
        for v in np.flatnonzero(degree >= 3):
            if rng.random() < 0.5:
                r = rng.uniform(3.0, 6.0)
                c = _pts(nodes[v], res)[0, 0]
                cv2.circle(surf, (int(c[0]), int(c[1])), round(r / res), int(_pick(rng, p.path_surfaces)), -1)
        curb_only = (curb > 0) & (surf == 0)
        self.cls[curb_only] = SimClass.CURB
        self.extra_h[curb_only] = self.table.height_m[SimClass.CURB]
        on = surf > 0
        self.cls[on] = surf[on]
        self.path = on
        self.blocked |= on | curb_only
        self.dist = (ndimage.distance_transform_edt(~on) * res).astype(np.float32)

    # -- 4 -----------------------------------------------------------------------------------------
    def _fill(self, poly: NDArray[np.floating]) -> NDArray[np.bool_]:
        m = np.zeros((self.n, self.n), dtype=np.uint8)
        cv2.fillPoly(m, [_pts(poly, self.res)], 1)
        return m.astype(bool)

    def _local_fill(
        self, poly: NDArray[np.floating], sl: tuple[slice, slice] | None = None
    ) -> tuple[tuple[slice, slice], NDArray[np.bool_]]:
        """Fill a polygon [m] inside a window (by default, one around the polygon)."""
        if sl is None:
            lo = poly.min(0) - 1.0
            hi = poly.max(0) + 1.0
            sl = self._window((lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, float(max(hi - lo)) / 2 + 1.0)
        m = np.zeros((sl[0].stop - sl[0].start, sl[1].stop - sl[1].start), dtype=np.uint8)
        off = np.array([sl[1].start, sl[0].start])
        pts = np.round(np.asarray(poly) / self.res - 0.5).astype(np.int32) - off
        cv2.fillPoly(m, [pts.reshape(-1, 1, 2)], 1)
        return sl, m.astype(bool)

    def buildings(self) -> None:
        rng = self.rng
        n_target = int(rng.poisson(self.prof.buildings_per_ha * self.area_ha))
        placed = 0
        ang0 = rng.uniform(0, np.pi / 2)
        for _ in range(n_target * 30):
            if placed >= n_target:
                break
            w, h = rng.uniform(10.0, 32.0), rng.uniform(8.0, 22.0)
            cx, cy = rng.uniform(w / 2, self.size - w / 2, 1)[0], rng.uniform(h / 2, self.size - h / 2, 1)[0]
            ang = ang0 + rng.choice([0.0, np.pi / 2]) + rng.normal(0, 0.05)
            apron = _rect(cx, cy, w + 3.0, h + 3.0, ang)
            sl, m = self._local_fill(apron)
            if not m.any() or (self.dist[sl][m] < 2.0).any() or self.blocked[sl][m].any():
                continue
            _, core = self._local_fill(_rect(cx, cy, w, h, ang), sl)
            cls, ex = self.cls[sl], self.extra_h[sl]
            cls[m] = SimClass.PAVEMENT
            top = float(self.ground[sl][m].max())
            height = self.table.height_m[SimClass.BUILDING] * rng.uniform(0.6, 1.6)
            cls[core] = SimClass.BUILDING
            ex[core] = top + height - self.ground[sl][core]
            sl_m, margin = self._local_fill(_rect(cx, cy, w + 8.0, h + 8.0, ang))
            self.blocked[sl_m] |= margin
            placed += 1

    # -- 5 -----------------------------------------------------------------------------------------
    def _near_path_spot(self, lo: float, hi: float, tries: int = 50) -> tuple[float, float] | None:
        for _ in range(tries):
            x, y = self.rng.uniform(1.0, self.size - 1.0, 2)
            i, j = int(y / self.res), int(x / self.res)
            if lo <= self.dist[i, j] <= hi and not self.blocked[i, j]:
                return float(x), float(y)
        return None

    def _path_tangent(self, x: float, y: float) -> float:
        """Direction [rad] along the nearest path at (x, y), from the distance-field gradient."""
        i, j = int(y / self.res), int(x / self.res)
        i = int(np.clip(i, 1, self.n - 2))
        j = int(np.clip(j, 1, self.n - 2))
        gy = self.dist[i + 1, j] - self.dist[i - 1, j]
        gx = self.dist[i, j + 1] - self.dist[i, j - 1]
        return float(np.arctan2(gy, gx) + np.pi / 2)

    def obstacles(self) -> None:
        rng, t = self.rng, self.table
        n_obs = int(rng.poisson(self.prof.obstacles_per_ha * self.area_ha))
        kinds = rng.choice(["wall", "hole", "ditch", "terrace"], size=n_obs, p=[0.4, 0.25, 0.2, 0.15])
        for kind in kinds:
            if kind == "wall":
                spot = self._near_path_spot(1.5, 5.0)
                if spot is None:
                    continue
                ang = self._path_tangent(*spot)
                poly = _rect(*spot, rng.uniform(4.0, 14.0), rng.uniform(0.25, 0.4), ang)
                sl, m = self._local_fill(poly)
                m &= ~self.path[sl]
                self.cls[sl][m] = SimClass.WALL
                self.extra_h[sl][m] = t.height_m[SimClass.WALL] * rng.uniform(0.5, 1.3)
                self.blocked[sl] |= m
            elif kind in ("hole", "ditch"):
                spot = self._near_path_spot(1.0, 8.0)
                if spot is None:
                    continue
                if kind == "hole":
                    poly = _rect(*spot, rng.uniform(0.8, 2.5), rng.uniform(0.8, 2.5), rng.uniform(0, np.pi))
                else:
                    poly = _rect(
                        *spot, rng.uniform(6.0, 20.0), rng.uniform(0.6, 1.2), self._path_tangent(*spot)
                    )
                sl, m = self._local_fill(poly)
                m &= ~self.path[sl] & ~self.blocked[sl]
                self.cls[sl][m] = SimClass.HOLE
                self.ground[sl][m] += t.height_m[SimClass.HOLE] * rng.uniform(0.7, 1.3)
                self.blocked[sl] |= m
            else:
                self._terrace()

    def _terrace(self) -> None:
        """A raised paved platform with a retaining wall and a flight of real stairs facing a path."""
        rng, t, res = self.rng, self.table, self.res
        spot = self._near_path_spot(6.0, 12.0)
        if spot is None:
            return
        side = rng.uniform(6.0, 12.0)
        step_h = float(t.height_m[SimClass.STAIRS])
        n_steps = int(rng.integers(3, 6))
        tread = 0.32
        ang = self._path_tangent(*spot) + np.pi / 2  # platform axis u points to/away from the path
        cx, cy = spot
        u = np.array([np.cos(ang), np.sin(ang)])
        # Make u point towards the path (decreasing distance).
        probe = np.array([cx, cy]) + u * 3.0
        pi_, pj = int(np.clip(probe[1] / res, 0, self.n - 1)), int(np.clip(probe[0] / res, 0, self.n - 1))
        if self.dist[pi_, pj] > self.dist[int(cy / res), int(cx / res)]:
            u, ang = -u, ang + np.pi
        outer = _rect(cx, cy, side + 2 * n_steps * tread + 1.0, side + 1.0, ang)
        sl, m_all = self._local_fill(outer)
        if (self.blocked[sl][m_all]).any() or (self.dist[sl][m_all] < 1.0).any():
            return
        _, m_plat = self._local_fill(_rect(cx, cy, side, side, ang), sl)
        base_z = float(self.ground[sl][m_plat].max())
        top_z = base_z + n_steps * step_h
        g, c, ex = self.ground[sl], self.cls[sl], self.extra_h[sl]
        g[m_plat] = top_z
        c[m_plat] = SimClass.PAVEMENT
        _, m_in = self._local_fill(_rect(cx, cy, side - 0.6, side - 0.6, ang), sl)
        rim = m_plat & ~m_in
        c[rim] = SimClass.WALL
        ex[rim] = 0.9  # railing on the retaining wall
        width = rng.uniform(2.0, 3.5)
        for k in range(n_steps):
            # step k (from the bottom) sits k+1 treads out from the platform edge, rising k+1 steps
            dist_out = side / 2 + (n_steps - k - 0.5) * tread
            centre = np.array([cx, cy]) + u * dist_out
            _, m_s = self._local_fill(_rect(*centre, tread, width, ang), sl)
            g[m_s] = base_z + (k + 1) * step_h
            c[m_s] = SimClass.STAIRS
        gap_c = np.array([cx, cy]) + u * (side / 2 - 0.3)
        _, m_gap = self._local_fill(_rect(*gap_c, 0.7, width, ang), sl)
        m_gap &= rim
        c[m_gap] = SimClass.PAVEMENT
        ex[m_gap] = 0.0
        self.blocked[sl] |= m_all

    # -- 6 -----------------------------------------------------------------------------------------
    def vegetation(self) -> World:
        rng, shape = self.rng, self.cfg.trees
        world = World(
            resolution_m=self.res,
            ground_m=self.ground,
            surface_m=(self.ground + self.extra_h).astype(np.float32),
            cls=self.cls,
            canopy_bottom_m=np.full((self.n, self.n), np.nan, dtype=np.float32),
            canopy_top_m=np.full((self.n, self.n), np.nan, dtype=np.float32),
            trees=np.zeros((0, len(TREE_COLUMNS)), dtype=np.float32),
            walkways=self.walkways,
            people=People(np.zeros(0, np.int64), np.zeros(0, np.float32), np.zeros(0, np.float32)),
        )
        n_trees = int(rng.poisson(self.prof.trees_per_ha * self.area_ha))
        occupied: list[tuple[float, float]] = []
        spots: list[tuple[float, float]] = []
        # ~40% in alleys along paths, every ~8 m at 2-3 m from the edge.
        for line in self.walkways:
            if len(spots) >= 0.4 * n_trees:
                break
            if rng.random() > 0.35:
                continue
            seg = np.diff(line, axis=0)
            cum = np.concatenate([[0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
            side = rng.choice([-1.0, 1.0])
            for s in np.arange(4.0, cum[-1] - 4.0, rng.uniform(7.0, 10.0)):
                m = int(np.searchsorted(cum, s) - 1)
                d = seg[max(m, 0)] / max(np.hypot(*seg[max(m, 0)]), 1e-9)
                p = line[max(m, 0)] + d * (s - cum[max(m, 0)])
                spots.append(tuple(p + side * np.array([-d[1], d[0]]) * rng.uniform(3.0, 4.0)))
        while len(spots) < n_trees:
            spots.append(tuple(rng.uniform(1.0, self.size - 1.0, 2)))
        occ_grid: dict[tuple[int, int], list[tuple[float, float]]] = {}
        for x, y in spots[:n_trees]:
            i, j = int(y / self.res), int(x / self.res)
            if not (0 <= i < self.n and 0 <= j < self.n) or self.blocked[i, j] or self.dist[i, j] < 1.2:
                continue
            key = (int(x // 4), int(y // 4))
            near = [
                q
                for di in (-1, 0, 1)
                for dj in (-1, 0, 1)
                for q in occ_grid.get((key[0] + di, key[1] + dj), [])
            ]
            if any((qx - x) ** 2 + (qy - y) ** 2 < 3.5**2 for qx, qy in near):
                continue
            trunk = rng.uniform(*shape.trunk_radius_m)
            add_tree(
                world,
                x,
                y,
                trunk,
                rng.uniform(*shape.canopy_radius_m),
                rng.uniform(*shape.canopy_bottom_m),
                rng.uniform(*shape.canopy_depth_m),
            )
            occ_grid.setdefault(key, []).append((x, y))
            occupied.append((x, y))
        self._bushes(world)
        return world

    def _bushes(self, world: World) -> None:
        rng, t = self.rng, self.table
        n_b = int(rng.poisson(self.prof.bushes_per_ha * self.area_ha))
        tree_m = world.cls == SimClass.TREE
        for _ in range(n_b):
            if rng.random() < 0.3:  # hedge along a path
                spot = self._near_path_spot(1.0, 3.0)
                if spot is None:
                    continue
                poly = _rect(*spot, rng.uniform(3.0, 10.0), rng.uniform(0.6, 1.0), self._path_tangent(*spot))
            else:
                spot = self._near_path_spot(1.5, 25.0)
                if spot is None:
                    continue
                r = rng.uniform(0.5, 1.5)
                ang = np.linspace(0, 2 * np.pi, 12, endpoint=False)
                rad = r * rng.uniform(0.7, 1.0, 12)
                poly = np.stack([spot[0] + rad * np.cos(ang), spot[1] + rad * np.sin(ang)], 1)
            sl, m = self._local_fill(poly)
            m &= ~self.path[sl] & ~self.blocked[sl] & ~tree_m[sl]
            world.cls[sl][m] = SimClass.BUSH
            hgt = t.height_m[SimClass.BUSH] * rng.uniform(0.6, 1.4)
            world.surface_m[sl][m] = world.ground_m[sl][m] + hgt * rng.uniform(0.85, 1.0, int(m.sum()))
            self.blocked[sl] |= m

    # -- 7 -----------------------------------------------------------------------------------------
    def people(self, world: World) -> None:
        rng, p = self.rng, self.prof
        n = p.people if world.walkways else 0
        lengths = world.walkway_lengths()
        walk = (
            rng.choice(len(world.walkways), size=n, p=lengths / lengths.sum()) if n else np.zeros(0, np.int64)
        )
        world.people = People(
            walkway=walk.astype(np.int64),
            speed_mps=rng.uniform(*p.people_speed_mps, n).astype(np.float32),
            phase_m=(rng.uniform(0, 1, n) * 2 * lengths[walk]).astype(np.float32)
            if n
            else np.zeros(0, np.float32),
        )


def generate_world(
    cfg: SimConfig, profile: str | None = None, seed: int = 0, size_m: float | None = None
) -> World:
    """A procedural world of `profile` (default `cfg.profile`), a pure function of the arguments."""
    prof = cfg.world_profile(profile)
    if size_m is not None:
        prof = prof.model_copy(update={"size_m": float(size_m)})
    b = _Builder(cfg, prof, seed)
    b.terrain()
    b.paths()
    b.buildings()
    b.obstacles()
    world = b.vegetation()
    b.people(world)
    world.meta = {
        "kind": "procedural",
        "profile": profile or cfg.profile,
        "seed": int(seed),
        "profile_params": prof.model_dump(mode="json"),
        "n_trees": int(world.trees.shape[0]),
        "n_walkways": len(world.walkways),
        "n_people": len(world.people),
    }
    return world
