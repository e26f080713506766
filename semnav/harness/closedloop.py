"""Closed-loop episodes under the simulated clock: the runtime tasks driving the simulated robot.

`run_episode` is what the closed-loop tests, `semnav eval` and the replay-free parts of the dry
run share: it builds the runtime with the configured segmenter and candidate source, puts the
simulator in as one more task, and runs the discrete-event scheduler until the goal is reached,
the robot collides, or the time runs out.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from runtime.assembly import Runtime
from runtime.candidates import CandidateSource, make_source
from runtime.clock import SimClock
from runtime.simulated import SimScheduler
from semnav.config.schema import RootConfig
from semnav.geometry import Pose2D
from semnav.harness.simworld import SimWorldTask
from semnav.perception.factory import build_segmenter
from semnav.perception.oracle import OracleSegmenter
from semnav.perception.segmenter import Segmenter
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
    # World pose of the odometry frame's origin (the start pose): plans and generated waypoints are
    # in the odometry frame; `to_world` maps them with it (ignoring the drift, as the robot does).
    odom_origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    goal_xy: tuple[float, float] = (0.0, 0.0)
    collision_with: str | None = None  # what the (latest) collision was with: a class, "person", "world edge"
    reevaluation_switches: int = 0  # of `switches`, those the re-evaluation made (Sec. III-B.4)

    def to_world(self, xy_odom: np.ndarray) -> np.ndarray:
        """(..., 2) odometry-frame points -> world frame."""
        return Pose2D(*self.odom_origin).to_odom(xy_odom)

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


def reader_lidar_range_m(cfg: RootConfig) -> float:
    """The farthest any task reads a LiDAR return: the elevation map's far corner or the cloud
    crop of NaVAE's input, plus a margin. The simulated LiDAR casts no farther."""
    e = cfg.elevation
    corner = math.hypot(e.x_min_m + e.length_m, 0.5 * e.width_m)
    return min(cfg.lidar.max_range_m, max(corner, cfg.labels.cloud_max_range_m) + 1.0)


