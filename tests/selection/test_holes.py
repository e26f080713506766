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

import cv2
import numpy as np
import pytest

from semnav.control.obstacles import ObstacleMap, remember_holes
from semnav.geometry import Pose2D
from semnav.lidar_intake import IntakeSettings, lidar_intake
from semnav.selection.collision import DROP_M, FootprintMap, footprint_max_map
from semnav.selection.elevation import ElevationMap, build_elevation_map
from semnav.sim.classes import SimClass
from semnav.sim.world import World, add_tree, flat_world

from .real_scans import ROBOT_XY, Block, hole_scene, layout_config, scan_points, scene

CFG = layout_config("os1_0.85m", ["collision.unknown.mode=holes"])


def maps(world: World) -> tuple[ElevationMap, FootprintMap]:
    pts, _ = lidar_intake(scan_points(CFG, world), np.eye(4), IntakeSettings.from_config(CFG))
    emap = build_elevation_map(pts, CFG.elevation, CFG.robot.height_m, CFG.lidar)
    return emap, footprint_max_map(emap, CFG.robot.footprint_m)


def remember(
    found: np.ndarray | None,
    emap: ElevationMap,
    fmap: FootprintMap,
    pose: Pose2D,
    old: ObstacleMap | None,
    now: float,
    memory_s: float = 20.0,
) -> ObstacleMap:
    """`remember_holes` on scan `emap` (its own heights, `fmap`'s ground): `found` (None: none)."""
    cells = np.zeros(emap.shape, np.bool_) if found is None else found
    return remember_holes(cells, emap, emap.height_m, fmap.ground_m, pose, old, now, memory_s)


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


@pytest.mark.parametrize("grade", [-0.15, -0.08])
def test_a_bush_below_the_robot_is_no_hole(grade: float) -> None:
    # Eval route 2 (holes mode): on a downhill 1 m below the robot, every bush's footprint was "a
    # drop seen into" (its lowest return 0.42 m below the base frame's z = 0 and its top above
    # that): 600-1800 false hole cells a scan, 170 safety stops. The drop is now measured from the
    # ground around the footprint (`local_ground`).
    world = graded(scene(Block(6.0, 1.0, half_width_m=0.5, depth_m=1.0)), grade)
    add_block_rel(world, (ROBOT_XY[0] + 8.0, ROBOT_XY[0] + 8.8), (ROBOT_XY[1] + 2.0, ROBOT_XY[1] + 2.8), 0.9)
    emap, fmap = maps(world)
    assert fmap.hole is not None and fmap.hole_cells is not None
    assert emap.low_m is not None and np.nanmin(emap.low_m[box(emap, (5.0, 9.0), (-1.0, 3.0))]) < -0.6
    assert not fmap.hole.any() and not fmap.hole_cells.any()


def test_the_shadow_behind_a_bush_before_a_wall_is_no_hole(monkeypatch: pytest.MonkeyPatch) -> None:
    # Eval route 4 (NoCol, holes mode): a 0.7 m bush 3-4.5 m ahead, grass behind it in its shadow,
    # and a 1.5 m wall 7 m ahead. The wall's face "came back up to" the bush's top, so the shadow
    # was a drop: 50-200 false hole cells a scan. A drop's near side must be ground (GAP_RIM_M).
    from semnav.selection import collision

    world = scene(Block(3.2, 0.7, half_width_m=1.5, depth_m=1.3))
    add_block_rel(world, (ROBOT_XY[0] + 7.2, ROBOT_XY[0] + 7.5), (ROBOT_XY[1] - 4.0, ROBOT_XY[1] + 4.0), 1.5)
    shadow = (4.6, 7.0), (-1.2, 1.2)
    emap, fmap = maps(world)
    assert np.isnan(emap.height_m[box(emap, *shadow)]).mean() > 0.5  # the grass there is unseen
    assert fmap.hole_cells is not None and not fmap.hole_cells[box(emap, *shadow)].any()
    monkeypatch.setattr(collision, "GAP_RIM_M", np.inf)  # any near side: the case it was
    _, before = maps(world)
    assert before.hole_cells is not None and before.hole_cells[box(emap, *shadow)].sum() > 20


