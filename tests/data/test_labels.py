from __future__ import annotations

import math

import numpy as np

from semnav.config import RootConfig
from semnav.data.labels import (
    CostGrid,
    FutureLabeller,
    backtrack,
    diverse_subset,
    grid_dijkstra,
    time_parametrize,
)
from semnav.sim.classes import ClassTable, SimClass
from semnav.sim.world import flat_world


def _maze(cfg: RootConfig):
    world = flat_world(40.0, surface=int(SimClass.GRASS))
    res = world.resolution_m
    # A wall across x = 25 m with a 3 m gap at y in [26, 29], and a paved corridor through the gap.
    j = round(25.0 / res)
    world.cls[:, j : j + 4] = SimClass.WALL
    world.cls[round(26 / res) : round(29 / res), j : j + 4] = SimClass.PAVEMENT
    world.cls[round(26 / res) : round(29 / res), :] = np.where(
        world.cls[round(26 / res) : round(29 / res), :] == SimClass.GRASS,
        SimClass.PAVEMENT,
        world.cls[round(26 / res) : round(29 / res), :],
    )
    return world


def test_dijkstra_paths_avoid_strict_cells(cfg: RootConfig) -> None:
    world = _maze(cfg)
    table = ClassTable(cfg.sim)
    lab = FutureLabeller(world, table, cfg.labels, cfg.robot, 12, 1.0)
    pose = (18.0, 20.0, 0.0)
    fut = lab.futures(pose, 1.0)
    assert len(fut) >= 2
    # Dense check of every path of the Dijkstra tree to the frontier: no strict cell, even inflated.
    g = lab.grid
    ci, cj = g.to_cell(np.array(pose[:2]))
    dist, pred = grid_dijkstra(g.node_cost, (ci, cj), g.resolution_m)
    reach = np.flatnonzero(np.isfinite(dist.ravel()))
    for end in reach[:: max(1, reach.size // 200)]:
        path = backtrack(pred, int(end))
        pi, pj = np.divmod(path, g.node_cost.shape[1])
        assert not g.strict[pi, pj].any()
    # The resampled futures never touch a strict world cell.
    cls = world.class_at(fut.reshape(-1, 2))
    assert not table.strict[cls].any()
    # Futures that cross x = 25 go through the gap.
    crossing = fut[(fut[..., 0] > 25.0) & (fut[..., 0] < 25.4)]
    assert ((crossing[:, 1] > 26.0) & (crossing[:, 1] < 29.0)).all()


def test_diversity_filter() -> None:
    ends = np.array([[0.0, 0.0], [0.3, 0.0], [1.0, 0.0], [1.2, 0.2], [3.0, 3.0], [3.0, 3.4]])
    assert diverse_subset(ends, 0.5, cap=10) == [0, 2, 4]
    assert diverse_subset(ends, 0.5, cap=2) == [0, 2]
    assert diverse_subset(ends, 0.1, cap=10) == [0, 1, 2, 3, 4, 5]
    assert diverse_subset(np.zeros((0, 2)), 0.5, cap=3) == []


def test_time_parametrize_is_realistic() -> None:
    line = np.stack([np.linspace(0, 30, 301), np.zeros(301)], axis=1)
    wp = time_parametrize(
        line, v0_mps=0.0, v_max_mps=1.2, a_max_mps2=0.5, a_lat_mps2=0.5, dt_s=1.0, n_waypoints=12
    )
    v = np.diff(np.concatenate([[[0.0, 0.0]], wp]), axis=0)[:, 0]
    assert (v <= 1.2 + 1e-6).all()
    assert (np.abs(np.diff(np.concatenate([[0.0], v]))) <= 0.5 + 0.05).all()
    assert v[-1] == np.float64(v[-1]) and abs(v[-1] - 1.2) < 1e-6
    # A quarter circle of radius 2 m: speed limited to sqrt(a_lat * r) = 1 m/s.
    th = np.linspace(0, math.pi / 2, 200)
    arc = np.stack([2 * np.sin(th), 2 - 2 * np.cos(th)], axis=1)
    arc = np.concatenate([arc, arc[-1] + np.stack([np.zeros(100), np.linspace(0.05, 10, 100)], axis=1)])
    wp = time_parametrize(arc, 1.0, 2.0, 0.5, 0.5, 1.0, 12)
    speeds = np.hypot(*np.diff(np.concatenate([[[0.0, 0.0]], wp]), axis=0).T)
    assert speeds[:2].max() <= 1.05
    # A short path: the robot stops at its end.
    short = line[:31]
    wp = time_parametrize(short, 1.0, 1.2, 0.5, 0.5, 1.0, 12)
    np.testing.assert_allclose(wp[-1], short[-1], atol=1e-6)


def test_cost_grid_inflates_strict(cfg: RootConfig) -> None:
    world = flat_world(10.0)
    world.cls[50, 50] = SimClass.HOLE
    g = CostGrid.from_world(world, ClassTable(cfg.sim), 0.2, 0.5, 1.0)
    blocked = ~np.isfinite(g.node_cost)
    assert blocked[25, 25] and blocked[25, 27] and not blocked[25, 29]
