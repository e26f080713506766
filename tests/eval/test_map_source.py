"""The map upper bound's costmap and path: the Nav2-like inflation keeps the body clear of holes."""

from __future__ import annotations

import math

import numpy as np

from semnav.config import load_config
from semnav.eval.systems import (
    MAP_INFLATION_COST,
    MAP_INFLATION_DECAY,
    MAP_INFLATION_M,
    MapSource,
    inflated_map_grid,
)
from semnav.sim.classes import ClassTable, SimClass
from tests.runtime.scenes import flat_world, paint


def test_inflation_is_lethal_within_the_circumscribed_radius_and_decays_beyond() -> None:
    cfg = load_config()
    world = flat_world(20.0, 20.0, SimClass.PAVEMENT)
    paint(world, 10.0, 10.2, 10.0, 10.2, SimClass.HOLE)  # one 0.2 m block
    grid = inflated_map_grid(world, ClassTable(cfg.sim), 0.2, cfg.robot.footprint_m, cfg.labels.cost_weight)
    i, j = grid.to_cell(np.array([10.1, 10.1]))
    row = grid.node_cost[i, j:]  # east of the hole, one 0.2 m cell per step
    d = np.arange(row.size) * 0.2
    lethal = 0.7778  # the 0.9 m footprint's half-diagonal plus the 0.2 m grid's: sqrt(0.5) * 1.1
    assert cfg.robot.footprint_m == 0.9
    assert np.all(np.isinf(row[d <= lethal])) and np.all(np.isfinite(row[d > lethal]))
    # Pinned beyond the row's 0.2 m steps: a diagonal cell at 0.72 m is lethal (half the footprint
    # plus 0.2 m, or the half-diagonal alone, would leave it free), and the cell at 0.8 m costs
    # pavement's 1 plus the decay from the lethal radius.
    assert np.isinf(grid.node_cost[i + 2, j + 3])
    assert math.isclose(
        row[4], 1.0 + MAP_INFLATION_COST * math.exp(-MAP_INFLATION_DECAY * (0.8 - lethal)), rel_tol=1e-3
    )
    soft = row[(d > lethal) & (d < MAP_INFLATION_M)]
    assert soft.size >= 3 and np.all(np.diff(soft) < 0) and soft[0] > 2.0  # decaying, above plain ground
    assert np.all(row[d >= MAP_INFLATION_M + 0.2] == 1.0)  # pavement's node cost, no inflation


def test_path_past_a_hole_keeps_the_footprint_clear_in_any_heading() -> None:
    cfg = load_config()
    world = flat_world(30.0, 20.0, SimClass.PAVEMENT)
    # A hole beside the straight line: its edge 0.5 m from it, closer than the half-diagonal.
    paint(world, 14.0, 16.0, 10.5, 13.0, SimClass.HOLE)
    src = MapSource(cfg, world, (3.0, 10.0, 0.0), (27.0, 10.0))
    path = src.path_from(np.array([3.0, 10.0]))
    hy, hx = np.nonzero(world.cls == int(SimClass.HOLE))
    cells = (np.stack([hx, hy], axis=1) + 0.5) * world.resolution_m
    clearance = np.min(np.linalg.norm(path[:, None, :] - cells[None], axis=2))
    # Beyond the footprint's half-diagonal (0.64 m, the most any heading reaches) with room to
    # spare: the decaying cost takes the path most of the way out to the inflation radius. Half the
    # footprint plus a 0.2 m margin, as before, passed at 0.71 m; this asks for more than 1 m.
    assert clearance > 1.0 > math.sqrt(0.5) * cfg.robot.footprint_m
    assert np.linalg.norm(path[-1] - [27.0, 10.0]) < 1e-9
