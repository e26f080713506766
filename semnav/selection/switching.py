"""Asynchronous plan re-evaluation and switching (Sec. III-B.4).

The executing plan y_curr is stored in the odometry frame. At the segmentation rate f_clip its cost
is re-computed on the newest cost image: the waypoints the robot has already traversed keep their
frozen semantic terms c_j, the rest are re-projected from the current pose. A new best candidate
replaces the plan only if J(y_new) < J(y_curr) - epsilon (policy ``async``); the ``fixf`` ablation
takes the new best every time. J here is the same weighted scorer total used for selection, so both
sides of the comparison are costed alike.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from semnav.camera import CameraModel
from semnav.geometry import Pose2D
from semnav.selection.collision import FootprintMap, collision_filter
from semnav.selection.elevation import ElevationMap
from semnav.selection.ground_memory import GroundCosts
from semnav.selection.keepout import KeepOutCells, keep_out_terms
from semnav.selection.scoring import (
    Scores,
    ScoringInputs,
    combine,
    place_on_ground,
    project_waypoints,
    remembered_terms,
    sample_cost_image,
    semantic_terms,
)
from semnav.selection.terrain import Terrain
from semnav.selection.visited import VisitedCells

if TYPE_CHECKING:
    from semnav.config.schema import CollisionConfig, SelectionConfig

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class ExecutingPlan:
    """The plan being followed, in the odometry frame."""

    origin_odom: FloatArray  # (2,) where the robot stood when the plan was selected [m]
    origin_yaw_rad: float  # its heading then, in the odometry frame [rad]
    waypoints_odom: FloatArray  # (T, 2) [m]
    terms: FloatArray  # (T,) semantic c_j: frozen for j < n_traversed, latest for the rest
    n_traversed: int = 0  # waypoints passed so far (never decreases)
    cost: float = float("inf")  # weighted total J at the last evaluation
    source_index: int = -1  # index in the candidate set it came from (for logs)
    # its end reached or nearly (`selection.plan_finish_radius_m`, set by `reevaluate`)
    ended: bool = False

    @property
    def finished(self) -> bool:
        return self.ended or self.n_traversed >= len(self.waypoints_odom)

    def waypoints_base(self, pose: Pose2D) -> FloatArray:
        """(T, 2) waypoints in the base frame of ``pose``."""
        return pose.to_base(self.waypoints_odom)

    def remaining_base(self, pose: Pose2D) -> FloatArray:
        """(T - n_traversed, 2) the waypoints still ahead, in the base frame of ``pose``."""
        return self.waypoints_base(pose)[self.n_traversed :]


def plan_from_candidate(
    traj_base: ArrayLike, pose: Pose2D, terms: ArrayLike, cost: float, source_index: int = -1
) -> ExecutingPlan:
    """Store candidate ``traj_base`` (T, 2), selected at ``pose``, as the executing plan."""
    t = np.asarray(traj_base, dtype=np.float64)
    c = np.asarray(terms, dtype=np.float64)
    if t.ndim != 2 or t.shape[1] < 2 or t.shape[0] < 1:
        raise ValueError(f"traj_base: expected shape (T, 2), got {t.shape}")
    if c.shape != (t.shape[0],):
        raise ValueError(f"terms: expected shape ({t.shape[0]},), got {c.shape}")
    return ExecutingPlan(
        origin_odom=np.array([pose.x_m, pose.y_m]),
        origin_yaw_rad=float(pose.yaw_rad),
        waypoints_odom=pose.to_odom(t[:, :2]),
        terms=c.copy(),
        cost=float(cost),
        source_index=int(source_index),
    )


def traversed_count(plan: ExecutingPlan, pose: Pose2D) -> int:
    """Waypoints the robot has passed: those whose arc length along the plan is at most the arc
    length of the robot's nearest point on the plan polyline. Never less than before."""
    pts = np.vstack([plan.origin_odom[None], plan.waypoints_odom])  # (T+1, 2)
    seg = np.diff(pts, axis=0)  # (T, 2)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])  # (T+1,)
    p = np.array([pose.x_m, pose.y_m])
    t = np.einsum("ij,ij->i", p - pts[:-1], seg) / np.maximum(seg_len**2, 1e-12)
    t = np.clip(t, 0.0, 1.0)
    nearest = pts[:-1] + t[:, None] * seg  # (T, 2)
    i = int(np.argmin(np.hypot(*(nearest - p).T)))
    s_robot = cum[i] + t[i] * seg_len[i]
    n = int(np.count_nonzero(cum[1:] <= s_robot + 1e-9))
    return max(plan.n_traversed, n)