def test_a_shallow_hole_seen_into_is_a_hole(monkeypatch: pytest.MonkeyPatch) -> None:
    # Eval route 4 (BaseL): a 0.5 m deep hole whose floor the beams reached from 2-3 m away read
    # 0.38-0.40 m below its rims (the highest return per cell), under the old 0.42 m drop: the
    # scan called its floor ground and freed the remembered hole, and the robot drove into it.
    from semnav.selection import collision

    hole = (2.9, 4.5), (-0.8, 0.8)
    emap, fmap = maps(hole_scene(2.9, 0.5, 1.6, 0.8))
    assert emap.low_m is not None and np.nanmin(emap.low_m[box(emap, *hole)]) > -0.5  # its floor, seen
    assert fmap.hole_cells is not None
    found = fmap.hole_cells[box(emap, *hole)].mean()
    assert found > 0.6
    # With 0.42 the old rule found under half of it; the rule measured from the rim (the far wall's
    # foot, its lowest returns 0.46 m down, still counts) finds clearly less than with 0.3.
    monkeypatch.setattr(collision, "DROP_M", 0.42)
    _, before = maps(hole_scene(2.9, 0.5, 1.6, 0.8))
    assert before.hole_cells is not None and before.hole_cells[box(emap, *hole)].mean() < 0.9 * found


def test_a_remembered_hole_keeps_its_edges_and_its_floor() -> None:
    # The same BaseL run: each scan's returns at ground level in a hole's edge cells (its far
    # wall's top, its rims) freed a few; the next scan's edge went too, and 40 % of the hole was
    # gone in 6 s. Ground in a cell frees it only where the held cells beside it go as well, and a
    # return from a hole's floor frees nothing.
    far, ffar = maps(hole_scene(4.5, 0.5, 1.6, 0.8))
    assert ffar.hole_cells is not None
    mem1 = remember(ffar.hole_cells, far, ffar, Pose2D(0.0, 0.0, 0.0), None, 0.0)
    inside = box(far, (4.7, 5.9), (-0.6, 0.6))
    assert mem1.obstacle[inside].mean() > 0.5
    # 1.6 m on: the near rim at 2.9 m, the floor seen; this scan finds no hole cell of its own.
    near, fnear = maps(hole_scene(2.9, 0.5, 1.6, 0.8))
    mem2 = remember(None, near, fnear, Pose2D(1.6, 0.0, 0.0), mem1, 1.0)
    held = mem2.obstacle[box(near, (3.1, 4.3), (-0.6, 0.6))]
    assert held.mean() >= 0.9 * mem1.obstacle[inside].mean()


def add_block_rel(world: World, x_m: tuple[float, float], y_m: tuple[float, float], height_m: float) -> None:
    """A block `height_m` above the ground under it (world coordinates, arrays [y, x])."""
    r = world.resolution_m
    i0, i1 = (round(v / r) for v in y_m)
    j0, j1 = (round(v / r) for v in x_m)
    world.surface_m[i0:i1, j0:j1] = world.ground_m[i0:i1, j0:j1] + height_m
    world.cls[i0:i1, j0:j1] = SimClass.BUSH


