"""Small hand-built worlds for closed-loop runtime tests (no procedural generation, fast)."""

from __future__ import annotations

import numpy as np

from semnav.sim.classes import SimClass
from semnav.sim.world import People, World

RES_M = 0.1


def flat_world(width_m: float, height_m: float, cls: SimClass = SimClass.GRASS) -> World:
    h, w = round(height_m / RES_M), round(width_m / RES_M)
    return World(
        resolution_m=RES_M,
        ground_m=np.zeros((h, w), np.float32),
        surface_m=np.zeros((h, w), np.float32),
        cls=np.full((h, w), int(cls), np.uint8),
        canopy_bottom_m=np.full((h, w), np.nan, np.float32),
        canopy_top_m=np.full((h, w), np.nan, np.float32),
        trees=np.zeros((0, 7), np.float32),
        walkways=[],
        people=People(np.zeros(0, np.int64), np.zeros(0, np.float32), np.zeros(0, np.float32)),
        meta={"name": "test"},
    )


def paint(
    world: World, x0: float, x1: float, y0: float, y1: float, cls: SimClass, height_m: float = 0.0
) -> None:
    """Set the class (and, for solid classes, the surface height) of an axis-aligned box [m]."""
    r = world.resolution_m
    i0, i1 = round(y0 / r), round(y1 / r)
    j0, j1 = round(x0 / r), round(x1 / r)
    world.cls[i0:i1, j0:j1] = int(cls)
    world.surface_m[i0:i1, j0:j1] = world.ground_m[i0:i1, j0:j1] + height_m


def obstacle_world() -> tuple[World, tuple[float, float, float], tuple[float, float]]:
    """50 m x 30 m of pavement with a 1.2 m wall across the straight line; goal 40 m away."""
    w = flat_world(50.0, 30.0, SimClass.PAVEMENT)
    paint(w, 20.0, 21.0, 11.0, 19.0, SimClass.WALL, 1.2)
    return w, (4.0, 15.0, 0.0), (44.0, 15.0)


def pavement_vs_grass_world() -> tuple[World, tuple[float, float, float], tuple[float, float]]:
    """Grass between start and goal, with a pavement detour (a U) of about 1.6x the length.

    Start and goal sit 24 m apart on a pavement band along y = 4 m; a pavement loop runs up to
    y = 14 m and back. The straight line crosses grass only.
    """
    w = flat_world(40.0, 22.0, SimClass.GRASS)
    paint(w, 2.0, 9.0, 2.5, 5.5, SimClass.PAVEMENT)  # start pad
    paint(w, 31.0, 38.0, 2.5, 5.5, SimClass.PAVEMENT)  # goal pad
    paint(w, 6.0, 9.0, 2.5, 16.0, SimClass.PAVEMENT)  # up
    paint(w, 6.0, 34.0, 13.0, 16.0, SimClass.PAVEMENT)  # across
    paint(w, 31.0, 34.0, 2.5, 16.0, SimClass.PAVEMENT)  # down
    return w, (4.0, 4.0, 0.0), (36.0, 4.0)


def box_world(opening: bool) -> tuple[World, tuple[float, float, float], tuple[float, float]]:
    """The robot boxed in by walls on three sides and in front; the goal is straight ahead."""
    w = flat_world(30.0, 20.0, SimClass.PAVEMENT)
    paint(w, 6.5, 7.0, 7.0, 13.0, SimClass.WALL, 1.2)  # in front
    paint(w, 2.0, 7.0, 12.5, 13.0, SimClass.WALL, 1.2)  # left
    paint(w, 2.0, 7.0, 7.0, 7.5, SimClass.WALL, 1.2)  # right
    paint(w, 2.0, 2.5, 7.0, 13.0, SimClass.WALL, 1.2)  # behind
    return w, (4.5, 10.0, 0.0), (25.0, 10.0)