class ClosedLoop:
    """The runtime tasks and the simulated robot under one discrete-event scheduler.

    `run(dt)` advances simulated time; between calls a test may inject faults (deliver bad
    messages, freeze a task by raising its modelled latency) and look at the board. `result()`
    summarises the episode. `run_episode` is the one-call form used by evaluation.
    """

    def __init__(
        self,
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
        lazy_sensors: bool = True,
        keep_candidates: bool = False,
        record_commands: bool = False,
        camera_scale: float = 1.0,
        stall_s: float | None = None,
        route_xy: Sequence[tuple[float, float]] | None = None,
    ):
        self.cfg = cfg
        self.clock = SimClock()
        seg = segmenter or build_segmenter(cfg.segmentation, cfg.sim)
        src = source or make_source(cfg)
        self.rt = Runtime(cfg, self.clock, seg, src, seed=seed)
        self.ep = SimEpisode(cfg, world, start, goal_xy, seed=seed, lidar_range_m=reader_lidar_range_m(cfg))
        # Lazy sensors (the default): render a sensor only as often as a task reads it. The
        # observation task takes the latest cloud at its rate, segmentation the latest image at
        # its rate; the sim task runs first at each tick, so a frame rendered at t is the one the
        # reader snapshots at t, stamped t: the tasks see what they would see from the real sensor
        # rates, minus the frames no task reads. `lazy_sensors=False` renders at the real rates
        # (`rates.inputs`), and `sensor_hz` overrides either (e.g. to exercise dropped frames).
        real = {"lidar": cfg.rates.inputs.lidar.rate_hz, "camera": cfg.rates.inputs.camera.rate_hz}
        hz = (
            {
                "lidar": min(real["lidar"], cfg.rates.tasks.observation_hz),
                "camera": min(real["camera"], cfg.rates.tasks.segmentation_hz),
            }
            if lazy_sensors
            else real
        )
        hz.update(sensor_hz or {})
        route_odom = None
        if route_xy is not None:  # world -> odometry frame; the last point is the goal itself
            pts = Pose2D(*self.ep.sim.odom_origin()).to_base(np.asarray(route_xy, np.float64)[:-1])
            route_odom = (*((float(a), float(b)) for a, b in pts), self.ep.goal_odom)
        self.sim_task = SimWorldTask(
            self.ep,
            self.rt.board,
            self.rt.deliver,
            physics_hz=cfg.rates.tasks.planner_hz,
            lidar_hz=hz["lidar"],
            camera_hz=hz["camera"],
            odom_hz=cfg.rates.inputs.odom.rate_hz,
            stop=self._stop,
            timeout_s=timeout_s,
            faults=faults,
            record_commands=record_commands,
            # The oracle reads only the class image: no RGB shading (evaluation speed).
            camera_rgb=not isinstance(seg, OracleSegmenter),
            camera_scale=camera_scale,
            gps_hz=cfg.rates.inputs.gps.rate_hz if cfg.sim.odometry.gps else None,
            stall_s=stall_s,
            route_odom=route_odom,
        )
        self.sched = SimScheduler(
            [self.sim_task, *self.rt.tasks], clock=self.clock, latency_mode=cfg.latency.mode
        )
        self.rt.scheduler_status = self.sched.status
        self.keep_candidates = keep_candidates
        self.plans: list[np.ndarray] = []
        self.gen_wps: list[np.ndarray] = []
        self._seen_plan = 0
        self._seen_cands = 0
        self._closed = False

    def _stop(self, reason: str) -> None:
        self.sched.request_stop(reason)

    @property
    def stop_reason(self) -> str | None:
        return self.sched.stop_reason

    @property
    def commands(self) -> np.ndarray:
        """(N, 3) t, v, w of every command the simulated robot applied (with `record_commands`)."""
        return np.asarray(self.sim_task.applied, dtype=np.float64).reshape(-1, 3)

    def run(self, duration_s: float, step_s: float = 1.0) -> str | None:
        """Advance up to `duration_s` simulated seconds; stops early on goal, collision or timeout."""
        end = self.clock.now() + duration_s
        while self.sched.stop_reason is None and self.clock.now() < end - 1e-9:
            self.sched.run(min(step_s, end - self.clock.now()))
            self._collect()
        return self.sched.stop_reason

    def run_to_end(self) -> str:
        while self.sched.stop_reason is None:
            self.run(60.0)
        return self.sched.stop_reason or "stopped"

    def _collect(self) -> None:
        ps = self.rt.board["plan"].latest()
        if ps is not None and ps.seq != self._seen_plan and ps.value is not None:
            self._seen_plan = ps.seq
            if not self.plans or not np.array_equal(self.plans[-1], ps.value.waypoints_odom):
                self.plans.append(ps.value.waypoints_odom.copy())
        cs = self.rt.board["candidates"].latest()
        if self.keep_candidates and cs is not None and cs.seq != self._seen_cands:
            self._seen_cands = cs.seq
            self.gen_wps.append(cs.value.trajs_odom.reshape(-1, 2).copy())

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.sched.shutdown()

    def result(self) -> EpisodeResult:
        self.close()
        reason = self.sched.stop_reason or "stopped"
        gs = self.rt.board["goal_state"].value
        rt, ep = self.rt, self.ep
        return EpisodeResult(
            reached=reason == "goal reached" and gs is not None and gs.reached,
            reason=reason,
            time_s=self.clock.now(),
            distance_to_goal_m=ep.distance_to_goal_m,
            path_length_m=ep.log.path_length_m,
            collisions=ep.log.collisions,
            recoveries=rt.generator.recoveries,
            switches=rt.switches,
            commands=rt.control.commands,
            path=ep.executed_path(),
            plans=self.plans,
            generated_waypoints=self.gen_wps,
            status=rt.collect_status(self.clock.now()),
            odom_origin=ep.sim.odom_origin(),
            goal_xy=ep.goal_xy,
            collision_with=ep.sim.collision_with,
            reevaluation_switches=rt.reevaluation.switches if rt.reevaluation else 0,
        )


def run_episode(
    cfg: RootConfig,
    world: World,
    start: tuple[float, float, float],
    goal_xy: tuple[float, float],
    **options: Any,
) -> EpisodeResult:
    """One closed-loop episode to its end (goal reached, collision, timeout or stalled).

    `options` are `ClosedLoop`'s: timeout_s, seed, segmenter, source, faults, sensor_hz,
    lazy_sensors (default True: each sensor rendered at its reader's rate, see `ClosedLoop`),
    keep_candidates, record_commands, camera_scale (< 1 renders the simulated camera at that
    fraction of its resolution and upsamples it: cheaper, and the runtime still sees the
    configured camera), stall_s (stop once the robot has stayed within 2 m of an anchor this
    long; None = never), route_xy (a route to the goal, world frame, sent with the goal).
    """
    loop = ClosedLoop(cfg, world, start, goal_xy, **options)
    loop.run_to_end()
    return loop.result()