def test_a_hole_stays_a_hole_inside_the_blind_ring() -> None:
    # Eval route 2 (holes mode): a 1.4 x 1.7 m hole found 3-8 m ahead passed into the blind ring
    # (2.85 m), no scan saw it there, the 3 s obstacle memory forgot it, and the robot turned into
    # it at 152 s. Found holes are remembered (collision.unknown.hole_memory_s), moved with odometry.
    first, fmap1 = maps(hole_scene(4.5, 0.7, 1.6, 0.8))  # the hole 4.5-6.1 m ahead
    assert fmap1.hole_cells is not None and fmap1.hole_cells[box(first, (4.5, 6.1), (-0.8, 0.8))].any()
    mem1 = remember(fmap1.hole_cells, first, fmap1, Pose2D(0.0, 0.0, 0.0), None, 0.0)
    # 3 m on, the hole lies 1.5-3.1 m ahead: its near part inside the blind ring.
    second, fmap2 = maps(hole_scene(1.5, 0.7, 1.6, 0.8))
    inside = box(second, (1.6, 2.6), (-0.6, 0.6))
    assert fmap2.hole is not None and not fmap2.hole[inside].any()  # this scan alone: no hole there
    for memory_s, kept in ((20.0, True), (2.0, False)):
        mem2 = remember(fmap2.hole_cells, second, fmap2, Pose2D(3.0, 0.0, 0.0), mem1, 3.0, memory_s)
        held = fmap2.with_remembered(mem2.obstacle)
        assert held.hole is not None and held.hole[inside].all() == kept
        assert held.hole_cells is not None and held.hole_cells[inside].any() == kept
    # Where a later scan returns from a remembered hole cell (a false hole, or a filled one), it is free.
    flat, fflat = maps(flat_world(60.0))
    mem3 = remember(None, flat, fflat, Pose2D(0.0, 0.0, 0.0), mem1, 1.0)
    was = mem1.obstacle[box(first, (4.5, 6.1), (-0.8, 0.8))]
    now = mem3.obstacle[box(flat, (4.5, 6.1), (-0.8, 0.8))]
    assert was.sum() > 50 and now.sum() < 0.5 * was.sum()  # between the rings no return comes
    assert not (mem3.obstacle & np.isfinite(flat.height_m)).any()


def test_remembered_holes_move_with_odometry_and_stay_whole() -> None:
    # A 1.2 m square hole remembered at odom (5, 1); the robot then turns 35 deg and moves: the
    # hole lands where odometry puts it, every cell of it held (no gaps left by the turn).
    emap, fmap = maps(flat_world(60.0))
    (x0, y0), r = emap.origin_m, emap.resolution_m
    xs = x0 + (np.arange(emap.shape[0]) + 0.5) * r
    ys = y0 + (np.arange(emap.shape[1]) + 0.5) * r
    bx, by = np.meshgrid(xs, ys, indexing="ij")
    square = (np.abs(bx - 5.0) < 0.6) & (np.abs(by - 1.0) < 0.6)
    blind = np.full(emap.shape, np.nan, np.float32)  # a later scan that sees none of it
    first = remember_holes(square, emap, blind, fmap.ground_m, Pose2D(0.0, 0.0, 0.0), None, 0.0, 20.0)
    pose = Pose2D(1.5, 0.5, np.radians(35.0))
    none = np.zeros(emap.shape, np.bool_)
    held = remember_holes(none, emap, blind, fmap.ground_m, pose, first, 1.0, 20.0).obstacle
    odom = pose.to_odom(np.stack([bx.ravel(), by.ravel()], -1)).reshape(*emap.shape, 2)
    expect = (np.abs(odom[..., 0] - 5.0) < 0.55) & (np.abs(odom[..., 1] - 1.0) < 0.55)
    outside = (np.abs(odom[..., 0] - 5.0) > 0.7) | (np.abs(odom[..., 1] - 1.0) > 0.7)
    assert expect.sum() > 100 and held[expect].all() and not held[outside].any()


@pytest.mark.parametrize("grade", [0.0, -0.08])
def test_the_ground_before_a_thick_hedge_is_no_hole(grade: float) -> None:
    # A guard, not route 5's case: there, bushes whose tops filled most of the 3 m window lifted
    # its median "ground" to them (hence GROUND_PERCENTILE 25), but this solid block gives no hole
    # with the median either (checked with 50); route 5's figures are in docs/EVAL.md.
    emap, fmap = maps(graded(scene(Block(4.0, 1.0, half_width_m=6.0, depth_m=2.5)), grade))
    assert fmap.hole is not None and fmap.hole_cells is not None
    assert not fmap.hole_cells.any() and not fmap.hole[box(emap, (0.0, 6.5), (-6.0, 6.0))].any()


