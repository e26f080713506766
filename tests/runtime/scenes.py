"""Small hand-built worlds for closed-loop runtime tests (no procedural generation, fast)."""

from __future__ import annotations

import cv2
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


def paint_band(world: World, xy_m: list[tuple[float, float]], width_m: float, cls: SimClass) -> None:
    """Paint a flat band of `width_m` along a polyline [m] (round joints)."""
    r = world.resolution_m
    layer = np.ascontiguousarray(world.cls)
    pts = (np.asarray(xy_m) / r).round().astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(layer, [pts], False, int(cls), thickness=max(1, round(width_m / r)))
    world.cls[:] = layer


def pavement_vs_grass_world() -> tuple[World, tuple[float, float, float], tuple[float, float]]:
    """Grass between start and goal (28 m apart), and a 5 m pavement band round it (~1.25x).

    The straight line crosses grass only after the start pad; the band bends 45 deg north, runs
    east and comes back, gently enough for the arc fan to follow.
    """
    w = flat_world(40.0, 22.0, SimClass.GRASS)
    paint_band(
        w,
        [(3.0, 4.0), (7.0, 4.0), (14.0, 11.0), (26.0, 11.0), (33.0, 4.0), (37.0, 4.0)],
        5.0,
        SimClass.PAVEMENT,
    )
    return w, (5.0, 4.0, 0.0), (35.0, 4.0)


def class_fraction(world: World, path_xy: np.ndarray, cls: SimClass) -> float:
    """Fraction of the path's samples that lie on cells of class `cls`."""
    r = world.resolution_m
    i = np.clip((path_xy[:, 1] / r).astype(int), 0, world.cls.shape[0] - 1)
    j = np.clip((path_xy[:, 0] / r).astype(int), 0, world.cls.shape[1] - 1)
    return float(np.mean(world.cls[i, j] == int(cls)))


def box_world(opening: bool) -> tuple[World, tuple[float, float, float], tuple[float, float]]:
    """The robot boxed in by walls on three sides and in front; the goal is straight ahead."""
    w = flat_world(30.0, 20.0, SimClass.PAVEMENT)
    paint(w, 6.5, 7.0, 7.0, 13.0, SimClass.WALL, 1.2)  # in front
    paint(w, 2.0, 7.0, 12.5, 13.0, SimClass.WALL, 1.2)  # left
    paint(w, 2.0, 7.0, 7.0, 7.5, SimClass.WALL, 1.2)  # right
    paint(w, 2.0, 2.5, 7.0, 13.0, SimClass.WALL, 1.2)  # behind
    if opening:
        open_front(w)
    return w, (4.5, 10.0, 0.0), (25.0, 10.0)


def open_front(w: World) -> None:
    """Knock down the front wall of `box_world` (in place: the simulator sees it at once)."""
    paint(w, 6.5, 7.0, 7.0, 13.0, SimClass.PAVEMENT)


def hole_world() -> tuple[World, tuple[float, float, float], tuple[float, float]]:
    """40 m x 24 m of grass with a 3 m x 3 m hole, 2 m deep, on the straight line; goal 32 m away.

    Grass costs C_u (2), as much as the paper's occlusion mask makes a hole pixel cost, so only the
    keep-out term tells the two apart.
    """
    w = flat_world(40.0, 24.0, SimClass.GRASS)
    r = w.resolution_m
    i0, i1, j0, j1 = round(10.5 / r), round(13.5 / r), round(18.0 / r), round(21.0 / r)
    w.ground_m[i0:i1, j0:j1] = -2.0
    w.surface_m[i0:i1, j0:j1] = -2.0
    w.cls[i0:i1, j0:j1] = int(SimClass.HOLE)
    return w, (4.0, 12.0, 0.0), (36.0, 12.0)
