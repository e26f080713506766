"""Trajectory projection, scoring and selection (Sec. III-B.3), vectorised over all K candidates.

Pipeline: waypoints (K, T, 2) in the base frame are placed on the ground (`place_on_ground`),
projected with the one `CameraModel` (y' = K [I_3 | 0] T_rc y), the cost image I_c is read at their
pixels, and an ordered list of scorers (Nav2 MPPI critics style), each with a weight, adds into one
(K,) cost array. The selected trajectory is the argmin over the feasible set,
Eq. (selection-cost-function).

The semantic cost of one candidate is

    J(y') = sum_{j=1..N} gamma^j c_j,   c_j = I_c(p_j)       if the waypoint is seen and I_c(p_j) <= T_occ
                                          = C_u              if I_c(p_j) > T_occ (occlusion mask u_j = 1)
                                          = C_out            if it is behind the camera or off the image

where C_out (``out_of_image_cost``) is this project's addition: the paper does not say what an
unseen waypoint costs. `semantic_terms` returns the per-waypoint c_j, which the plan switcher
freezes once a waypoint is traversed.

Keep-out classes are this project's second addition (`semnav.selection.keepout`): a segment that
comes near a remembered keep-out cell (a hole seen in an earlier frame) adds ``keep_out_cost`` to
its c_j.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from semnav.camera import CameraModel
from semnav.geometry import Pose2D
from semnav.selection.elevation import ElevationMap
from semnav.selection.ground_memory import GroundCosts
from semnav.selection.keepout import KeepOutCells, keep_out_terms
from semnav.selection.terrain import Terrain
from semnav.selection.visited import VisitedCells

if TYPE_CHECKING:
    from semnav.config.schema import ScorerConfig, SelectionConfig

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


# --------------------------------------------------------------------------------------------------
# Geometry: ground placement and projection
# --------------------------------------------------------------------------------------------------
def _check_trajs(trajs_xy: ArrayLike, name: str = "trajectories") -> FloatArray:
    t = np.asarray(trajs_xy, dtype=np.float64)
    if t.ndim != 3 or t.shape[2] < 2:
        raise ValueError(f"{name}: expected shape (K, T, 2) in the base frame, got {t.shape}")
    return t[..., :2]


def place_on_ground(
    trajs_xy: ArrayLike,
    emap: ElevationMap | None,
    ground_z_m: float = 0.0,
    terrain: Terrain | None = None,
    frame: Pose2D | None = None,
) -> FloatArray:
    """(K, T, 2) base-frame waypoints -> (K, T, 3): z is the elevation map's height under each
    waypoint where known, the ground plane (z = ``ground_z_m``) otherwise (Sec. III-B.3).

    With ``terrain`` (`selection.terrain_placement`) z is its ground height instead, the waypoints
    being in the base frame of the odometry pose ``frame`` (None: the terrain map's own)."""
    xy = _check_trajs(trajs_xy)
    K, T, _ = xy.shape
    if terrain is not None:
        z = terrain.heights(xy.reshape(-1, 2), frame).reshape(K, T)
    elif emap is None:
        z = np.full((K, T), ground_z_m)
    else:
        z = emap.ground_height(xy.reshape(-1, 2), ground_z_m).reshape(K, T)
    return np.concatenate([xy, z[..., None]], axis=2)


@dataclass(frozen=True)
class WaypointPixels:
    """Projection of (K, T) waypoints into the camera image."""

    uv: FloatArray  # (K, T, 2) pixel coordinates; NaN behind the camera
    valid: BoolArray  # (K, T) in front of the camera and inside the image
    behind_camera: BoolArray  # (K, T)
    outside_image: BoolArray  # (K, T) in front but off the image (never wrapped back)
    depth_m: FloatArray  # (K, T) depth in the camera frame [m]


def project_waypoints(trajs_xyz: ArrayLike, camera: CameraModel) -> WaypointPixels:
    """Project (K, T, 3) base-frame waypoints: y' = K [I_3 | 0] T_rc y (Sec. III-B.3)."""
    p = np.asarray(trajs_xyz, dtype=np.float64)
    if p.ndim != 3 or p.shape[2] != 3:
        raise ValueError(f"trajs_xyz: expected shape (K, T, 3), got {p.shape}")
    K, T, _ = p.shape
    proj = camera.project(p.reshape(-1, 3))
    return WaypointPixels(
        uv=proj.uv.reshape(K, T, 2),
        valid=proj.valid.reshape(K, T),
        behind_camera=proj.behind_camera.reshape(K, T),
        outside_image=proj.outside_image.reshape(K, T),
        depth_m=proj.depth_m.reshape(K, T),
    )


def sample_cost_image(
    cost_img: NDArray[np.floating], pixels: WaypointPixels, image_shape_hw: tuple[int, int]
) -> FloatArray:
    """I_c at each waypoint's pixel, (K, T); NaN where the waypoint is not `valid`.

    ``cost_img`` may have another resolution than the camera image (e.g. the segmenter's 352 x 352
    output): pixel centres are mapped by scale, nearest pixel.
    """
    img = np.asarray(cost_img)
    if img.ndim != 2:
        raise ValueError(f"cost_img: expected shape (H, W), got {img.shape}")
    h, w = img.shape
    H, W = image_shape_hw
    uv = np.where(pixels.valid[..., None], pixels.uv, 0.0)  # (K, T, 2)
    col = np.clip(np.floor((uv[..., 0] + 0.5) * (w / W)), 0, w - 1).astype(np.intp)
    row = np.clip(np.floor((uv[..., 1] + 0.5) * (h / H)), 0, h - 1).astype(np.intp)
    out = img[row, col].astype(np.float64)
    out[~pixels.valid] = np.nan
    return out


# --------------------------------------------------------------------------------------------------
# The paper's costs
# --------------------------------------------------------------------------------------------------
def semantic_terms(
    sampled_cost: ArrayLike, cfg: SelectionConfig, remembered: ArrayLike | None = None
) -> FloatArray:
    """Per-waypoint bracket of the semantic cost J(y') (Sec. III-B.3), (K, T), undiscounted.

    c_j = I_c(p_j) where I_c <= T_occ; C_u where I_c > T_occ (the occlusion mask u_j = 1);
    ``out_of_image_cost`` where the waypoint was not seen (NaN in ``sampled_cost``: behind the
    camera, off the image, or a NaN cost pixel), unless ``remembered`` (K, T) holds a c_j for it
    (the ground cost memory; NaN where the ground was not seen).
    """
    c = np.asarray(sampled_cost, dtype=np.float64)
    occluded = c > cfg.occlusion_threshold  # NaN compares False
    terms = np.where(occluded, cfg.occlusion_cost, c)
    unseen = cfg.out_of_image_cost
    if remembered is not None:
        r = np.asarray(remembered, dtype=np.float64)
        unseen = np.where(np.isnan(r), cfg.out_of_image_cost, r)
    return np.where(np.isnan(c), unseen, terms)


def remembered_terms(
    trajs_xy: FloatArray,
    sampled_cost: FloatArray,
    ground: GroundCosts | None,
    frame: Pose2D | None,
    pixels: WaypointPixels | None = None,
) -> FloatArray | None:
    """(K, T) the ground cost memory's c_j under the waypoints not seen now (NaN elsewhere and where
    the ground was not seen either); None without a memory.

    With ``pixels``, only waypoints in front of the camera but off the image read the memory (a
    walkway turned onto, now to the side); those behind the camera keep C_out: the ground the robot
    has just driven over is in the memory too, and priced at its own cost a candidate that turns
    back along it would be as cheap as one ahead."""
    if ground is None or len(ground) == 0:
        return None
    unseen = np.isnan(sampled_cost)
    if pixels is not None:
        unseen &= pixels.outside_image
    if not unseen.any():
        return None
    out = np.full(sampled_cost.shape, np.nan)
    out[unseen] = ground.lookup(trajs_xy[unseen], frame or Pose2D(0.0, 0.0, 0.0))
    return out


def discount_weights(n_waypoints: int, gamma: float) -> FloatArray:
    """(T,) gamma^j for j = 1..T, the discount of the semantic cost J(y')."""
    return gamma ** np.arange(1, n_waypoints + 1, dtype=np.float64)


def discounted_sum(terms: ArrayLike, gamma: float) -> FloatArray:
    """J(y') = sum_{j=1..T} gamma^j c_j over the last axis: (K, T) -> (K,)."""
    t = np.asarray(terms, dtype=np.float64)
    return t @ discount_weights(t.shape[-1], gamma)


def goal_within(goal_xy: ArrayLike, horizon_m: float | None) -> FloatArray:
    """The point J_goal measures to: the goal (base frame, robot at the origin), or, when it is
    farther than `horizon_m`, the point `horizon_m` toward it on the straight line."""
    g = np.asarray(goal_xy, dtype=np.float64).reshape(2)
    d = float(np.hypot(g[0], g[1]))
    return g * (horizon_m / d) if horizon_m is not None and d > horizon_m else g


def goal_cost(
    trajs_xy: ArrayLike,
    goal_xy: ArrayLike,
    alpha1: float,
    alpha2: float,
    start_xy: ArrayLike = (0.0, 0.0),
    horizon_m: float | None = None,
) -> FloatArray:
    """J_goal(y) = alpha_1 log(1 + d(y, goal)) + alpha_2 |theta_end| / pi, (K,).

    d is the Euclidean distance from the last waypoint to the goal; theta_end is the angle between
    the last segment's heading and the bearing from the last waypoint to the goal (0 when the last
    waypoint is on the goal, or the last segment has no length). Frame-invariant, so a stored plan
    and fresh candidates compare fairly. With `horizon_m` (`selection.goal_horizon_m`), a goal
    farther than that from the frame's origin (the robot) is replaced by `goal_within`'s point.
    """
    xy = _check_trajs(trajs_xy)
    g = goal_within(goal_xy, horizon_m)
    K, T, _ = xy.shape
    end = xy[:, -1]  # (K, 2)
    prev = xy[:, -2] if T >= 2 else np.broadcast_to(np.asarray(start_xy, np.float64), (K, 2))
    to_goal = g - end  # (K, 2)
    d = np.hypot(to_goal[:, 0], to_goal[:, 1])
    last = end - prev
    heading = np.arctan2(last[:, 1], last[:, 0])
    bearing = np.arctan2(to_goal[:, 1], to_goal[:, 0])
    err = np.angle(np.exp(1j * (bearing - heading)))  # wrapped to (-pi, pi]
    err = np.where((d > 1e-6) & (np.hypot(last[:, 0], last[:, 1]) > 1e-6), err, 0.0)
    return alpha1 * np.log1p(d) + alpha2 * np.abs(err) / np.pi


def _headings(xy: FloatArray, start_xy: ArrayLike, start_yaw_rad: float) -> FloatArray:
    """(K, T+1) the start heading, then each segment's heading [rad]."""
    K = xy.shape[0]
    pts = np.concatenate([np.broadcast_to(np.asarray(start_xy, np.float64), (K, 1, 2)), xy], axis=1)
    seg = np.diff(pts, axis=1)  # (K, T, 2)
    return np.concatenate([np.full((K, 1), start_yaw_rad), np.arctan2(seg[..., 1], seg[..., 0])], axis=1)


# --------------------------------------------------------------------------------------------------
# Scorers: an ordered list from config, each with a weight, adding into one (K,) array
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ScoringInputs:
    """What every scorer may read. All geometry is in the base frame of the scoring pose."""

    trajs_xy: FloatArray  # (K, T, 2) [m]
    goal_xy: FloatArray  # (2,) [m]
    semantic_terms: FloatArray  # (K, T) c_j of J(y')
    cfg: SelectionConfig
    start_xy: FloatArray = field(default_factory=lambda: np.zeros(2))  # (2,) where the paths start
    start_yaw_rad: float = 0.0  # heading at the start (the robot's: 0 in its own base frame)
    frame: Pose2D | None = None  # the odometry pose of the base frame (None: the odometry frame)
    visited: VisitedCells | None = None  # the places the robot has been (the `visited` scorer)


Scorer = Callable[[ScoringInputs], FloatArray]


def _score_semantic(inp: ScoringInputs) -> FloatArray:
    """J(y'), the discounted semantic cost with the occlusion mask (Sec. III-B.3)."""
    return discounted_sum(inp.semantic_terms, inp.cfg.gamma)


def _score_goal(inp: ScoringInputs) -> FloatArray:
    """J_goal(y) (Sec. III-B.3)."""
    c = inp.cfg
    return goal_cost(inp.trajs_xy, inp.goal_xy, c.alpha1, c.alpha2, inp.start_xy, c.goal_horizon_m)


def _score_progress(inp: ScoringInputs) -> FloatArray:
    """(ours, not in the paper; off by default) d(end, goal) - d(robot, goal) [m]: minus the
    progress toward the goal (a route's look-ahead point), linear in metres at any range, where
    alpha_1 log(1 + d) flattens (0.02 per metre at 200 m). The robot is the frame's origin for
    every candidate and the re-costed plan alike, so both sides of a switch compare fairly."""
    end = inp.trajs_xy[:, -1]
    g = inp.goal_xy
    return np.hypot(g[0] - end[:, 0], g[1] - end[:, 1]) - float(np.hypot(g[0], g[1]))


def _score_visited(inp: ScoringInputs) -> FloatArray:
    """(ours, not in the paper; off by default) sum_j gamma^j [waypoint j on ground the robot drove
    over at least ``visited_min_age_s`` ago] (`semnav.selection.visited`): dead ends not re-entered."""
    xy = inp.trajs_xy
    K, T, _ = xy.shape
    if inp.visited is None or len(inp.visited) == 0:
        return np.zeros(K)
    frame = inp.frame or Pose2D(0.0, 0.0, 0.0)
    hit = inp.visited.visited(xy.reshape(-1, 2), frame, inp.cfg.visited_min_age_s).reshape(K, T)
    return discounted_sum(hit.astype(np.float64), inp.cfg.gamma)


def _score_smoothness(inp: ScoringInputs) -> FloatArray:
    """Total turning along the path from the start heading, sum |delta heading| / pi (not in the
    paper; off by default)."""
    h = _headings(inp.trajs_xy, inp.start_xy, inp.start_yaw_rad)
    return np.abs(np.angle(np.exp(1j * np.diff(h, axis=1)))).sum(axis=1) / np.pi


def _score_length(inp: ScoringInputs) -> FloatArray:
    """Path length [m] (not in the paper; off by default). A negative weight rewards progress."""
    xy = inp.trajs_xy
    K = xy.shape[0]
    pts = np.concatenate([np.broadcast_to(inp.start_xy, (K, 1, 2)), xy], axis=1)
    return np.linalg.norm(np.diff(pts, axis=1), axis=2).sum(axis=1)


SCORERS: dict[str, Scorer] = {
    "semantic": _score_semantic,
    "goal": _score_goal,
    "progress": _score_progress,
    "visited": _score_visited,
    "smoothness": _score_smoothness,
    "length": _score_length,
}


#: Scorers that read the camera (the cost image I_c); the rest are geometric.
CAMERA_SCORERS = frozenset({"semantic"})


def geometric_only(cfg: SelectionConfig) -> SelectionConfig:
    """`cfg` without the scorers that read the camera: the degraded mode's selection, when the
    camera is stale (RELIABILITY #1). J(y') and the keep-out terms it carries drop out; J_goal and
    the other geometric scorers keep their weights."""
    return cfg.model_copy(update={"scorers": [s for s in cfg.scorers if s.name not in CAMERA_SCORERS]})


@dataclass(frozen=True)
class Scores:
    total: FloatArray  # (K,) weighted sum over the configured scorers
    by_scorer: dict[str, FloatArray]  # name -> (K,) unweighted cost
    semantic_terms: FloatArray  # (K, T) c_j, for freezing by the plan switcher
    pixels: WaypointPixels | None = None  # the projection used, for drawing

    def cost(self, name: str) -> FloatArray:
        """(K,) unweighted cost of one scorer, zeros if it is not configured."""
        return self.by_scorer.get(name, np.zeros_like(self.total))


def combine(inp: ScoringInputs, scorers: Sequence[ScorerConfig]) -> tuple[FloatArray, dict[str, FloatArray]]:
    """Run the ordered scorer list; return the weighted total (K,) and each scorer's cost (K,)."""
    K = inp.trajs_xy.shape[0]
    total = np.zeros(K)
    by_name: dict[str, FloatArray] = {}
    for sc in scorers:
        cost = SCORERS[sc.name](inp)
        by_name[sc.name] = cost if sc.name not in by_name else by_name[sc.name] + cost
        total += sc.weight * cost
    return total, by_name


def score_candidates(
    trajs_xy: ArrayLike,
    camera: CameraModel,
    cost_img: NDArray[np.floating],
    goal_xy: ArrayLike,
    cfg: SelectionConfig,
    emap: ElevationMap | None = None,
    keep_out: KeepOutCells | None = None,
    frame: Pose2D | None = None,
    terrain: Terrain | None = None,
    ground: GroundCosts | None = None,
    visited: VisitedCells | None = None,
) -> Scores:
    """Score all K candidates: ground placement, projection, J(y'), J_goal and the other scorers.

    Args:
        trajs_xy: (K, T, 2) candidates in the base frame at capture time of the image [m].
        camera: the camera model; its image size sets the pixel grid of ``cost_img``'s scale.
        cost_img: (h, w) semantic cost image I_c (Eq. vlm_costmap), any resolution.
        goal_xy: (2,) goal in the same base frame [m].
        cfg: gamma, alpha_1, alpha_2, C_u, T_occ, out-of-image cost and the scorer list.
        emap: elevation map for waypoint heights; None puts every waypoint on z = 0.
        keep_out: remembered keep-out cells (odometry frame); None: none.
        frame: the odometry pose whose base frame ``trajs_xy`` are in (None: the odometry frame);
            paths start at its origin.
        terrain: ground heights to place the waypoints on (`selection.terrain_placement`; it
            replaces ``emap``'s placement); None: ``emap`` or z = 0.
        ground: remembered ground costs (`selection.ground_memory_s`) for waypoints out of view;
            None: C_out for each.
        visited: the places the robot has been, for the ``visited`` scorer (None: none).
    """
    xy = _check_trajs(trajs_xy)
    g = np.asarray(goal_xy, dtype=np.float64)
    if g.shape != (2,) or not np.all(np.isfinite(g)):
        raise ValueError(f"goal_xy: expected a finite shape (2,), got {g.shape} {g.tolist()}")
    pixels = project_waypoints(place_on_ground(xy, emap, terrain=terrain, frame=frame), camera)
    sampled = sample_cost_image(cost_img, pixels, camera.image_shape)
    terms = semantic_terms(sampled, cfg, remembered_terms(xy, sampled, ground, frame, pixels))
    paths = np.concatenate([np.zeros((xy.shape[0], 1, 2)), xy], axis=1)  # (K, T+1, 2)
    extra = keep_out_terms(paths, keep_out, frame or Pose2D(0.0, 0.0, 0.0), cfg)
    if extra is not None:
        terms = terms + extra
    inp = ScoringInputs(xy, g, terms, cfg, frame=frame, visited=visited)
    total, by_name = combine(inp, cfg.scorers)
    return Scores(total, by_name, terms, pixels)


def select(total: ArrayLike, feasible: ArrayLike) -> int | None:
    """y* = argmin of the total cost over the feasible set, Eq. (selection-cost-function).

    Returns None when no candidate is feasible (the runtime then turns in place). A candidate with
    a non-finite cost is never selected.
    """
    c = np.asarray(total, dtype=np.float64)
    f = np.asarray(feasible, dtype=bool)
    if c.shape != f.shape or c.ndim != 1:
        raise ValueError(f"total and feasible: expected equal shapes (K,), got {c.shape} and {f.shape}")
    ok = f & np.isfinite(c)
    if not ok.any():
        return None
    return int(np.argmin(np.where(ok, c, np.inf)))
