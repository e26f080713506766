"""LiDAR-only holes (`collision.unknown.mode: holes`, issue 20) on single simulated scans of the
default mount (OS1-64 at 0.85 m): the cases the closed-loop runs met.

* Eval route 4 hit a 1.7 m hole on a ~8 % uphill: every known cell in front stood above the base
  frame's ground plane, so the old shadow test (ground hidden behind a cell of height z_o out to
  r_o H / (H - z_o), the ground taken at z = 0) found the whole hole shadowed: no hole cell.
* The worlds' holes are 0.8-2.5 m a side and their ditches 0.6-1.2 m wide: narrower than the
  0.9 m footprint plus the ring spacing, so the old test (a footprint without any return) never
  fired on them.
* Ground falling away (a downhill grade) spreads the rings: the old test made hole cells of it.
"""

from __future__ import annotations

import numpy as np
import pytest

from semnav.lidar_intake import IntakeSettings, lidar_intake
from semnav.selection.collision import FootprintMap, footprint_max_map
from semnav.selection.elevation import ElevationMap, build_elevation_map
from semnav.sim.classes import SimClass
from semnav.sim.world import World, flat_world

from .real_scans import ROBOT_XY, Block, hole_scene, layout_config, scan_points, scene

CFG = layout_config("os1_0.85m", ["collision.unknown.mode=holes"])


def maps(world: World) -> tuple[ElevationMap, FootprintMap]:
    pts, _ = lidar_intake(scan_points(CFG, world), np.eye(4), IntakeSettings.from_config(CFG))
    emap = build_elevation_map(pts, CFG.elevation, CFG.robot.height_m, CFG.lidar)
    return emap, footprint_max_map(emap, CFG.robot.footprint_m)


def graded(world: World, grade: float) -> World:
    """The world tilted along x: its height rises `grade` per metre ahead of the robot."""
    x = (np.arange(world.ground_m.shape[1]) + 0.5) * world.resolution_m - ROBOT_XY[0]
    ramp = (grade * x).astype(np.float32)[None, :]  # arrays are [y, x]
    world.ground_m += ramp
    world.surface_m += ramp
    return world


def box(emap: ElevationMap, x: tuple[float, float], y: tuple[float, float]) -> tuple[slice, slice]:
    (x0, y0), r = emap.origin_m, emap.resolution_m
    return (
        slice(round((x[0] - x0) / r), round((x[1] - x0) / r)),
        slice(round((y[0] - y0) / r), round((y[1] - y0) / r)),
    )


@pytest.mark.parametrize("grade", [0.08, 0.0, -0.08])
def test_a_hole_on_a_slope_is_a_hole(grade: float) -> None:
    # A 1.6 m square hole 5 m ahead, 0.7 m deep, on level ground and on an 8 % up- or downhill
    # (eval route 4's hole sat on an uphill: no hole cell before).
    emap, fmap = maps(graded(hole_scene(5.0, 0.7, 1.6, 0.8), grade))
    inside = box(emap, (5.0, 6.6), (-0.8, 0.8))
    assert fmap.hole is not None and fmap.hole_cells is not None
    assert fmap.hole[inside].all()  # every footprint centred in it holds a drop
    assert fmap.hole_cells[inside].mean() > 0.4  # the unseen part of it, for the local planner
    assert not fmap.hole_cells[box(emap, (0.0, 4.8), (-3.0, 3.0))].any()  # the ground before it


@pytest.mark.parametrize(("length_m", "half_width_m"), [(0.8, 0.4), (0.6, 3.0)])
def test_a_hole_narrower_than_the_footprint_is_a_hole(length_m: float, half_width_m: float) -> None:
    # The smallest hole (0.8 m square) and the narrowest ditch (0.6 m, across the path) the worlds
    # make, 4 m ahead: the footprints over them hold a drop; the ground around stays free.
    emap, fmap = maps(hole_scene(4.0, 0.7, length_m, half_width_m))
    assert fmap.hole is not None and fmap.hole_cells is not None
    assert fmap.hole[box(emap, (4.0, 4.0 + length_m), (-half_width_m + 0.3, half_width_m - 0.3))].all()
    assert not fmap.hole[box(emap, (0.0, 3.0), (-3.0, 3.0))].any()
    assert not fmap.hole[box(emap, (5.5 + length_m, 8.0), (-3.0, 3.0))].any()


@pytest.mark.parametrize(
    ("surface", "grade"), [(SimClass.PAVEMENT, -0.08), (SimClass.GRASS, -0.15), (SimClass.GRASS, 0.08)]
)
def test_ground_falling_away_or_rising_is_no_hole(surface: SimClass, grade: float) -> None:
    # Downhill the rings spread (the old test: 144 hole cells at -8 %, 1806 on grass at -15 %).
    _, fmap = maps(graded(flat_world(60.0, surface=int(surface)), grade))
    assert fmap.hole is not None and fmap.hole_cells is not None
    assert not fmap.hole.any() and not fmap.hole_cells.any()


def test_the_shadow_behind_a_hedge_on_a_slope_is_no_hole() -> None:
    # A 1 m hedge 4 m ahead on an 8 % uphill: its shadow is unseen ground, not a drop.
    emap, fmap = maps(graded(scene(Block(4.0, 1.0)), 0.08))
    assert np.isnan(emap.height_m[box(emap, (4.3, 6.0), (-1.5, 1.5))]).mean() > 0.5
    assert fmap.hole is not None and not fmap.hole.any()
