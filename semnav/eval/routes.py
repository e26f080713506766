"""Held-out evaluation routes: procedural worlds, start/goal pairs and their reference paths.

A route is a world (profile `unseen` by default, seeds offset from training so no world is
shared with `semnav datagen`), a start pose and a goal on preferred cells, and the reference path:
the optimal (Dijkstra, 8-connected) path on the ground-truth semantic map, with edge cost
length x (1 + labels.cost_weight x class cost), strict cells inflated by labels.inflation_m
(`semnav.data.labels.CostGrid`, the same planner that makes the training labels). A route is kept
only if its reference path is 120-240 m long. Everything is a pure function of (config, profile,
seed, index).

Route sets (`semnav eval --route-set`, `ROUTE_SETS`): ``default`` keeps every such route (the
protocol of docs/EVAL.md); ``walkway`` keeps only routes whose reference path lies at least 90 %
on preferred cells (by length, the reference's own EPT), the routes where a walkway leads to the
goal and the question is whether the robot keeps to it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from semnav.config.schema import RootConfig, SimConfig
from semnav.data.labels import CostGrid, pick_route_ends, plan_route
from semnav.eval.metrics import executed_path_traversability, path_length
from semnav.sim.classes import ClassTable
from semnav.sim.world import World
from semnav.sim.worldgen import generate_world

F64 = NDArray[np.float64]

#: Evaluation world seeds start here; training worlds use small seeds (datagen --seed 0.. --worlds N).
EVAL_SEED_OFFSET = 1_000_000
ROUTE_LENGTH_M = (120.0, 240.0)
#: Route set -> the least share of the reference path on preferred cells (None: any).
ROUTE_SETS: dict[str, float | None] = {"default": None, "walkway": 0.9}


@dataclass(frozen=True)
class Route:
    name: str
    profile: str
    world_seed: int
    world_size_m: float | None
    start: tuple[float, float, float]  # x [m], y [m], yaw [rad] in the world frame
    goal_xy: tuple[float, float]
    reference: F64 = field(repr=False)  # (P, 2) world [m]
    reference_ept: float = float("nan")  # the reference path's share on preferred cells (its EPT)

    @property
    def reference_length_m(self) -> float:
        return path_length(self.reference)

    def to_json(self) -> dict[str, object]:
        return {
            "name": self.name,
            "profile": self.profile,
            "world_seed": self.world_seed,
            "world_size_m": self.world_size_m,
            "start": [round(v, 3) for v in self.start],
            "goal_xy": [round(v, 3) for v in self.goal_xy],
            "reference_length_m": round(self.reference_length_m, 2),
            "reference_ept": round(self.reference_ept, 4),
        }


def reference_grid(cfg: RootConfig, world: World) -> CostGrid:
    """The ground-truth planning grid of a world (class costs from `sim.classes`)."""
    lab = cfg.labels
    return CostGrid.from_world(
        world, ClassTable(cfg.sim), lab.route_resolution_m, lab.inflation_m, lab.cost_weight
    )


def reference_path(
    cfg: RootConfig, world: World, start_xy: F64, goal_xy: F64, grid: CostGrid | None = None
) -> F64 | None:
    """Optimal path (P, 2) [m] from start to goal on the ground-truth map; None if unreachable."""
    g = grid or reference_grid(cfg, world)
    path = plan_route(g, np.asarray(start_xy, np.float64), np.asarray(goal_xy, np.float64))
    if path is None:
        return None
    path = path.copy()
    path[0], path[-1] = start_xy, goal_xy  # the grid path runs between cell centres
    return path


@lru_cache(maxsize=4)
def _cached_world(sim_json: str, profile: str, seed: int, size_m: float | None) -> World:
    return generate_world(SimConfig.model_validate_json(sim_json), profile, seed, size_m=size_m)


def cached_world(sim: SimConfig, profile: str, seed: int, size_m: float | None = None) -> World:
    """`generate_world` memoised per process (a 300 m world takes seconds to build); the odometry
    noise, which does not shape the world, is left out of the key."""
    return _cached_world(sim.model_dump_json(exclude={"odometry"}), profile, seed, size_m)


def load_world(cfg: RootConfig, route: Route) -> World:
    return cached_world(cfg.sim, route.profile, route.world_seed, route.world_size_m)


def make_routes(
    cfg: RootConfig,
    n_routes: int,
    profile: str = "unseen",
    seed: int = 0,
    length_m: tuple[float, float] = ROUTE_LENGTH_M,
    world_size_m: float | None = None,
    routes_per_world: int = 1,
    max_tries: int = 40,
    edge_margin_m: float = 10.0,
    route_set: str = "default",
) -> list[Route]:
    """`n_routes` routes, `routes_per_world` per world; world k has seed EVAL_SEED_OFFSET + seed*1000 + k.

    `route_set` (`ROUTE_SETS`): ``walkway`` keeps only routes whose reference is at least 90 % on
    preferred cells (the default set's draws, the others skipped)."""
    if route_set not in ROUTE_SETS:
        raise ValueError(f"route set {route_set!r}: expected one of {sorted(ROUTE_SETS)}")
    min_pref = ROUTE_SETS[route_set]
    if n_routes < 1:
        raise ValueError(f"need at least one route, got {n_routes}")
    lo, hi = length_m
    if not 0 < lo <= hi:
        raise ValueError(f"route length range needs 0 < low <= high, got {length_m}")
    cfg.sim.world_profile(profile)  # unknown profile -> one-line error
    table = ClassTable(cfg.sim)
    routes: list[Route] = []
    w = 0
    while len(routes) < n_routes:
        wseed = EVAL_SEED_OFFSET + seed * 1000 + w
        world = cached_world(cfg.sim, profile, wseed, world_size_m)
        grid = reference_grid(cfg, world)
        rng = np.random.default_rng([seed, w])
        got = 0
        for _ in range(max_tries):
            if got >= routes_per_world or len(routes) >= n_routes:
                break
            # Straight-line distance somewhat below the path length (paths wind).
            ends = pick_route_ends(world, table, grid, rng, (0.6 * lo, hi))
            if ends is None:
                break
            a, b = ends
            sx, sy = world.size_m
            m = min(edge_margin_m, 0.1 * min(sx, sy))
            if min(a[0], a[1], b[0], b[1], sx - a[0], sy - a[1], sx - b[0], sy - b[1]) < m:
                continue  # leaving the world is a collision: keep the ends off the edge
            ref = reference_path(cfg, world, a, b, grid)
            if ref is None or not lo <= path_length(ref) <= hi:
                continue
            ept = executed_path_traversability(ref, world, table)
            if min_pref is not None and ept < min_pref:
                continue
            ahead = ref[min(len(ref) - 1, 6)] - ref[0]  # initial heading along the reference
            yaw = math.atan2(ahead[1], ahead[0])
            routes.append(
                Route(
                    name=f"{profile}-{wseed}-{got}",
                    profile=profile,
                    world_seed=wseed,
                    world_size_m=world_size_m,
                    start=(float(a[0]), float(a[1]), yaw),
                    goal_xy=(float(b[0]), float(b[1])),
                    reference=ref,
                    reference_ept=ept,
                )
            )
            got += 1
        w += 1
        if w > 10 * n_routes + 10:
            raise RuntimeError(
                f"found only {len(routes)} of {n_routes} routes of {lo:g}-{hi:g} m in profile {profile!r}"
                + ("" if min_pref is None else f" with {min_pref:.0%} of the reference on preferred cells")
            )
    return routes
