"""The recorded labels' check against the simulator's ground truth (semnav.replay.drive): its split of
the disagreement into what the drive's map knew and how right it was, on a small synthetic world."""

from __future__ import annotations

import math

import numpy as np

from semnav.config import RootConfig
from semnav.data.datagen import base_to_world
from semnav.data.labels import FutureLabeller, to_base
from semnav.data.recorded import UNSEEN, SavedLocalMap
from semnav.replay.drive import _endpoint_match, _KnownOnlyLabeller, _MapCheck
from semnav.sim.classes import ClassTable, SimClass
from semnav.sim.world import World, flat_world

POSE_TRUE = (25.0, 30.0, 0.0)  # world
POSE_ODOM = (3.0, -2.0, 0.4)  # the same pose in a rotated, shifted odometry frame


def _cross() -> World:
    """Grass with a paved cross: a walkway along x at y = 30 m, one along y at x = 36 m."""
    world = flat_world(60.0, surface=int(SimClass.GRASS))
    res = world.resolution_m
    world.cls[round(28.5 / res) : round(31.5 / res), :] = SimClass.PAVEMENT
    world.cls[:, round(34.5 / res) : round(37.5 / res)] = SimClass.PAVEMENT
    return world


def _local_map(world: World, known: callable | None = None) -> SavedLocalMap:  # type: ignore[valid-type]
    """The world as a drive's local map in the odometry frame (0.2 m cells): the true class of
    every cell, or only where `known(world_xy)` says the drive saw it."""
    res, n = 0.2, 400
    origin = (POSE_ODOM[0] - 40.0, POSE_ODOM[1] - 40.0)
    blank = SavedLocalMap(
        origin, res, np.zeros((n, n), np.uint8), np.zeros((n, n), bool), np.zeros((n, n), bool)
    )
    ii, jj = np.mgrid[0:n, 0:n]
    xy_w = base_to_world(to_base(blank.cell_xy(ii, jj), POSE_ODOM), POSE_TRUE)
    inside = world.cell_index(xy_w)[2]
    seen = inside if known is None else inside & known(xy_w)
    cls = np.where(seen, world.class_at(xy_w), UNSEEN).astype(np.uint8)
    return SavedLocalMap(origin, res, cls, seen, np.zeros((n, n), bool))


def _gt(cfg: RootConfig, world: World, table: ClassTable) -> np.ndarray:
    lab = FutureLabeller(world, table, cfg.labels, cfg.robot, cfg.model.n_waypoints, cfg.model.waypoint_dt_s)
    return to_base(lab.futures(POSE_TRUE, 1.0), POSE_TRUE)


def test_a_map_that_knew_everything_gives_the_ground_truths_labels(cfg: RootConfig) -> None:
    world, table = _cross(), ClassTable(cfg.sim)
    gt = _gt(cfg, world, table)
    assert len(gt) >= 3  # ahead, left and right along the cross (and the grass between)
    local = _local_map(world)
    ko = to_base(_KnownOnlyLabeller(cfg, world, table).futures(local, POSE_TRUE, POSE_ODOM, 1.0), POSE_TRUE)
    assert ko.shape == gt.shape
    order = lambda f: f[np.lexsort(f[:, -1].T)]  # noqa: E731 (ties of a symmetric world in any order)
    assert np.abs(order(ko) - order(gt)).max() < 1e-6
    check = _MapCheck(cfg, world, table, list(table.names))
    check.add(local, POSE_ODOM, POSE_TRUE)
    m = check.summary()
    assert m is not None
    assert m["known_share"] == 1.0 and m["classified_share"] == 1.0 and m["class_accuracy"] == 1.0
    assert m["off_world_share"] == 0.0 and m["class_recall"]["pavement"]["recall"] == 1.0


def test_what_the_drive_never_saw_is_coverage_not_labelling_error(cfg: RootConfig) -> None:
    """A drive that never saw the world past x = 32 m: the ground truth restricted to what it knew
    loses the cross's far branches (coverage), while labels that match that restricted truth have
    no labelling error against it."""
    world, table = _cross(), ClassTable(cfg.sim)
    gt = _gt(cfg, world, table)
    local = _local_map(world, known=lambda xy: xy[..., 0] < 32.0)
    ko_w = _KnownOnlyLabeller(cfg, world, table).futures(local, POSE_TRUE, POSE_ODOM, 1.0)
    assert len(ko_w) >= 1 and (ko_w[..., 0] < 32.0).all()  # it plans on known cells only
    ko = to_base(ko_w, POSE_TRUE)
    recall, _ = _endpoint_match(gt, ko, 1.5)  # (precision too < 1: new frontiers at the unseen edge)
    assert recall is not None and recall < 1.0  # the far branches are lost to coverage
    assert _endpoint_match(ko, ko, 1.5) == (1.0, 1.0)
    check = _MapCheck(cfg, world, table, list(table.names))
    check.add(local, POSE_ODOM, POSE_TRUE)
    m = check.summary()
    assert m is not None and m["class_accuracy"] == 1.0  # what it saw it saw right
    known_disc = math.acos(7.0 / 15.0) / math.pi - 7.0 * math.sqrt(15.0**2 - 7.0**2) / (math.pi * 15.0**2)
    assert abs(m["known_share"] - (1.0 - known_disc)) < 0.02  # the disc's cap past x = 32 m unseen


def test_a_wrong_class_is_counted_in_the_confusion(cfg: RootConfig) -> None:
    world, table = _cross(), ClassTable(cfg.sim)
    local = _local_map(world)
    cls = local.classes.copy()
    cls[cls == SimClass.PAVEMENT] = SimClass.DIRT  # a drive that saw the walkways as dirt
    wrong = SavedLocalMap(local.origin_m, local.resolution_m, cls, local.lidar, local.obstacle)
    check = _MapCheck(cfg, world, table, list(table.names))
    check.add(wrong, POSE_ODOM, POSE_TRUE)
    m = check.summary()
    assert m is not None and m["class_recall"]["pavement"]["recall"] == 0.0
    assert m["top_confusions"][0]["true"] == "pavement" and m["top_confusions"][0]["recorded"] == "dirt"
    assert 0.0 < m["class_accuracy"] < 1.0
