"""Assemble the runtime: the slot board, the tasks in their order, and the input/command plumbing.

`Runtime` is what `semnav run`, the dry run, replay, evaluation and the closed-loop tests share.
The caller picks the scheduler: `RealtimeScheduler(rt.tasks)` on the robot, `SimScheduler(...)`
everywhere time is simulated.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from drivers.base import CommandSink, OutputSink
from drivers.rejections import InputCounters
from runtime.candidates import CandidateSource
from runtime.clock import Clock
from runtime.state import CandidateSet, CostImage, PoseHistory, make_board
from runtime.task import Task
from runtime.tasks.control import ControlTask
from runtime.tasks.generator import GeneratorTask
from runtime.tasks.observation import ObservationTask
from runtime.tasks.reevaluation import ReevaluationTask
from runtime.tasks.segmentation import SegmentationTask
from runtime.tasks.status import StatusTask
from semnav import messages as m
from semnav.config.schema import RootConfig
from semnav.frames import InputChecks, TransformTable
from semnav.geometry import Pose2D, any_finite_row
from semnav.perception.segmenter import Segmenter


def _usable_cloud(cloud: m.PointCloud) -> m.PointCloud:
    """The codec's checks, plus: a cloud without a single finite point is no observation."""
    cloud = m.validate_cloud(cloud)
    p = cloud.points
    if p.shape[0] == 0:
        raise m.MessageError("empty", "cloud has no points")
    if not any_finite_row(p, 3):
        raise m.MessageError("nan", f"none of the {p.shape[0]} points is finite")
    return cloud


VALIDATORS: dict[str, Callable[[Any], Any]] = {
    "lidar": _usable_cloud,
    "camera": m.validate_image,
    "odom": m.validate_odometry,
    "goal": m.validate_goal,
    "gps": m.validate_gps,
    "gps_goal": m.validate_gps_goal,
}


class OutputsTask(Task):
    """Low-rate outputs for tools: the plan, the candidate set and the cost image."""

    name = "outputs"

    def __init__(self, rate_hz: float, board: Any, sink: OutputSink, max_cost: float):
        super().__init__(rate_hz=rate_hz)
        self.board, self.sink, self.max_cost = board, sink, max_cost
        self._seen: dict[str, int] = {}

    def _new(self, name: str) -> Any:
        s = self.board[name].latest()
        if s is None or self._seen.get(name) == s.seq:
            return None
        self._seen[name] = s.seq
        return s.value

    def step(self, now: float) -> None:
        plan = self._new("plan")
        if plan is not None:
            self.sink.publish_plan(plan.waypoints_odom, now)
        cands: CandidateSet | None = self._new("candidates")
        if cands is not None and cands.trajs_base is not None:
            self.sink.publish_candidates(cands.trajs_base, cands.feasible, cands.cost, cands.best, now)
        cimg: CostImage | None = self._new("cost_image")
        if cimg is not None:
            self.sink.publish_cost_image(cimg.cost, self.max_cost, now)


