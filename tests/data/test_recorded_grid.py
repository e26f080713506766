"""The planning grid of a recorded drive's map (semnav.data.recorded.DriveMap.cost_grid): what the
drive never saw is not entered, but the specks between a far scan's returns are not unknown, and
the unknown is not inflated like an obstacle."""

from __future__ import annotations

import numpy as np

from semnav.config import RootConfig
from semnav.data.recorded import DriveMap, sim_class_meaning
from semnav.sim.classes import SimClass


def _map(cfg: RootConfig, returns: np.ndarray, grass: bool = True) -> DriveMap:
    m = sim_class_meaning(cfg)
    h, w = returns.shape
    votes = np.zeros((h, w, len(m.cost)), np.uint16)
    if grass:
        votes[..., SimClass.GRASS] = (returns > 0).astype(np.uint16)
    step, flat = np.zeros((h, w), np.uint16), np.zeros((h, w), np.uint16)
    return DriveMap((0.0, 0.0), 0.2, returns.astype(np.int32), step, flat, votes, m, "test")


def test_specks_between_returns_are_known(cfg: RootConfig) -> None:
    """Open ground seen with a return in two cells of three (as a scan's rings far out): the
    holes cost like the ground around them, instead of blocking it (they were strict, and their
    inflation closed all of it)."""
    returns = np.ones((60, 60), np.int32)
    returns[::3, ::3] = 0  # a hole every 0.6 m
    grid, _ = _map(cfg, returns, grass=False).cost_grid(cfg, unseen_cost=2.0)
    inner = grid.node_cost[5:-5, 5:-5]
    assert np.isfinite(inner).all()
    assert np.allclose(inner, 1.0 + cfg.labels.cost_weight * 2.0)  # LiDAR-only: the unseen cost


def test_the_unknown_is_not_entered_nor_inflated(cfg: RootConfig) -> None:
    """A wide region nothing reached is not entered, but the ground beside it is (an obstacle's
    inflation would close `labels.inflation_m` of it)."""
    returns = np.ones((60, 60), np.int32)
    returns[:, 30:] = 0  # x >= 6 m: never seen
    grid, _ = _map(cfg, returns).cost_grid(cfg, unseen_cost=2.0)
    assert np.isinf(grid.node_cost[:, 32:]).all()
    assert np.isfinite(grid.node_cost[5:-5, 28:30]).all()  # the seen cells next to it
    assert grid.strict[:, 32:].all()  # a robot inside an inflation does not leave through it
    wall = returns.copy()
    wall[:, 30:] = 1
    m = _map(cfg, wall)
    m.votes[:, 30:, :] = 0
    m.votes[:, 30:, SimClass.WALL] = 1  # a wall there instead: inflated
    grid, _ = m.cost_grid(cfg, unseen_cost=2.0)
    n_infl = round(cfg.labels.inflation_m / 0.2)
    assert np.isinf(grid.node_cost[5:-5, 30 - n_infl : 30]).all()


def test_a_step_the_camera_later_saw_clear_is_no_obstacle(cfg: RootConfig) -> None:
    """Cells where the scans saw a step: kept where no view saw their ground, or where the views saw
    a wall; cleared where views saw pavement there (a person walked by)."""
    m = _map(cfg, np.ones((10, 30), np.int32), grass=False)
    m.step_votes[:, :] = 3  # every cell: three scans in detail saw a step, one saw flat
    m.flat_votes[:, :] = 1
    m.votes[:, 10:20, SimClass.WALL] = 4
    m.votes[:, 20:, SimClass.PAVEMENT] = 2
    m.votes[:, 20:, SimClass.PERSON] = 1
    assert m.obstacle[:, :20].all()  # unseen by the camera, or a wall
    assert not m.obstacle[:, 20:].any()  # pavement, unhidden, in most views
