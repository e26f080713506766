"""One evaluation episode: a system on a route with a seed, its metrics, and what the plots need.

`run_job` is what the worker processes run. It builds the system's config and candidate source,
wraps the source to record every generated candidate set (all K x T waypoints, before any filter)
with the odometry pose it was generated at, runs `semnav.harness.closedloop.run_episode`, and puts the
generated waypoints into the world frame for NTR (`odom_to_world`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from runtime.state import Observation
from semnav.config.loader import with_overrides
from semnav.config.schema import RootConfig
from semnav.eval import STALL_S
from semnav.eval.metrics import episode_metrics
from semnav.eval.routes import Route, load_world
from semnav.eval.systems import System, build_source
from semnav.geometry import Pose2D, wrap_angle
from semnav.sim.classes import ClassTable
from semnav.sim.simulator import odom_origin_for

F64 = NDArray[np.float64]


def switch_rates(switches: int, reevaluation_switches: int, path_length_m: float) -> dict[str, float | int]:
    """Plan switches per 100 m driven, all and the re-evaluation's (issue 25: how well a plan holds);
    NaN for a path under 1 m."""
    per = 100.0 / path_length_m if path_length_m >= 1.0 else float("nan")
    return {
        "reeval_switches": int(reevaluation_switches),
        "switches_per_100m": switches * per,
        "reeval_switches_per_100m": reevaluation_switches * per,
    }


class RecordingSource:
    """A candidate source that keeps (stamp, odom pose, (K, T, 2) base-frame trajectories) per call."""

    def __init__(self, inner: Any):
        self.inner = inner
        self.name = inner.name
        self.calls: list[tuple[float, Pose2D, F64]] = []

    def __call__(self, obs: Observation, seed: int) -> tuple[F64, NDArray[np.bool_]]:
        trajs, flags = self.inner(obs, seed)
        self.calls.append((float(obs.stamp), obs.pose, np.asarray(trajs, np.float64).copy()))
        return trajs, flags


def odom_to_world(
    calls: list[tuple[float, Pose2D, F64]],
    path_txy: F64,
    start: tuple[float, float, float],
    min_move_m: float = 0.5,
) -> list[F64]:
    """Each recorded candidate set (K, T, 2) placed in the world frame.

    The odometry frame starts at the start pose (`Simulator.odom_origin`) and drifts from the world
    frame after (semnav.sim.episode). The true position at a stamp comes from the executed path;
    the true heading is the odometry heading minus the yaw offset odom - world, which is
    -start_yaw at t = 0 and is re-estimated between consecutive generator steps as the angle
    between the odometry displacement and the true displacement (when both exceed `min_move_m`),
    interpolated in time. Until the runtime reports world-frame candidates this is the best the
    episode result allows; the error is the drift within one 2 s generator period.
    """
    if not calls:
        return []
    t = path_txy[:, 0]
    stamps = np.array([c[0] for c in calls])
    wx = np.interp(stamps, t, path_txy[:, 1])
    wy = np.interp(stamps, t, path_txy[:, 2])
    st, so = [0.0], [-float(start[2])]
    for k in range(1, len(calls)):
        p0, p1 = calls[k - 1][1], calls[k][1]
        do = np.array([p1.x_m - p0.x_m, p1.y_m - p0.y_m])
        dw = np.array([wx[k] - wx[k - 1], wy[k] - wy[k - 1]])
        if np.hypot(*do) > min_move_m and np.hypot(*dw) > min_move_m:
            st.append(0.5 * (stamps[k - 1] + stamps[k]))
            o = math.atan2(do[1], do[0]) - math.atan2(dw[1], dw[0])
            so.append(so[-1] + float(wrap_angle(o - so[-1])))  # unwrapped against the last one
    out = []
    for k, (stamp, pose, trajs) in enumerate(calls):
        yaw = float(wrap_angle(pose.yaw_rad - float(np.interp(stamp, st, so))))
        out.append(Pose2D(float(wx[k]), float(wy[k]), yaw).to_odom(trajs))
    return out


@dataclass
class EpisodeRecord:
    system: str
    route: str
    route_index: int
    repeat: int
    seed: int
    metrics: dict[str, Any]
    reason: str
    wall_s: float
    path: F64 = field(repr=False)  # (N, 3) t, x, y world, decimated for plots
    candidates_world: list[F64] = field(default_factory=list, repr=False)  # a few steps for plots
    candidate_stamps: list[float] = field(default_factory=list)  # [s] sim time of each of those
    error: str | None = None
    same_as: str | None = None  # a copy of this system's episode (identical configuration)

    def row(self) -> dict[str, Any]:
        return {
            "system": self.system,
            "route": self.route,
            "repeat": self.repeat,
            "seed": self.seed,
            "reason": self.reason,
            "wall_s": None if self.same_as else round(self.wall_s, 2),  # a copy took no time
            **self.metrics,
            **({"error": self.error} if self.error else {}),
            **({"same_as": self.same_as} if self.same_as else {}),
        }


def episode_timeout_s(route: Route, cfg: RootConfig, factor: float = 4.0, floor_s: float = 60.0) -> float:
    """A route's time budget: `factor` x its reference time at the cruise speed, at least `floor_s`."""
    return max(floor_s, factor * route.reference_length_m / cfg.planner.cruise_speed_mps)