class Runtime:
    def __init__(
        self,
        cfg: RootConfig,
        clock: Clock,
        segmenter: Segmenter,
        source: CandidateSource,
        command_sink: CommandSink | None = None,
        output_sink: OutputSink | None = None,
        seed: int = 0,
    ):
        self.cfg = cfg
        self.clock = clock
        self.board = make_board(cfg, clock)
        self.counters = InputCounters(now=clock.now, source="runtime")
        self.frames = TransformTable.from_config(cfg)
        self.checks = InputChecks(cfg, clock, self.frames)  # frames, stamps, magnitudes (RELIABILITY #16)
        self.segmenter = segmenter
        self.poses = PoseHistory(maxlen=max(10, int(2.0 * cfg.rates.inputs.odom.rate_hz)))  # 2 s
        self.observation = ObservationTask(cfg, self.board, seed=seed, poses=self.poses, frames=self.frames)
        self.segmentation = SegmentationTask(cfg, self.board, segmenter, poses=self.poses)
        self.generator = GeneratorTask(cfg, self.board, source, seed=seed)
        self.control = ControlTask(cfg, self.board, command_sink)
        tasks: list[Task] = [self.observation, self.segmentation, self.generator]
        self.reevaluation: ReevaluationTask | None = None
        if cfg.selection.policy == "async":
            self.reevaluation = ReevaluationTask(cfg, self.board)
            tasks.append(self.reevaluation)
        tasks.append(self.control)
        if output_sink is not None:
            max_cost = max(c.cost for c in cfg.segmentation.classes)
            tasks.append(OutputsTask(cfg.rates.tasks.outputs_hz, self.board, output_sink, max_cost))
        self.status_task = StatusTask(cfg.rates.tasks.status_hz, self.board, self.collect_status)
        tasks.append(self.status_task)
        self.tasks = tasks
        self.command_sink = command_sink
        self.scheduler_status: Callable[[], dict[str, Any]] = dict
        self.driver_stats: Callable[[], dict[str, Any]] = dict

    # ---- inputs ------------------------------------------------------------------------------
    def _checked(self, name: str, msg: Any) -> Any:
        """The structural validator, then the frame, stamp and magnitude checks; MessageError."""
        try:
            check = VALIDATORS.get(name)
            if check is not None:
                msg = check(msg)
            return self.checks.check(name, msg)
        except m.MessageError:
            raise
        except Exception as err:  # a validator must never take the runtime down
            raise m.MessageError("malformed", repr(err)) from None

    def deliver(self, name: str, msg: Any) -> None:
        """Validate and write one input (on the loop thread). Bad input is counted, never raised."""
        try:
            msg = self._checked(name, msg)
        except m.MessageError as err:
            self.counters.rejected(name, err)
            return
        if name not in self.board:
            self.counters.rejected(name, m.MessageError("unknown", f"no input named {name!r}"))
            return
        self.counters.received(name)
        self.board[name].write(msg)
        if name == "odom":
            self.poses.append(msg.stamp_s, Pose2D(msg.x_m, msg.y_m, msg.yaw_rad))

    # ---- control -----------------------------------------------------------------------------
    def set_prompts(self, request: Any) -> list[str]:
        """Validate and swap the segmentation classes/costs (and template) atomically; [] when accepted.

        `request` is what `prompts()` returns, `{"classes": [{name, cost}...], "template"?: str}`,
        or the class list alone. It is judged by the config's own validator with the new classes
        in the running config (`semnav.config.with_prompt_set`), so a live update refuses what
        `semnav config check` refuses; the segmenter may refuse too (e.g. a prompt too long for the
        text encoder). Refused: the running set stays and the reasons come back, one per line.
        """
        from semnav.config import ConfigError, with_prompt_set

        if isinstance(request, dict):
            unknown = sorted(set(request) - {"classes", "template"})
            if unknown or "classes" not in request:
                return [
                    f'payload: expected {{"classes": [...], "template"?: str}} (got keys {sorted(request)})'
                ]
            classes, template = request["classes"], request.get("template")
        else:
            classes, template = request, None
        try:
            seg = with_prompt_set(self.cfg, classes, template).segmentation
        except ConfigError as err:
            return list(err.lines)
        upd = self.segmenter.update_classes(seg.classes, seg.prompt_template)
        return [] if upd.accepted else list(upd.errors)

    def prompts(self) -> dict[str, Any]:
        ps = self.segmenter.prompts
        return {
            "classes": [{"name": n, "cost": c} for n, c in zip(ps.names, ps.costs, strict=True)],
            "template": ps.template,
        }

    def set_goal(self, goal: Any) -> list[str]:
        """Deliver a goal; [] when accepted, else the reason (also counted)."""
        name = "gps_goal" if isinstance(goal, m.GpsGoal) else "goal"
        try:
            goal = self._checked(name, goal)
        except m.MessageError as err:
            self.counters.rejected(name, err)
            return [str(err)]
        self.counters.received(name)
        self.board[name].write(goal)
        return []

    # ---- status ------------------------------------------------------------------------------
    def collect_status(self, now: float) -> dict[str, Any]:
        plan = self.board["plan"].value
        gs = self.board["goal_state"].value
        return {
            "time_s": round(now, 3),
            "mode": self.control.mode,
            "stop_reason": self.control.gate.active_reason,
            # RELIABILITY #1: a stale camera degrades (geometric costs only, reduced speed)
            "operation": "degraded" if self.control.degraded else "normal",
            "degraded_reason": self.control.degraded,
            "policy": self.cfg.selection.policy,
            "planner": self.cfg.planner.kind,
            "segmenter": self.segmentation.backend,
            "generator": self.generator.source.name,
            "tasks": self.scheduler_status(),
            "slot_age_s": self.board.ages(now),
            "stamp_age_s": {k: round(v, 3) for k, v in self.checks.last_age_s.items()},
            "plan": None
            if plan is None
            else {
                "waypoints_odom": np.round(plan.waypoints_odom, 3).tolist(),
                "cost": None if not math.isfinite(plan.cost) else round(plan.cost, 4),
                "n_traversed": plan.n_traversed,
            },
            "goal": None if gs is None else {"reached": gs.reached, "distance_m": gs.distance_m},
            "counts": {
                "switches": self.generator.switches
                + (self.reevaluation.switches if self.reevaluation else 0),
                "recoveries": self.generator.recoveries,
                "commands": self.control.commands,
                "inputs": self.counters.stats(),
                "drivers": self.driver_stats(),
            },
        }

    @property
    def switches(self) -> int:
        return self.generator.switches + (self.reevaluation.switches if self.reevaluation else 0)
