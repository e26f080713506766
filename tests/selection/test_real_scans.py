"""Perception on single scans laid out like real sensors (issue 20): an HDL-64E at 1.73 m, an OS1-64
at 1.30 m and the default OS1-64 mount at 0.85 m, simulated with the drivers' habits (organised
clouds with zeros for no return, returns from the robot's own body).

"Through" a wall: a candidate whose centre line enters the wall's footprint on the ground (the
wall's rectangle). "Clear" of it: one whose centre line stays more than half the robot's footprint
plus 0.2 m from that rectangle.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from semnav.geometry import transform_points3
from semnav.lidar_intake import IntakeSettings, lidar_intake
from semnav.selection.collision import (
    REASON_HOLE,
    REASON_SLOPE,
    collision_filter,
    footprint_max_map,
    infeasible_summary,
)
from semnav.selection.elevation import build_elevation_map

from .real_scans import (
    LAYOUTS,
    Block,
    candidates,
    driver_cloud,
    filter_scan,
    hole_scene,
    layout_config,
    scan_points,
    scene,
    through,
)

#: The collision filter as before issue 20: no face rule, no blind-ring ground, no least support.
BEFORE = ["collision.face_min_m=1000", "collision.blind_ring_level=false"]


@functools.cache
def _scan(layout: str, block: Block | None) -> np.ndarray:
    return scan_points(layout_config(layout), scene(block))


@pytest.mark.parametrize("layout", list(LAYOUTS))
@pytest.mark.parametrize("height_m", [0.6, 1.0])
@pytest.mark.parametrize("ahead_m", [2.5, 3.0, 4.0, 5.0])
def test_a_wall_first_seen_near_blocks_the_paths_through_it(
    layout: str, height_m: float, ahead_m: float
) -> None:
    cfg = layout_config(layout)
    trajs = candidates(cfg)
    block = Block(ahead_m, height_m)
    res = filter_scan(cfg, _scan(layout, block), trajs)
    thr = through(trajs, block.rect())
    clear = ~through(trajs, block.rect(), cfg.robot.footprint_m / 2 + 0.2)
    assert thr.sum() >= 100  # a 4 m wide wall ahead: most of the fan goes through it
    assert (~res.feasible[thr]).mean() >= 0.95
    assert res.feasible[clear].all()  # the paths that turn away before it stay open


@pytest.mark.parametrize(
    ("layout", "ahead_m", "height_m"),
    [("hdl64_1.73m", 3.0, 1.0), ("os1_1.30m", 3.0, 1.0), ("hdl64_1.73m", 2.5, 0.6)],
)
def test_before_the_fix_those_walls_passed(layout: str, ahead_m: float, height_m: float) -> None:
    """The tester's finding, reproduced: measured from the robot's cell over the unseen ring, a
    1 m wall 3 m ahead of a high LiDAR (or 0.6 m, 2.5 m ahead) leaves the paths through it feasible."""
    cfg = layout_config(layout, BEFORE)
    trajs = candidates(cfg)
    block = Block(ahead_m, height_m)
    pts = _scan(layout, block)
    emap = build_elevation_map(pts, cfg.elevation, cfg.robot.height_m)  # no support
    res = collision_filter(trajs, footprint_max_map(emap, cfg.robot.footprint_m), cfg.collision)
    assert res.feasible[through(trajs, block.rect())].mean() > 0.9


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_flat_road_and_a_15cm_curb_keep_their_candidates(layout: str) -> None:
    cfg = layout_config(layout)
    trajs = candidates(cfg)
    flat = filter_scan(cfg, _scan(layout, None), trajs)
    assert flat.feasible.all()  # 200 of 200
    curb = filter_scan(cfg, _scan(layout, Block(3.0, 0.15, half_width_m=9.0)), trajs)
    assert curb.feasible.all()  # 200 of 200: a 15 cm step climbs atan(0.15 / 0.9) = 9.5 deg


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_a_ramp_seen_from_3m_keeps_its_candidates(layout: str) -> None:
    """A 10 deg ramp starting 3 m ahead (its foot seen or not, no face) stays feasible."""
    cfg = layout_config(layout)
    world = scene(None)
    x = (np.arange(world.surface_m.shape[1]) + 0.5) * world.resolution_m
    z = (np.clip(x - 23.0, 0.0, None) * np.tan(np.radians(10.0))).astype(np.float32)
    world.surface_m[:] = z[None, :]
    world.ground_m[:] = z[None, :]
    res = filter_scan(cfg, scan_points(cfg, world), candidates(cfg))
    assert res.feasible.all()


@pytest.mark.parametrize("layout", list(LAYOUTS))
@pytest.mark.parametrize("block", [None, Block(3.0, 1.0)])
def test_zeros_and_nan_for_no_return_give_the_same_feasible_set(layout: str, block: Block | None) -> None:
    """An Ouster-style organised cloud in the sensor frame, no-return rows exact zeros, against the
    same rows as NaN and against the returns alone."""
    cfg = layout_config(layout)
    trajs = candidates(cfg)
    T = np.asarray(cfg.lidar.T_base_lidar)
    settings = IntakeSettings.from_config(cfg)
    zeros = driver_cloud(cfg, scene(block))
    none = (zeros[:, :3] == 0).all(axis=1)
    assert none.sum() > 1000  # the sky and beyond max range
    nan = zeros.copy()
    nan[none, :3] = np.nan

    def feasible(cloud: np.ndarray) -> np.ndarray:
        pts, _ = lidar_intake(cloud, T, settings)
        emap = build_elevation_map(pts, cfg.elevation, cfg.robot.height_m, cfg.lidar)
        return collision_filter(trajs, footprint_max_map(emap, cfg.robot.footprint_m), cfg.collision).feasible

    a, b, c = feasible(zeros), feasible(nan), feasible(zeros[~none])
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    _, rep = lidar_intake(zeros, T, settings)
    assert rep.n_zero == none.sum() and rep.n_kept == (~none).sum()


def test_zeros_without_the_intake_block_everything_on_the_default_mount() -> None:
    """Why the intake drops them: moved into the base frame, the zeros sit at the sensor, 0.85 m
    up under the robot, and every candidate's first footprint climbs onto them."""
    cfg = layout_config("os1_0.85m")
    trajs = candidates(cfg)
    pts = transform_points3(driver_cloud(cfg, scene(None)), np.asarray(cfg.lidar.T_base_lidar))
    emap = build_elevation_map(pts, cfg.elevation, cfg.robot.height_m, cfg.lidar)
    res = collision_filter(trajs, footprint_max_map(emap, cfg.robot.footprint_m), cfg.collision)
    assert not res.feasible.any()