#: The simulated camera renders its class image at half resolution (nearest-upsampled to the
#: configured 640x480): the oracle's cost image then has 2x2-pixel blocks, well below the scale of
#: the projected waypoints' footprint, at a quarter of the rendering cost.
EVAL_CAMERA_SCALE = 0.5
EVAL_SETS = ("sim.odometry.gps=true",)


def run_job(
    base_cfg: RootConfig,
    system: System,
    route: Route,
    route_index: int,
    repeat: int,
    seed: int,
    timeout_s: float | None = None,
    keep_candidate_steps: int = 6,
    stall_s: float | None = STALL_S,
) -> EpisodeRecord:
    """Run one episode and compute its metrics (see semnav.eval.metrics)."""
    from runtime.candidates import make_source
    from semnav.harness.closedloop import run_episode

    # Routes of 120-240 m need an absolute fix, as the paper's robot had GPS-RTK: the goal goes in
    # as latitude/longitude and is re-anchored at every fix, so odometry drift does not move it.
    cfg = with_overrides(system.config(base_cfg), EVAL_SETS)
    world = load_world(cfg, route)
    table = ClassTable(cfg.sim)
    inner = build_source(system, cfg, world, odom_origin_for(route.start), route.goal_xy) or make_source(cfg)
    src = RecordingSource(inner)
    t0 = time.perf_counter()
    res = run_episode(
        cfg,
        world,
        route.start,
        route.goal_xy,
        timeout_s=timeout_s or episode_timeout_s(route, cfg),
        seed=seed,
        source=src,  # type: ignore[arg-type]
        camera_scale=EVAL_CAMERA_SCALE,
        stall_s=stall_s,
    )
    wall = time.perf_counter() - t0
    cands = odom_to_world(src.calls, res.path, odom_origin_for(route.start))
    wps = np.concatenate([c.reshape(-1, 2) for c in cands]) if cands else np.zeros((0, 2))
    m = episode_metrics(
        res.path,
        route.goal_xy,
        route.reference,
        world,
        table,
        wps,
        res.recoveries,
        res.collisions,
        res.reason,
        reference_speed_mps=cfg.planner.cruise_speed_mps,
    )
    step = max(1, len(res.path) // 2000)
    picks = (
        np.unique(np.linspace(0, len(cands) - 1, min(keep_candidate_steps, len(cands))).astype(int))
        if cands
        else []
    )
    return EpisodeRecord(
        system=system.name,
        route=route.name,
        route_index=route_index,
        repeat=repeat,
        seed=seed,
        metrics=m.as_dict()
        | {"switches": res.switches, "generator_steps": len(cands), "collision_with": res.collision_with}
        | switch_rates(res.switches, res.reevaluation_switches, m.path_length_m)
        | {
            "ept_reference": route.reference_ept,
            "ept_rel": m.ept / route.reference_ept if route.reference_ept > 0 else math.nan,
        },
        reason=res.reason,
        wall_s=wall,
        path=np.concatenate([res.path[::step], res.path[-1:]]),
        candidates_world=[cands[i].astype(np.float32) for i in picks],
        candidate_stamps=[src.calls[i][0] for i in picks],
    )