def test_a_thinned_cloud_makes_no_holes() -> None:
    # A cloud thinned to 1,024 points (as the replay regression's recording, or a driver's voxel
    # filter) leaves lone returns with long gaps between them on every ray: before, 0 of 41
    # candidates were feasible on the flat pavement of tests/replay's scene.
    pts, _ = lidar_intake(scan_points(CFG, flat_world(60.0)), np.eye(4), IntakeSettings.from_config(CFG))
    thin = pts[np.random.default_rng(0).choice(len(pts), 1024, replace=False)]
    emap = build_elevation_map(thin, CFG.elevation, CFG.robot.height_m, CFG.lidar)
    fmap = footprint_max_map(emap, CFG.robot.footprint_m)
    assert fmap.hole is not None and not fmap.hole.any()


def test_a_remembered_hole_stays_put_while_the_robot_creeps() -> None:
    # The closed-loop hole test (and eval route 4): at 0.3 m/s, 0.03 m a scan (0.3 cells), the
    # old memory resampled its last grid each scan, rounded the motion away, and the hole moved
    # with the robot: its near rim 0.9 m on after 3 s, and the robot drove into it.
    import dataclasses

    far, ffar = maps(hole_scene(4.5, 0.7, 1.6, 0.8))
    assert ffar.hole_cells is not None
    mem = remember(ffar.hole_cells, far, ffar, Pose2D(0.0, 0.0, 0.0), None, 0.0)

    def odom_x(m, pose: Pose2D) -> tuple[float, float]:
        i, _ = np.nonzero(m.obstacle)
        x = far.origin_m[0] + (i + 0.5) * far.resolution_m + pose.x_m
        return float(np.percentile(x, 2)), float(np.percentile(x, 98))

    before = odom_x(mem, Pose2D(0.0, 0.0, 0.0))
    blank = dataclasses.replace(far, height_m=np.full(far.shape, np.nan, np.float32))  # no returns
    for k in range(1, 31):
        pose = Pose2D(0.03 * k, 0.0, 0.0)
        mem = remember(None, blank, ffar, pose, mem, 0.1 * k)
    after = odom_x(mem, pose)
    assert abs(after[0] - before[0]) <= 0.1 and abs(after[1] - before[1]) <= 0.1, (before, after)


def test_a_downhill_under_tree_canopies_is_no_hole() -> None:
    # Episode map-upper-bound_route3_rep0 of the eval: 15-17 m out on a 10 % downhill under trees, the
    # window's lowest returns were mostly canopies (the grazing rings on the slope are sparse), so
    # the ground around read 0.6 m where the slope lay at -1.7 m, and every footprint there was a
    # drop seen into: 300-450 false hole cells a scan, 61 recoveries and a stall. A drop is now
    # measured from the rim its beam passed over as well; the canopies lie above the beams.
    world = flat_world(60.0)
    x = (np.arange(world.ground_m.shape[1]) + 0.5) * world.resolution_m - ROBOT_XY[0]
    slope = np.where(x > 6.0, -0.1 * (x - 6.0), 0.0).astype(np.float32)[None, :]
    world.ground_m += slope
    world.surface_m += slope
    for dx in (12.5, 14.0, 15.5, 17.0, 18.5):
        for dy in np.arange(-7.0, 7.5, 1.75):
            add_tree(world, ROBOT_XY[0] + dx, ROBOT_XY[1] + dy + 0.5 * (dx % 3), 0.15, 1.0, 1.8, 1.2)
    emap, fmap = maps(world)
    far = box(emap, (12.0, 19.0), (-7.0, 7.0))
    assert emap.low_m is not None and fmap.hole is not None and fmap.hole_cells is not None
    lifted = fmap.ground_m[far] - np.nanmin(emap.low_m[far])
    assert np.nanmax(lifted) > 1.5  # the ground around reads above the slope, as on route 4
    # The old test, the ground around alone: drops seen into out there.
    low = cv2.erode(np.nan_to_num(emap.low_m, nan=np.inf), np.ones((fmap.kernel_cells,) * 2, np.uint8))
    with np.errstate(invalid="ignore"):
        old = (low < fmap.ground_m - DROP_M) & (fmap.z_max_m - low > DROP_M)
    assert old[far].sum() > 50
    assert not fmap.hole[far].any() and not fmap.hole_cells.any()