@pytest.mark.parametrize("layout", list(LAYOUTS))
@pytest.mark.parametrize("n_body", [1, 3, 5])
def test_stray_body_returns_do_not_block_turns(layout: str, n_body: int) -> None:
    """1-5 returns ~1 m high at (1.3, -1.0) m, outside the body box (the tester's vehicle): with the
    plain max they close the sharpest right turns; with the least support they do not."""
    cfg = layout_config(layout, [f"sim.lidar_body_returns={n_body}", "sim.lidar_body_point_m=[1.3,-1.0,1.0]"])
    trajs = candidates(cfg)
    pts, rep = lidar_intake(scan_points(cfg, scene(None)), np.eye(4), IntakeSettings.from_config(cfg))
    assert rep.n_body == 0  # outside the crop box: only the support can help
    plain = build_elevation_map(pts, cfg.elevation, cfg.robot.height_m)
    blocked = ~collision_filter(
        trajs, footprint_max_map(plain, cfg.robot.footprint_m), cfg.collision
    ).feasible
    assert blocked.sum() >= 5 and (trajs[blocked, -1, 1] < 0).all()  # right turns
    supported = build_elevation_map(pts, cfg.elevation, cfg.robot.height_m, cfg.lidar)
    res = collision_filter(trajs, footprint_max_map(supported, cfg.robot.footprint_m), cfg.collision)
    assert res.feasible.all()
    assert supported.n_unsupported >= 1


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_body_returns_inside_the_body_box_are_cropped(layout: str) -> None:
    cfg = layout_config(layout, ["sim.lidar_body_returns=5"])  # around (0.4, -0.35, 0.75) m
    pts, rep = lidar_intake(scan_points(cfg, scene(None)), np.eye(4), IntakeSettings.from_config(cfg))
    assert rep.n_body == 5
    near = np.hypot(pts[:, 0] - 0.4, pts[:, 1] + 0.35) < 0.2
    assert not near.any()


