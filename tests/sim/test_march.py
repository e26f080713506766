"""The compiled column march against a per-ray Python walk of the same definition.

The march answers all rays of a column in one walk and stops once nothing ahead can be hit; that
must leave every answer as the full per-ray walk gives it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from semnav.sim.classes import SimClass
from semnav.sim.lidar import range_samples
from semnav.sim.march import VERTICAL_STEP_M, ColumnMarch
from semnav.sim.world import PERSON_HEIGHT_M, PERSON_RADIUS_M, People, World


def _world(seed: int, size_cells: int = 240, res: float = 0.1) -> World:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:size_cells, 0:size_cells] * res
    ground = (0.4 * np.sin(xx / 3.0) + 0.3 * np.cos(yy / 5.0)).astype(np.float32)  # rolling hills
    surface = ground.copy()
    cls = np.full(ground.shape, SimClass.GRASS, np.uint8)
    for _ in range(25):  # walls, bushes and posts of random heights
        i, j = rng.integers(0, size_cells - 12, 2)
        hi, wi = rng.integers(1, 12, 2)
        surface[i : i + hi, j : j + wi] = ground[i : i + hi, j : j + wi] + rng.uniform(0.1, 4.0)
        cls[i : i + hi, j : j + wi] = SimClass.WALL
    for _ in range(10):  # holes and ditches
        i, j = rng.integers(0, size_cells - 20, 2)
        hi, wi = rng.integers(3, 20, 2)
        ground[i : i + hi, j : j + wi] -= rng.uniform(0.3, 2.5)
        surface[i : i + hi, j : j + wi] = ground[i : i + hi, j : j + wi]
        cls[i : i + hi, j : j + wi] = SimClass.HOLE
    nan = np.full(ground.shape, np.nan, np.float32)
    people = People(np.zeros(0, np.int64), np.zeros(0, np.float32), np.zeros(0, np.float32))
    return World(res, ground, surface, cls, nan, nan.copy(), np.zeros((0, 7), np.float32), [], people)


def _walk(world, ox, oy, z0, cw, sw, r, people, column_of, slope):
    """Per ray: sample by sample, first s where cm_s = max(t_0..t_s) >= m; the crossing of the
    line from (r_{s-1}, cm_{s-1}) to (r_s, t_s) with m."""
    h, w = world.shape
    inv = 1.0 / world.resolution_m
    n = slope.size
    out_r = np.full(n, np.inf)
    out_cls = np.zeros(n, np.uint8)
    out_vert = np.zeros(n, bool)
    for q in range(n):
        c, m = column_of[q], slope[q]
        cm, z_prev, prev = -np.inf, 0.0, (0, 0)
        for s in range(r.size):
            i = min(max(int(sw[c] * inv * r[s] + oy * inv), 0), h - 1)
            j = min(max(int(cw[c] * inv * r[s] + ox * inv), 0), w - 1)
            z = float(world.surface_m[i, j])
            person = False
            for px, py in people:
                dx, dy = px - ox, py - oy
                along = cw[c] * dx + sw[c] * dy
                perp = cw[c] * dy - sw[c] * dx
                if perp * perp < PERSON_RADIUS_M**2 and along > 0:
                    half = math.sqrt(PERSON_RADIUS_M**2 - perp * perp)
                    if along - half <= r[s] <= along + half:
                        person = True
                        z = max(z, float(world.ground_m[i, j]) + PERSON_HEIGHT_M)
            t = (z - z0) / r[s]
            cm_prev, cm = cm, max(cm, t)
            if cm >= m:
                if s == 0:
                    r_h, vert = r[0], False
                else:
                    frac = min(max((m - cm_prev) / max(t - cm_prev, 1e-9), 0.0), 1.0)
                    r_h, vert = r[s - 1] + frac * (r[s] - r[s - 1]), z - z_prev > VERTICAL_STEP_M
                if vert:
                    ci, cj = prev if world.cls[prev] == SimClass.HOLE else (i, j)
                else:
                    ci = min(max(int((oy + sw[c] * r_h) * inv), 0), h - 1)
                    cj = min(max(int((ox + cw[c] * r_h) * inv), 0), w - 1)
                out_r[q], out_vert[q] = r_h, vert
                out_cls[q] = SimClass.PERSON if person else world.cls[ci, cj]
                break
            z_prev, prev = z, (i, j)
    return out_r, out_cls, out_vert


@pytest.mark.parametrize(
    ("seed", "where", "n_people"),
    [(0, "middle", 0), (1, "middle", 3), (2, "edge", 2), (3, "middle", 0)],
)
def test_march_equals_the_full_walk(seed: int, where: str, n_people: int) -> None:
    world = _world(seed)
    rng = np.random.default_rng(100 + seed)
    size = world.shape[0] * world.resolution_m
    # "middle": the scan disc fits the world; "edge": it does not (samples clipped to the border).
    ox, oy = (size / 2, size / 2) if where == "middle" else (1.5, size / 2)
    r = range_samples(0.1, 9.0 if where == "middle" else 20.0, 0.1)
    i, j = int(oy / world.resolution_m), int(ox / world.resolution_m)
    z0 = float(world.ground_m[i, j]) + 0.8
    n_cols, n_beams = 48, 24
    az = rng.uniform(-np.pi, np.pi) + 2 * np.pi * np.arange(n_cols) / n_cols
    cw, sw = np.cos(az), np.sin(az)
    slope = np.tan(np.deg2rad(rng.uniform(-25, 25, (n_cols, n_beams))))  # unsorted on purpose
    column_of = np.broadcast_to(np.arange(n_cols)[:, None], slope.shape).ravel()
    people = np.array([[ox + rng.uniform(-6, 6), oy + rng.uniform(-6, 6)] for _ in range(n_people)]).reshape(
        -1, 2
    )
    march = ColumnMarch(column_of, slope, n_cols)
    got_r, got_cls, got_vert = march.cast(world, ox, oy, z0, cw, sw, r, people, miss_cls=0)
    ref_r, ref_cls, ref_vert = _walk(world, ox, oy, z0, cw, sw, r, people, column_of, slope.ravel())
    assert np.isfinite(ref_r).mean() > 0.3 and not np.isfinite(ref_r).all()  # hits and misses
    np.testing.assert_array_equal(np.isfinite(got_r), np.isfinite(ref_r))
    hit = np.isfinite(ref_r)
    np.testing.assert_allclose(got_r[hit], ref_r[hit], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(got_cls, ref_cls)
    np.testing.assert_array_equal(got_vert, ref_vert)
    if n_people:
        assert (got_cls == SimClass.PERSON).any() or where == "edge"


def test_a_holes_far_wall_reads_as_the_hole() -> None:
    """Flat grass, a 1 m deep ditch 2 m wide from x = 10 m: a ray into it meets the far wall, which
    belongs to the hole, not to the grass beyond it; a ray past it reads grass."""
    world = _world(0, size_cells=400)
    world.ground_m[:] = 0.0
    world.cls[:] = SimClass.GRASS
    world.ground_m[:, 200:220] = -1.0  # x in [20, 22) m, seen from x = 10 m
    world.cls[:, 200:220] = SimClass.HOLE
    world.surface_m[:] = world.ground_m
    march = ColumnMarch(np.zeros(2, np.int64), np.array([-0.08, -0.03]), 1)
    r = range_samples(0.1, 28.0, 0.1)
    got_r, got_cls, got_vert = march.cast(
        world, 10.0, 20.0, 0.8, np.array([1.0]), np.array([0.0]), r, np.zeros((0, 2)), 0
    )
    # slope -0.08 would meet z = 0 at 10 m: over the ditch it goes on to the far wall at 12 m
    assert got_r[0] == pytest.approx(12.0, abs=0.2) and got_vert[0] and got_cls[0] == SimClass.HOLE
    assert got_r[1] == pytest.approx(0.8 / 0.03, abs=0.2)  # on the grass beyond, 26.7 m out
    assert got_cls[1] == SimClass.GRASS and not got_vert[1]


def test_march_sees_a_wall_beyond_flat_ground() -> None:
    """Flat ground for 20 m, then a 3 m wall."""
    world = _world(0, size_cells=600)
    world.ground_m[:] = 0.0
    world.surface_m[:] = 0.0
    world.cls[:] = SimClass.GRASS
    world.surface_m[:, 500:510] = 3.0  # x in [50, 51) m
    world.cls[:, 500:510] = SimClass.WALL
    march = ColumnMarch(np.zeros(3, np.int64), np.array([0.0, 0.05, 0.2]), 1)
    r = range_samples(0.1, 28.0, 0.1)
    got_r, got_cls, got_vert = march.cast(
        world, 30.0, 30.0, 0.8, np.array([1.0]), np.array([0.0]), r, np.zeros((0, 2)), 0
    )
    # slope 0 and 0.05 reach the wall at 20 m (its face: vertical, class WALL); 0.2 passes over it
    assert got_r[0] == pytest.approx(20.0, abs=0.2) and got_r[1] == pytest.approx(20.0, abs=0.2)
    assert got_cls[0] == got_cls[1] == SimClass.WALL and got_vert[0] and got_vert[1]
    assert np.isinf(got_r[2])
