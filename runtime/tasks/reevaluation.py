"""Re-evaluation, at f_clip (2.5 Hz): the asynchronous update policy of Sec. III-B.4.

At every new cost image it re-costs the executing plan (traversed waypoints frozen, the rest
re-projected) and the latest candidate set re-projected into the same image, and replaces the plan
only if the best candidate is cheaper by the hysteresis margin epsilon. Not used under `fixf`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from runtime.slots import SlotBoard
from runtime.state import CandidateSet, CostImage, ElevationState, Observation, footprint_of, terrain_for
from runtime.task import Task
from runtime.tasks.control import degraded_reason
from runtime.tasks.generator import recost_plan
from semnav.camera import CameraModel
from semnav.config.schema import RootConfig
from semnav.selection.collision import collision_filter
from semnav.selection.detour import selection_now
from semnav.selection.scoring import score_candidates, select
from semnav.selection.switching import decide


class ReevaluationTask(Task):
    name = "reevaluation"
    heavy = True

    def __init__(self, cfg: RootConfig, board: SlotBoard):
        super().__init__(rate_hz=cfg.rates.tasks.reevaluation_hz, latency_s=cfg.latency.reevaluation_s)
        self.cfg = cfg
        self.board = board
        self.camera = CameraModel.from_config(cfg.camera)
        self._cost_seq = 0
        self.switches = 0
        self.evaluations = 0

    def snapshot(self, now: float) -> Any:
        cimg_s = self.board["cost_image"].latest()
        plan = self.board["plan"].value
        cands: CandidateSet | None = self.board["candidates"].value
        obs: Observation | None = self.board["observation"].value
        if cimg_s is None or plan is None or cands is None or obs is None or obs.goal_odom is None:
            return None
        if cimg_s.seq == self._cost_seq:
            return None  # nothing new to look at
        if degraded_reason(self.board, now):
            return None  # a stale camera: no semantic term to re-cost with (the generator's step is)
        self._cost_seq = cimg_s.seq
        sel = selection_now(self.cfg.selection, obs.detour)
        return (
            cimg_s.value,
            plan,
            cands,
            self.board["elevation"].value,
            obs.scoring_goal,
            plan,
            sel,
            obs.visited,
        )

    def compute(self, inputs: Any, now: float) -> Any:
        if inputs is None:
            return None
        cimg, plan, cands, elev, goal_odom, plan_in, sel, visited = inputs
        cimg: CostImage
        elev: ElevationState | None
        fmap = footprint_of(elev, self.cfg.robot.footprint_m) if elev is not None else None
        current = recost_plan(
            plan, cimg.pose, self.camera, cimg.cost, goal_odom, elev, fmap, self.cfg, cimg.keep_out, sel,
            cimg.ground, visited,
        )  # fmt: skip
        feasible = cands.feasible.copy()
        if fmap is not None and elev is not None and feasible.any():
            # The set was filtered on an older elevation map: what was out of sight then may block
            # a candidate now (Eq. filtro-col on the newest map, as for the executing plan).
            idx = np.flatnonzero(feasible)
            col = collision_filter(elev.pose.to_base(cands.trajs_odom[idx]), fmap, self.cfg.collision)
            feasible[idx] = col.feasible
        ok = np.flatnonzero(feasible)
        if len(ok) == 0:
            return current, None, plan_in
        trajs_ref = cimg.pose.to_base(cands.trajs_odom[ok])
        goal_ref = cimg.pose.to_base(goal_odom)
        scores = score_candidates(
            trajs_ref,
            self.camera,
            cimg.cost,
            goal_ref,
            sel,
            keep_out=cimg.keep_out,
            frame=cimg.pose,
            terrain=terrain_for(elev, self.cfg),
            ground=cimg.ground,
            visited=visited,
        )
        best = select(scores.total, np.ones(len(ok), dtype=bool))
        decision = decide(current, trajs_ref, scores, best, cimg.pose, sel)
        return current, decision, plan_in

    def publish(self, outputs: Any, now: float) -> None:
        if outputs is None:
            return
        current, decision, plan_in = outputs
        self.evaluations += 1
        if self.board["plan"].value is not plan_in:
            return  # the generator replaced the plan meanwhile: its decision is newer
        if decision is not None and decision.switched and decision.plan is not None:
            self.switches += 1
            self.log.info(
                "plan switched on re-evaluation",
                new_cost=round(decision.new_cost, 3),
                current_cost=None if decision.current_cost is None else round(decision.current_cost, 3),
            )
            self.board["plan"].write(decision.plan)
        elif current is not None and current.feasible:
            self.board["plan"].write(current.plan)  # frozen terms and progress carried forward

    def status(self) -> dict[str, Any]:
        return {"switches": self.switches, "evaluations": self.evaluations}