def plan_ended(plan: ExecutingPlan, n_traversed: int, pose: Pose2D, radius_m: float) -> bool:
    """The plan's end is reached or nearly: every waypoint passed or, with a radius > 0
    (`selection.plan_finish_radius_m`), all but the last passed or the last within the radius of
    the robot (a local planner stalls short of a plan's last point)."""
    T = len(plan.waypoints_odom)
    if n_traversed >= T:
        return True
    if radius_m <= 0:
        return False
    end = plan.waypoints_odom[-1]
    return n_traversed >= T - 1 or math.hypot(end[0] - pose.x_m, end[1] - pose.y_m) <= radius_m


@dataclass(frozen=True)
class Reevaluation:
    plan: ExecutingPlan  # with updated terms, n_traversed and cost
    cost: float  # J(y_curr): weighted total; inf when the remaining plan now collides
    by_scorer: dict[str, float]
    feasible: bool  # the remaining plan passes the collision filter (True if not checked)


def reevaluate(
    plan: ExecutingPlan,
    pose: Pose2D,
    camera: CameraModel,
    cost_img: NDArray[np.floating],
    goal_odom: ArrayLike,
    cfg: SelectionConfig,
    emap: ElevationMap | None = None,
    fmap: FootprintMap | None = None,
    collision_cfg: CollisionConfig | None = None,
    keep_out: KeepOutCells | None = None,
    terrain: Terrain | None = None,
    ground: GroundCosts | None = None,
    visited: VisitedCells | None = None,
) -> Reevaluation:
    """Re-cost the executing plan on a new cost image (Sec. III-B.4).

    Traversed waypoints keep their frozen c_j; the others are re-projected from ``pose`` (the pose at
    the image's capture) and re-read from ``cost_img``. With ``fmap`` and ``collision_cfg`` the
    remaining plan is also re-checked by Eq. (filtro-col); if it now collides its cost is inf, so
    any feasible new candidate replaces it. ``emap`` (in the base frame of ``pose``) sets waypoint
    heights as in selection; ``keep_out`` adds the keep-out term to the re-read c_j as in
    `score_candidates` (segment n starts at the last traversed waypoint, or the plan's origin).
    ``terrain`` and ``ground`` place the waypoints and cost the unseen ones as in
    `score_candidates`. The plan is marked ended (`plan_ended`) when its end is reached or nearly.
    """
    n = traversed_count(plan, pose)
    wp = plan.waypoints_base(pose)  # (T, 2)
    terms = plan.terms.copy()
    if n < len(wp):
        ahead = wp[None, n:]  # (1, T - n, 2)
        pixels = project_waypoints(place_on_ground(ahead, emap, terrain=terrain, frame=pose), camera)
        sampled = sample_cost_image(cost_img, pixels, camera.image_shape)
        terms[n:] = semantic_terms(sampled, cfg, remembered_terms(ahead, sampled, ground, pose, pixels))[0]
        start = wp[n - 1] if n > 0 else pose.to_base(plan.origin_odom)
        path = np.concatenate([start[None, None], ahead], axis=1)  # (1, T - n + 1, 2)
        extra = keep_out_terms(path, keep_out, pose, cfg)
        if extra is not None:
            terms[n:] += extra[0]
    feasible = True
    if fmap is not None and collision_cfg is not None and n < len(wp):
        feasible = bool(collision_filter(wp[None, n:], fmap, collision_cfg).feasible[0])
    inp = ScoringInputs(
        trajs_xy=wp[None],
        goal_xy=pose.to_base(np.asarray(goal_odom, dtype=np.float64).reshape(2)),
        semantic_terms=terms[None],
        cfg=cfg,
        start_xy=pose.to_base(plan.origin_odom),
        start_yaw_rad=float(plan.origin_yaw_rad - pose.yaw_rad),
        frame=pose,
        visited=visited,
    )
    total, by_name = combine(inp, cfg.scorers)
    cost = float(total[0]) if feasible else float("inf")
    ended = plan.ended or plan_ended(plan, n, pose, cfg.plan_finish_radius_m)
    new_plan = replace(plan, terms=terms, n_traversed=n, cost=cost, ended=ended)
    return Reevaluation(new_plan, cost, {k: float(v[0]) for k, v in by_name.items()}, feasible)


