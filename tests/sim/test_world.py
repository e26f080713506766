from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from semnav.config import RootConfig, load_config
from semnav.sim.classes import CLASS_NAMES, ClassTable, SimClass
from semnav.sim.topdown import topdown_rgb
from semnav.sim.world import World
from semnav.sim.worldgen import generate_world


@pytest.fixture(scope="module")
def world(cfg: RootConfig) -> World:
    return generate_world(cfg.sim, "campus", 7, size_m=90.0)


def test_deterministic_for_a_seed(cfg: RootConfig, world: World) -> None:
    again = generate_world(cfg.sim, "campus", 7, size_m=90.0)
    for name in ("ground_m", "surface_m", "cls", "canopy_bottom_m", "trees"):
        np.testing.assert_array_equal(getattr(world, name), getattr(again, name))
    other = generate_world(cfg.sim, "campus", 8, size_m=90.0)
    assert not np.array_equal(world.cls, other.cls)


def test_campus_has_its_parts(cfg: RootConfig, world: World) -> None:
    frac = np.bincount(world.cls.ravel(), minlength=len(CLASS_NAMES)) / world.cls.size
    for c in (SimClass.GRASS, SimClass.TREE, SimClass.BUSH):
        assert frac[c] > 0, CLASS_NAMES[c]
    assert frac[SimClass.TILE] + frac[SimClass.PAVEMENT] > 0.05  # a path network
    assert world.trees.shape[0] > 5
    # Canopies float above the ground, trunks reach into them.
    above = world.canopy_bottom_m - world.ground_m
    assert np.nanmin(above) > cfg.robot.height_m
    # Gentle terrain: most slopes under 10 degrees.
    gy, gx = np.gradient(world.ground_m, world.resolution_m)
    slope = np.degrees(np.arctan(np.hypot(gx, gy)))
    assert np.median(slope) < 10.0
    assert len(world.people) == cfg.sim.world_profile("campus").people
    img = topdown_rgb(world, ClassTable(cfg.sim), max_px=300)
    assert img.shape[2] == 3 and max(img.shape[:2]) <= 300


def test_unseen_profile_differs_as_the_paper_says(cfg: RootConfig) -> None:
    campus, unseen = cfg.sim.world_profile("campus"), cfg.sim.world_profile("unseen")
    assert unseen.path_fraction == pytest.approx(campus.path_fraction * 0.59, rel=1e-3)
    assert unseen.obstacles_per_ha == pytest.approx(campus.obstacles_per_ha * 1.3)
    assert unseen.trees_per_ha == pytest.approx(campus.trees_per_ha * 1.6)
    assert "tile" not in unseen.path_surfaces and "gravel" in unseen.path_surfaces
    u = generate_world(cfg.sim, "unseen", 7, size_m=90.0)
    assert (u.cls == SimClass.TILE).sum() == 0
    assert (u.cls == SimClass.GRAVEL).sum() > 0


def test_new_profile_is_one_config_block() -> None:
    cfg = load_config(sets=["sim.profiles.desert.size_m=50", "sim.profiles.desert.ground_mix={sand: 1.0}"])
    w = generate_world(cfg.sim, "desert", 1)
    assert w.shape == (500, 500)
    assert (w.cls == SimClass.SAND).any() and not (w.cls == SimClass.GRASS).any()


def test_save_load_round_trip(tmp_path: Path, world: World) -> None:
    npz, js = world.save(tmp_path / "w")
    assert npz.exists() and js.exists()
    back = World.load(tmp_path / "w")
    for name in ("ground_m", "surface_m", "cls", "canopy_bottom_m", "canopy_top_m", "trees"):
        np.testing.assert_array_equal(getattr(back, name), getattr(world, name))
    assert len(back.walkways) == len(world.walkways)
    np.testing.assert_allclose(back.people_at(12.5)[0], world.people_at(12.5)[0])
    assert back.meta == world.meta


def test_300m_world_fits_in_1gb(world: World) -> None:
    per_cell = world.nbytes() / world.cls.size
    assert per_cell * (3000 * 3000) < 1e9


def test_people_move_deterministically(world: World) -> None:
    p0, _ = world.people_at(0.0)
    p1, _ = world.people_at(1.0)
    step = np.hypot(*(p1 - p0).T)
    assert (step <= 1.6 + 1e-3).all() and (step > 0.5).any()
    np.testing.assert_array_equal(world.people_at(3.0)[0], world.people_at(3.0)[0])


def people_at_loop(world: World, t_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The reference per-person implementation of `World.people_at`."""
    n = len(world.people)
    pos = np.zeros((n, 2), dtype=np.float32)
    heading = np.zeros(n, dtype=np.float32)
    for k in range(n):
        line = world.walkways[int(world.people.walkway[k])]
        seg = np.diff(line, axis=0)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        total = float(seg_len.sum())
        if total <= 0:
            pos[k] = line[0]
            continue
        s = (float(world.people.phase_m[k]) + float(world.people.speed_mps[k]) * t_s) % (2 * total)
        forward = s <= total
        s = s if forward else 2 * total - s
        cum = np.concatenate([[0.0], np.cumsum(seg_len)])
        m = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg_len) - 1))
        f = (s - cum[m]) / max(seg_len[m], 1e-9)
        pos[k] = line[m] + f * seg[m]
        d = seg[m] if forward else -seg[m]
        heading[k] = np.arctan2(d[1], d[0])
    return pos, heading


def test_people_at_matches_the_per_person_loop(world: World) -> None:
    assert len(world.people) > 0
    for t in (0.0, 0.37, 12.5, 333.3, 1e4 + 0.01):
        for got, want in zip(world.people_at(t), people_at_loop(world, t), strict=True):
            np.testing.assert_array_equal(got, want)


def test_people_at_on_a_zero_length_walkway_and_a_replaced_crowd() -> None:
    from semnav.sim.world import People

    z = np.zeros((4, 4), np.float32)
    w = World(
        0.1, z, z.copy(), np.zeros((4, 4), np.uint8), z, z, np.zeros((0, 7), np.float32),
        [np.array([[1.0, 1.0], [1.0, 1.0]], np.float32), np.array([[0, 0], [3, 0], [3, 4]], np.float32)],
        People(np.array([0, 1, 1]), np.array([1.0, 1.0, 0.5], np.float32), np.array([0, 2.0, 9.0], np.float32)),
    )  # fmt: skip
    for t in (0.0, 1.0, 4.5, 7.25):
        for got, want in zip(w.people_at(t), people_at_loop(w, t), strict=True):
            np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(w.people_at(0.0)[0][0], [1.0, 1.0])  # stays on its point
    w.people = People(np.array([1]), np.array([1.0], np.float32), np.array([1.0], np.float32))
    np.testing.assert_array_equal(w.people_at(0.0)[0], [[1.0, 0.0]])  # the new crowd, not the cache
