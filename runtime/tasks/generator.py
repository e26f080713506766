"""The generator, at f_gen (0.5 Hz): candidates -> collision filter -> scorers -> plan or recovery.

NaVAE draws K candidates in the base frame of the observation (Sec. III-A); Eq. (filtro-col) runs on
the latest elevation map; the scorers (Eq. selection-cost-function) cost them on the latest cost
image, projected from the pose at which that image was taken. The executing plan is re-costed on
the same image and replaced only if the new best is cheaper by the hysteresis margin (`async`), or
always (`fixf`, Sec. III-B.4). When nothing is feasible and the executing plan is no longer
feasible either, the robot turns in place (a recovery behaviour, counted as #RB).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from runtime.candidates import CandidateSource
from runtime.slots import SlotBoard
from runtime.state import (
    CandidateSet,
    CostImage,
    ElevationState,
    Observation,
    RecoveryRequest,
    footprint_of,
    terrain_for,
)
from runtime.task import Task
from runtime.tasks.control import degraded_reason
from semnav.camera import CameraModel
from semnav.config.schema import RootConfig, SelectionConfig
from semnav.geometry import Pose2D
from semnav.selection.collision import FootprintMap, collision_filter, infeasible_summary
from semnav.selection.costmap import flat_cost_image
from semnav.selection.detour import selection_now
from semnav.selection.ground_memory import GroundCosts
from semnav.selection.keepout import KeepOutCells
from semnav.selection.scoring import geometric_only, score_candidates, select
from semnav.selection.switching import ExecutingPlan, Reevaluation, decide, reevaluate
from semnav.selection.visited import VisitedCells


def plan_still_feasible(
    plan: ExecutingPlan, elev: ElevationState, fmap: FootprintMap, cfg: RootConfig
) -> bool:
    """The part of the plan still ahead passes Eq. (filtro-col) on the newest elevation map."""
    ahead = plan.waypoints_odom[plan.n_traversed :]
    if len(ahead) == 0:
        return False
    ahead_base = elev.pose.to_base(ahead)[None]  # (1, T', 2)
    return bool(collision_filter(ahead_base, fmap, cfg.collision).feasible[0])


def recost_plan(
    plan: ExecutingPlan | None,
    cimg_pose: Pose2D,
    camera: CameraModel,
    cost: np.ndarray,
    goal_odom: tuple[float, float],
    elev: ElevationState | None,
    fmap: FootprintMap | None,
    cfg: RootConfig,
    keep_out: KeepOutCells | None = None,
    sel: SelectionConfig | None = None,
    ground: GroundCosts | None = None,
    visited: VisitedCells | None = None,
) -> Reevaluation | None:
    """Sec. III-B.4: traversed waypoints keep their frozen terms; the rest are re-projected (on
    the terrain with `selection.terrain_placement`; unseen ones from the ground memory `ground`).

    `sel`: the selection settings to score with (default `cfg.selection`; see selection_now)."""
    if plan is None:
        return None
    sel = cfg.selection if sel is None else sel
    re = reevaluate(
        plan, cimg_pose, camera, cost, goal_odom, sel, keep_out=keep_out,
        terrain=terrain_for(elev, cfg), ground=ground, visited=visited,
    )  # fmt: skip
    if elev is not None and fmap is not None and not plan_still_feasible(re.plan, elev, fmap, cfg):
        re = replace(re, cost=math.inf, feasible=False, plan=replace(re.plan, cost=math.inf))
    return re


class GeneratorTask(Task):
    name = "generator"
    heavy = True

    def __init__(self, cfg: RootConfig, board: SlotBoard, source: CandidateSource, seed: int = 0):
        super().__init__(rate_hz=cfg.rates.tasks.generator_hz, latency_s=cfg.latency.generator_s)
        self.cfg = cfg
        self.board = board
        self.source = source
        self.camera = CameraModel.from_config(cfg.camera)
        self.seed = seed
        self.steps_run = 0
        self.switches = 0
        self.recoveries = 0
        self.generated_waypoints = 0
        self.last_feasible = 0
        self.last_infeasible: dict[str, int] | None = None  # why none was feasible, last time so
        self.degraded_steps = 0  # steps scored with geometric costs only (a stale camera)
        self.stuck_drops = 0  # plans dropped by a stuck turn (recovery.stuck_drops_plan)
        self._recovery_id = 0
        self._anchor: tuple[float, tuple[float, float]] | None = None  # (time, odom xy) for `_stuck`

    def snapshot(self, now: float) -> Any:
        obs: Observation | None = self.board["observation"].value
        elev: ElevationState | None = self.board["elevation"].value
        if obs is None or elev is None or obs.goal_odom is None or obs.n_clouds == 0:
            return None
        gs = self.board["goal_state"].value
        if gs is not None and gs.reached:
            return None
        self.steps_run += 1
        degraded = bool(degraded_reason(self.board, now))
        self.degraded_steps += degraded
        return (
            obs,
            elev,
            None if degraded else self.board["cost_image"].latest(),
            self.board["plan"].value,
            self.seed + self.steps_run,
            degraded,
        )

    def compute(self, inputs: Any, now: float) -> Any:
        if inputs is None:
            return None
        obs, elev, cimg_s, plan, seed, degraded = inputs
        cfg = self.cfg
        sel = selection_now(cfg.selection, obs.detour)
        if degraded:  # a stale camera: no semantic term (RELIABILITY #1)
            sel = geometric_only(sel)
        trajs_b, gen_ok = self.source(obs, seed)  # (K, T, 2) in obs.pose base frame
        trajs_odom = obs.pose.to_odom(trajs_b)
        fmap = footprint_of(elev, cfg.robot.footprint_m)
        col = collision_filter(elev.pose.to_base(trajs_odom), fmap, cfg.collision)
        feasible = col.feasible & gen_ok
        why = None
        if not feasible.any():  # what closed every path: the log's and the status's answer
            why = {**infeasible_summary(col), "generator_rejected": int((~np.asarray(gen_ok, bool)).sum())}
        if cimg_s is not None:
            cimg: CostImage = cimg_s.value
            ref_pose, cost, cseq, keep_out = cimg.pose, cimg.cost, cimg_s.seq, cimg.keep_out
            ground = cimg.ground
        else:
            ref_pose, cost, cseq = obs.pose, flat_cost_image(self.camera.image_shape), 0
            keep_out = ground = None
        trajs_ref = ref_pose.to_base(trajs_odom)
        goal_ref = ref_pose.to_base(obs.scoring_goal)
        scores = score_candidates(
            trajs_ref, self.camera, cost, goal_ref, sel, keep_out=keep_out, frame=ref_pose,
            terrain=terrain_for(elev, cfg), ground=ground, visited=obs.visited,
        )  # fmt: skip
        total = np.where(feasible, scores.total, np.inf)
        best = select(scores.total, feasible)
        current = recost_plan(
            plan, ref_pose, self.camera, cost, obs.scoring_goal, elev, fmap, cfg, keep_out, sel, ground,
            obs.visited,
        )  # fmt: skip
        decision = decide(current, trajs_ref, scores, best, ref_pose, sel)
        cands = CandidateSet(
            trajs_odom,
            feasible,
            col.first_collision,
            total,
            best,
            obs.pose,
            now,
            cseq,
            self.source.name,
            trajs_b,
        )
        return cands, decision, obs, why

    def publish(self, outputs: Any, now: float) -> None:
        if outputs is None:
            return
        cands, decision, obs, why = outputs
        self.last_infeasible = why
        self.generated_waypoints += int(cands.trajs_odom.shape[0] * cands.trajs_odom.shape[1])
        self.last_feasible = int(cands.feasible.sum())
        self.board["candidates"].write(cands)
        if decision.plan is None:
            self._request_recovery(obs, now)
            self.log.warning(
                "no feasible candidate: recovery",
                recoveries=self.recoveries,
                k=len(cands.feasible),
                **({"why": why} if why is not None else {}),
            )
            return
        if self._stuck(obs, now):
            drop = self.cfg.recovery.stuck_drops_plan
            if drop:  # the plan it was stuck on is not taken up again after the turn
                self.stuck_drops += 1
                self.board["plan"].write(None)
            self._request_recovery(obs, now)
            self.log.warning(
                "stuck: no progress along the plan, recovery", recoveries=self.recoveries, plan_dropped=drop
            )
            return
        if decision.switched:
            self.switches += 1
            self.log.info(
                "plan switched",
                new_cost=round(decision.new_cost, 3),
                current_cost=None if decision.current_cost is None else round(decision.current_cost, 3),
                feasible=self.last_feasible,
            )
        self.board["plan"].write(decision.plan)

    def _request_recovery(self, obs: Observation, now: float) -> None:
        """Ask the control task to turn in place by the configured angle, toward the goal's side."""
        self.recoveries += 1
        self._recovery_id += 1
        self._anchor = None
        theta = obs.goal_polar[1] if obs.goal_polar else 1.0
        angle = math.copysign(math.radians(self.cfg.recovery.angle_deg), theta if theta != 0 else 1.0)
        self.board["recovery"].write(RecoveryRequest(self._recovery_id, angle, now))

    def _stuck(self, obs: Observation, now: float) -> bool:
        """True when the robot, following a plan, has moved less than ``recovery.stuck_distance_m``
        from where it stood ``recovery.stuck_s`` ago (checked at each generator step)."""
        rc = self.cfg.recovery
        here = (obs.pose.x_m, obs.pose.y_m)
        if self._anchor is None or math.dist(here, self._anchor[1]) > rc.stuck_distance_m:
            self._anchor = (now, here)
            return False
        return now - self._anchor[0] >= rc.stuck_s

    def status(self) -> dict[str, Any]:
        return {
            "source": self.source.name,
            "switches": self.switches,
            "recoveries": self.recoveries,
            "last_feasible": self.last_feasible,
            "last_infeasible": self.last_infeasible,
            "degraded_steps": self.degraded_steps,
            "stuck_drops": self.stuck_drops,
        }