def switch_margin(scale: float, cfg: SelectionConfig) -> float:
    """How much cheaper a new plan must be: epsilon + ``hysteresis_rel`` |scale| (ours: a margin that
    grows with the costs; with ``hysteresis_rel`` 0, the paper's epsilon). `decide` passes the
    smaller of the two plans' semantic costs J(y') as the scale: between two grass paths, whose
    J(y') differ by the noise of a few pixels, a plan holds; from grass to pavement it does not
    (a first try scaled by the current plan's J(y') held grass plans: EPT 8 % on a walkway
    route). Not the total: it holds alpha_1 log(1 + d), ~20 at 150 m from the goal, and a share
    of that held every plan (no re-evaluation switch in an episode, which stalled)."""
    return cfg.hysteresis + cfg.hysteresis_rel * abs(scale)


def should_switch(
    current_cost: float | None, new_cost: float, cfg: SelectionConfig, scale: float | None = None
) -> bool:
    """The switch rule of Sec. III-B.4: J(y_new) < J(y_curr) - margin (``async``, `switch_margin`
    of ``scale``, by default J(y_curr)); always (``fixf``).

    With no current plan (None), or one whose cost is not finite (it collides or is finished), a
    finite new cost always switches.
    """
    if not np.isfinite(new_cost):
        return False
    if cfg.policy == "fixf" or current_cost is None or not np.isfinite(current_cost):
        return True
    s = current_cost if scale is None or not np.isfinite(scale) else scale
    return new_cost < current_cost - switch_margin(s, cfg)


@dataclass(frozen=True)
class PlanDecision:
    plan: ExecutingPlan | None  # the plan to follow; None = no feasible plan (recovery)
    switched: bool
    new_cost: float  # best new candidate's total (inf if none)
    current_cost: float | None  # re-evaluated J(y_curr), None if there was none


def decide(
    current: Reevaluation | None,
    candidates_base: ArrayLike,
    scores: Scores,
    best: int | None,
    pose: Pose2D,
    cfg: SelectionConfig,
) -> PlanDecision:
    """Keep the executing plan or replace it with the best new candidate.

    Args:
        current: the plan's `reevaluate` on the same cost image as ``scores`` (None if no plan).
        candidates_base: (K, T, 2) the new candidates in the base frame of ``pose``.
        scores: their `Scores`; ``best`` the `select` result (None when none is feasible).
    """
    cur_cost = None if current is None else current.cost
    keep = None if current is None or current.plan.finished or not current.feasible else current.plan
    if best is None:
        return PlanDecision(keep, False, float("inf"), cur_cost)
    new_cost = float(scores.total[best])
    scale = None
    if current is not None and "semantic" in current.by_scorer:
        scale = min(current.by_scorer["semantic"], float(scores.cost("semantic")[best]))
    if keep is not None and not should_switch(cur_cost, new_cost, cfg, scale):
        return PlanDecision(keep, False, new_cost, cur_cost)
    trajs = np.asarray(candidates_base, dtype=np.float64)
    plan = plan_from_candidate(trajs[best], pose, scores.semantic_terms[best], new_cost, best)
    return PlanDecision(plan, True, new_cost, cur_cost)
