"""Closed-loop episodes under the simulated clock: the runtime tasks driving the simulated robot.

`run_episode` is what the closed-loop tests, `semnav eval` and the replay-free parts of the dry
run share: it builds the runtime with the configured segmenter and candidate source, puts the
simulator in as one more task, and runs the discrete-event scheduler until the goal is reached,
the robot collides, or the time runs out.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from runtime.assembly import Runtime
from runtime.candidates import CandidateSource, make_source
from runtime.clock import SimClock
from runtime.simulated import SimScheduler
from runtime.tasks.simworld import SimWorldTask
from semnav.config.schema import RootConfig
from semnav.perception.segmenter import Segmenter, build_segmenter
from semnav.sim.classes import ClassTable
from semnav.sim.episode import SimEpisode
from semnav.sim.world import World


@dataclass
class EpisodeResult:
    reached: bool
    reason: str
    time_s: float
    distance_to_goal_m: float
    path_length_m: float
    collisions: int
    recoveries: int
    switches: int
    commands: int
    path: np.ndarray  # (N, 3) t, x, y world
    plans: list[np.ndarray] = field(default_factory=list)  # every plan switched to, (T, 2) odom
    generated_waypoints: list[np.ndarray] = field(default_factory=list)  # (K*T, 2) odom, per step
    status: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        return {
            "reached": self.reached,
            "reason": self.reason,
            "distance_to_goal_m": round(self.distance_to_goal_m, 3),
            "time_s": round(self.time_s, 2),
            "path_length_m": round(self.path_length_m, 2),
            "recoveries": self.recoveries,
            "switches": self.switches,
            "collisions": self.collisions,
            "commands": self.commands,
        }


def run_episode(
    cfg: RootConfig,
    world: World,
    start: tuple[float, float, float],
    goal_xy: tuple[float, float],
    timeout_s: float = 300.0,
    seed: int = 0,
    segmenter: Segmenter | None = None,
    source: CandidateSource | None = None,
    faults: dict[str, Any] | None = None,
    sensor_hz: dict[str, float] | None = None,
    keep_candidates: bool = False,
) -> EpisodeResult:
    clock = SimClock()
    seg = segmenter or build_segmenter(cfg.segmentation, ClassTable(cfg.sim))
    src = source or make_source(cfg)
    rt = Runtime(cfg, clock, seg, src, seed=seed)
    ep = SimEpisode(cfg, world, start, goal_xy, seed=seed)
    # Render a sensor only as often as a task reads it: the observation task takes the latest cloud
    # at its rate, segmentation the latest image at its rate. The sim task runs first at each tick,
    # so a frame rendered at t is the one the reader snapshots at t. `sensor_hz` overrides this
    # (e.g. the real sensor rates, to exercise dropped frames).
    hz = {
        "lidar": min(cfg.rates.inputs.lidar.rate_hz, cfg.rates.tasks.observation_hz),
        "camera": min(cfg.rates.inputs.camera.rate_hz, cfg.rates.tasks.segmentation_hz),
        **(sensor_hz or {}),
    }
    sched: SimScheduler
    sim_task = SimWorldTask(
        ep,
        rt.board,
        rt.deliver,
        physics_hz=cfg.rates.tasks.planner_hz,
        lidar_hz=hz["lidar"],
        camera_hz=hz["camera"],
        odom_hz=cfg.rates.inputs.odom.rate_hz,
        stop=lambda r: sched.request_stop(r),
        timeout_s=timeout_s,
        faults=faults,
    )
    sched = SimScheduler([sim_task, *rt.tasks], clock=clock, latency_mode=cfg.latency.mode)
    rt.scheduler_status = sched.status
    plans: list[np.ndarray] = []
    gen_wps: list[np.ndarray] = []
    seen_plan = 0
    seen_cands = 0
    step_s = 1.0
    while sched.stop_reason is None:
        sched.run(step_s)
        ps = rt.board["plan"].latest()
        if ps is not None and ps.seq != seen_plan:
            seen_plan = ps.seq
            if not plans or not np.array_equal(plans[-1], ps.value.waypoints_odom):
                plans.append(ps.value.waypoints_odom.copy())
        cs = rt.board["candidates"].latest()
        if keep_candidates and cs is not None and cs.seq != seen_cands:
            seen_cands = cs.seq
            gen_wps.append(cs.value.trajs_odom.reshape(-1, 2).copy())
    reason = sched.stop_reason or "stopped"
    sched.shutdown()
    gs = rt.board["goal_state"].value
    return EpisodeResult(
        reached=reason == "goal reached" and gs is not None and gs.reached,
        reason=reason,
        time_s=clock.now(),
        distance_to_goal_m=ep.distance_to_goal_m,
        path_length_m=ep.log.path_length_m,
        collisions=ep.log.collisions,
        recoveries=rt.generator.recoveries,
        switches=rt.switches,
        commands=rt.control.commands,
        path=ep.executed_path(),
        plans=plans,
        generated_waypoints=gen_wps,
        status=rt.collect_status(clock.now()),
    )