@pytest.mark.parametrize("layout", list(LAYOUTS))
@pytest.mark.parametrize("ahead_m", [8.0, 12.0])
def test_a_thin_pole_far_ahead_still_blocks_with_the_support(layout: str, ahead_m: float) -> None:
    """The least support falls with range: a 10 cm pole 8 or 12 m ahead (a column or two of
    returns) counts."""
    cfg = layout_config(layout)
    trajs = candidates(cfg)
    pole = Block(ahead_m, 1.0, half_width_m=0.05, depth_m=0.1)
    res = filter_scan(cfg, scan_points(cfg, scene(pole)), trajs)
    thr = through(trajs, pole.rect(), 0.3)  # the pole well inside the 0.9 m footprint
    assert thr.sum() >= 3 and not res.feasible[thr].any()


def test_the_infeasible_summary_names_the_step_from_unseen_ground() -> None:
    cfg = layout_config("hdl64_1.73m")
    block = Block(3.0, 1.0, half_width_m=9.0)  # across the whole fan
    trajs = candidates(cfg)
    trajs = trajs[through(trajs, block.rect())]  # the few that turn back before it left out
    res = filter_scan(cfg, scan_points(cfg, scene(block)), trajs)
    assert not res.feasible.any()
    summary = infeasible_summary(res)
    assert summary["step_from_unseen_ground"] == len(trajs)
    assert summary["slope"] == summary["unknown_policy"] == summary["bad_waypoint"] == 0


HOLES = ["collision.unknown.mode=holes"]


@pytest.mark.parametrize("layout", list(LAYOUTS))
@pytest.mark.parametrize("ahead_m", [5.0, 6.0])
def test_holes_from_the_lidar_alone(layout: str, ahead_m: float) -> None:
    """unknown.mode holes: a 1.5 m deep, 1.5 m long ditch 5-6 m ahead (past every layout's blind
    ring) closes the paths that take the robot over it (centre line at least half a footprint
    inside it); the paths clear of it stay open."""
    cfg = layout_config(layout, HOLES)
    trajs = candidates(cfg)
    res = filter_scan(cfg, scan_points(cfg, hole_scene(ahead_m)), trajs)
    over = through(trajs, (ahead_m + 0.45, ahead_m + 1.05, -1.55, 1.55))
    clear = ~through(trajs, (ahead_m, ahead_m + 1.5, -2.0, 2.0), cfg.robot.footprint_m / 2 + 0.2)
    assert over.sum() >= 40 and (~res.feasible[over]).mean() >= 0.95
    assert res.feasible[clear].all()
    # Closed as holes, or (HDL-64, 5 m) as the climb up the ditch's far wall, which it sees.
    assert np.isin(res.reason[~res.feasible], [REASON_HOLE, REASON_SLOPE]).all()
    assert (res.reason[over] == REASON_HOLE).mean() >= 0.5
    # unknown.mode free (the default until holes) lets most of them through (all but the
    # HDL-64's far-wall climbs).
    free_cfg = layout_config(layout, ["collision.unknown.mode=free"])
    free = filter_scan(free_cfg, scan_points(cfg, hole_scene(ahead_m)), trajs)
    assert free.feasible[over].mean() >= 0.25


@pytest.mark.parametrize("layout", list(LAYOUTS))
def test_holes_mode_keeps_road_curb_and_the_shadow_behind_a_wall(layout: str) -> None:
    cfg = layout_config(layout, HOLES)
    trajs = candidates(cfg)
    assert filter_scan(cfg, _scan(layout, None), trajs).feasible.all()
    assert filter_scan(cfg, scan_points(cfg, scene(Block(4.0, 0.15, half_width_m=9.0))), trajs).feasible.all()
    wall = Block(4.0, 1.0)
    res = filter_scan(cfg, _scan(layout, wall), trajs)
    clear = ~through(trajs, wall.rect(), cfg.robot.footprint_m / 2 + 0.2)
    assert res.feasible[clear].all()  # its shadow is no hole
