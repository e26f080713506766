"""The evaluated systems: each a config preset (`key.path=value` overrides) plus an optional source.

==================  ==========================================================================
system              what changes against the full system
==================  ==========================================================================
sem-navae           nothing: NaVAE + semantic and goal scorers + async hysteresis + DWA
fixf                selection.policy=fixf (take the best at every generation step)
basel               the generator trained with the MUSE-VAE ELBO (semnav/assets/navae/basel)
nocol               the generator trained without L_col (semnav/assets/navae/nocol)
dwa                 planner.kind=dwa (the default planner: same as sem-navae, named for the table)
pure-pursuit        planner.kind=pure_pursuit
map-upper-bound     one candidate, the global Dijkstra path on the ground-truth semantic map,
                    inflated as Nav2's costmap (`inflated_map_grid`); perfect localisation
                    (odometry noise off, as AMCL on the known map), no slope filter, fixf;
                    same local planner (the paper's Nav2 row)
mapless-geometric   NaVAE candidates scored by the goal term only (no semantics; MTG-like)
straight-dwa        one straight candidate to the goal, no slope filter, goal term only: DWA
                    alone avoids what it meets
==================  ==========================================================================

A preset is applied on top of the user's config (`--config`, `--set`), so `--set
generator.kind=arcs` runs every NaVAE system on the arc fan instead (tests, no checkpoint).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage

from runtime.state import Observation
from semnav.config.loader import with_overrides
from semnav.config.schema import RootConfig
from semnav.data.labels import CostGrid, grid_dijkstra
from semnav.eval.routes import reference_grid
from semnav.geometry import Pose2D
from semnav.log import get_logger
from semnav.sim.classes import ClassTable
from semnav.sim.world import World

F64 = NDArray[np.float64]

# map-upper-bound's costmap inflation (Nav2's inflation layer): cells nearer a strict cell than the
# footprint's circumscribed radius (plus the grid's own half-diagonal, since a block is strict when
# any of its cells is) are lethal; beyond that an exponentially decaying cost keeps the path off
# obstacles it could only just clear, out to MAP_INFLATION_M. DWA cannot see holes, so the path's
# clearance is all that keeps the robot out of them.
MAP_INFLATION_M = 1.5  # inflation radius [m]
MAP_INFLATION_COST = 2.0  # node cost added at the lethal radius (a class cost of 2 at cost_weight 1)
MAP_INFLATION_DECAY = 3.0  # cost scaling factor [1/m]
_NO_SLOPE_FILTER = "collision.theta_max_deg=89.0"
_GOAL_ONLY = 'selection.scorers=[{"name": "goal", "weight": 1.0}]'


@dataclass(frozen=True)
class System:
    name: str
    overrides: tuple[str, ...] = ()
    # (cfg, world, goal_xy) -> candidate source; None = the configured generator (runtime.candidates)
    source: str | None = None
    checkpoint: str | None = None  # a generator checkpoint the system needs (checked up front)
    doc: str = ""

    def config(self, base: RootConfig) -> RootConfig:
        return with_overrides(base, self.overrides) if self.overrides else base


SYSTEMS: dict[str, System] = {
    s.name: s
    for s in (
        System("sem-navae", doc="the full system"),
        System("fixf", ("selection.policy=fixf",), doc="synchronous update, no hysteresis"),
        System(
            "basel",
            ("generator.checkpoint=semnav/assets/navae/basel",),
            checkpoint="semnav/assets/navae/basel",
            doc="MUSE-VAE loss",
        ),
        System(
            "nocol",
            ("generator.checkpoint=semnav/assets/navae/nocol",),
            checkpoint="semnav/assets/navae/nocol",
            doc="no collision loss",
        ),
        System("dwa", ("planner.kind=dwa",), doc="DWA local planner"),
        System("pure-pursuit", ("planner.kind=pure_pursuit",), doc="pure-pursuit local planner"),
        System(
            "map-upper-bound",
            (
                "selection.policy=fixf",
                _NO_SLOPE_FILTER,
                "segmentation.backend=flat",
                "sim.odometry.speed_noise=0.0",
                "sim.odometry.yaw_rate_noise_radps=0.0",
                "sim.odometry.yaw_drift_radps=0.0",
            ),
            source="map",
            doc="global Dijkstra on the ground-truth map (Nav2-like)",
        ),
        System(
            "mapless-geometric",
            (_GOAL_ONLY, "segmentation.backend=flat"),
            doc="NaVAE, collision + goal cost only (MTG-like)",
        ),
        System(
            "straight-dwa",
            ("selection.policy=fixf", _NO_SLOPE_FILTER, _GOAL_ONLY, "segmentation.backend=flat"),
            source="straight",
            doc="DWA straight to the goal",
        ),
    )
}

DEFAULT_SYSTEMS = tuple(SYSTEMS)


def parse_systems(text: str | None) -> list[System]:
    """'a,b' -> systems; None or 'all' -> every system. Unknown names: ValueError, one line."""
    if text is None or text.strip() == "all":
        return list(SYSTEMS.values())
    names = [n.strip() for n in text.split(",") if n.strip()]
    bad = [n for n in names if n not in SYSTEMS]
    if bad or not names:
        raise ValueError(f"unknown system(s) {', '.join(bad) or '(none given)'}; known: {', '.join(SYSTEMS)}")
    return [SYSTEMS[n] for n in names]


def missing_checkpoint(system: System, cfg: RootConfig, repo_root: Path) -> str | None:
    """The checkpoint path a NaVAE system needs and lacks, else None (arcs needs none)."""
    if cfg.generator.kind != "navae" or system.source is not None:
        return None
    ck = Path(cfg.generator.checkpoint)
    ck = ck if ck.is_absolute() else repo_root / ck
    return None if ck.exists() else str(ck)


# --------------------------------------------------------------------------------------------------
# Custom candidate sources
# --------------------------------------------------------------------------------------------------
def _spaced_ahead(path_xy: F64, n: int, step_m: float) -> F64:
    """(n, 2) points every `step_m` of arc length along `path_xy` (P, 2), held at its end."""
    seg = np.hypot(*np.diff(path_xy, axis=0).T) if len(path_xy) > 1 else np.zeros(0)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    q = np.minimum(step_m * np.arange(1, n + 1), s[-1])
    keep = np.r_[True, seg > 0] if len(seg) else np.ones(1, bool)
    if s[-1] <= 0:
        return np.repeat(path_xy[:1], n, axis=0)
    return np.stack(
        [np.interp(q, s[keep], path_xy[keep, 0]), np.interp(q, s[keep], path_xy[keep, 1])], axis=1
    )


class StraightSource:
    """One candidate: the straight line to the goal, N_w waypoints at the cruise speed."""

    name = "straight"

    def __init__(self, cfg: RootConfig):
        self.n = cfg.model.n_waypoints
        self.step_m = cfg.planner.cruise_speed_mps * cfg.model.waypoint_dt_s

    def __call__(self, obs: Observation, seed: int) -> tuple[F64, NDArray[np.bool_]]:
        assert obs.goal_polar is not None
        rho, theta = obs.goal_polar
        d = np.minimum(self.step_m * np.arange(1, self.n + 1), rho)
        traj = np.stack([d * math.cos(theta), d * math.sin(theta)], axis=1)
        return traj[None], np.ones(1, dtype=bool)


def inflated_map_grid(
    world: World, table: ClassTable, resolution_m: float, footprint_m: float, cost_weight: float
) -> CostGrid:
    """The map upper bound's costmap: `CostGrid` with a Nav2-like inflation layer.

    lethal radius r_l = the square footprint's half-diagonal (its circumscribed radius, where Nav2
    marks only the inscribed one) + the grid's half-diagonal; a cell at distance d from the nearest
    strict cell gets node cost inf for d <= r_l, else its node cost (1 + cost_weight x class cost)
    plus MAP_INFLATION_COST * exp(-MAP_INFLATION_DECAY * (d - r_l)) while d < MAP_INFLATION_M. So
    passages narrower than ~2 r_l (1.6 m) are closed to it.
    """
    grid = CostGrid.from_world(world, table, resolution_m, 0.0, cost_weight)  # strict cells inf
    lethal_m = math.sqrt(0.5) * (footprint_m + grid.resolution_m)
    d = ndimage.distance_transform_edt(~grid.strict) * grid.resolution_m  # (H, W) [m]
    extra = np.where(
        d < MAP_INFLATION_M, MAP_INFLATION_COST * np.exp(-MAP_INFLATION_DECAY * (d - lethal_m)), 0.0
    )
    return CostGrid(grid.resolution_m, np.where(d <= lethal_m, np.inf, grid.node_cost + extra), grid.strict)


class MapSource:
    """One candidate: the optimal path to the goal on the ground-truth semantic map, N_w waypoints.

    The cost-to-go from the goal is computed once (Dijkstra rooted at the goal on the inflated
    `labels.plan_resolution_m` grid, or, if the start cannot reach the goal there, on the reference
    grid, `semnav.eval.routes.reference_grid`, with a warning); each call follows the predecessor
    tree from the robot's cell. The odometry frame starts at the start pose
    (`Simulator.odom_origin`); with the preset's odometry noise off, world = start o odom exactly
    (the map-based system localises on its map, as AMCL would).
    """

    name = "map"

    def __init__(
        self, cfg: RootConfig, world: World, start: tuple[float, float, float], goal_xy: tuple[float, float]
    ):
        self.origin = Pose2D(*start)  # world pose of the odometry origin
        self.n = cfg.model.n_waypoints
        self.step_m = cfg.planner.cruise_speed_mps * cfg.model.waypoint_dt_s
        self.goal = np.asarray(goal_xy, np.float64)
        # A finer grid than the reference's, inflated Nav2-like (`inflated_map_grid`), so the path
        # it hands the local planner keeps the robot's body clear in any heading.
        lab = cfg.labels
        fine = inflated_map_grid(
            world, ClassTable(cfg.sim), lab.plan_resolution_m, cfg.robot.footprint_m, lab.cost_weight
        )
        if not self._plan_on(fine, start):  # start or goal inside the inflation, or no way through
            get_logger("eval").warning(
                "map-upper-bound: no path on the inflated grid; planning on the reference grid",
                start=[round(v, 2) for v in start[:2]],
                goal=[round(v, 2) for v in goal_xy],
            )
            self._plan_on(reference_grid(cfg, world), start)

    def _plan_on(self, grid: CostGrid, start: tuple[float, float, float]) -> bool:
        """Dijkstra from the goal on `grid`; whether the start can reach it there."""
        self.grid = grid
        gi, gj = grid.to_cell(self.goal)
        self.dist, self.pred = grid_dijkstra(grid.node_cost, (gi, gj), grid.resolution_m)
        si, sj = grid.to_cell(np.asarray(start[:2], np.float64))
        return bool(np.isfinite(self.dist[si, sj]))

    def path_from(self, xy: F64) -> F64:
        """(P, 2) world path from xy to the goal along the cost-to-go; the straight line if off-grid."""
        g = self.grid
        h, w = self.dist.shape
        i, j = g.to_cell(xy)
        i, j = int(np.clip(i, 0, h - 1)), int(np.clip(j, 0, w - 1))
        if not np.isfinite(self.dist[i, j]):
            # Inside the inflation: start from the nearest reachable cell within 2 m.
            r = max(1, round(2.0 / g.resolution_m))
            i0, j0 = max(0, i - r), max(0, j - r)
            win = self.dist[i0 : i + r + 1, j0 : j + r + 1]
            if not np.isfinite(win).any():
                return np.stack([xy, self.goal])
            yy, xx = np.mgrid[: win.shape[0], : win.shape[1]]
            d2 = np.where(np.isfinite(win), (yy + i0 - i) ** 2 + (xx + j0 - j) ** 2, np.inf)
            k = int(np.argmin(d2))
            i, j = i0 + k // win.shape[1], j0 + k % win.shape[1]
        flat = self.pred.ravel()
        cells = [i * w + j]
        while flat[cells[-1]] >= 0 and len(cells) < h * w:
            cells.append(int(flat[cells[-1]]))
        ci, cj = np.divmod(np.asarray(cells), w)
        pts = g.cell_xy(ci, cj)
        return np.concatenate([xy[None], pts[1:] if len(pts) > 1 else pts, self.goal[None]])

    def __call__(self, obs: Observation, seed: int) -> tuple[F64, NDArray[np.bool_]]:
        xy = self.origin.to_odom([obs.pose.x_m, obs.pose.y_m])  # robot in the world frame
        ahead = _spaced_ahead(self.path_from(xy), self.n, self.step_m)  # (T, 2) world
        ahead_odom = self.origin.to_base(ahead)
        return obs.pose.to_base(ahead_odom)[None], np.ones(1, dtype=bool)


Start = tuple[float, float, float]
Goal = tuple[float, float]
SOURCES: dict[str, Callable[[RootConfig, World, Start, Goal], object]] = {
    "straight": lambda cfg, world, start, goal: StraightSource(cfg),
    "map": lambda cfg, world, start, goal: MapSource(cfg, world, start, goal),
}


def build_source(system: System, cfg: RootConfig, world: World, start: Start, goal_xy: Goal) -> object | None:
    """The system's custom candidate source, or None for the configured generator."""
    return None if system.source is None else SOURCES[system.source](cfg, world, start, goal_xy)
