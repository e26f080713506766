"""What the runtime tasks share: the slot board built from the rate table, and the value types.

Input slots take their staleness timeouts from `rates.inputs`; intermediate results from the rate
of the task that writes them (fresh = younger than two of its periods, at least the timeout of
its own inputs) and the plan from `safety.plan_timeout_s`.
"""

from __future__ import annotations

import bisect
import functools
import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from runtime.clock import Clock
from runtime.slots import SlotBoard
from semnav.config.schema import RootConfig
from semnav.control.obstacles import ObstacleMap
from semnav.data.voxel import voxelise
from semnav.geometry import Pose2D, planar_to_matrix4, transform_points3
from semnav.selection.collision import FootprintMap, footprint_max_map
from semnav.selection.elevation import ElevationMap
from semnav.selection.ground_memory import GroundCosts
from semnav.selection.keepout import KeepOutCells
from semnav.selection.terrain import Terrain
from semnav.selection.visited import VisitedCells

INPUTS = ("lidar", "camera", "odom", "gps")
EVENTS = ("goal", "gps_goal", "camera_info", "gt_classes")


def make_board(cfg: RootConfig, clock: Clock) -> SlotBoard:
    r = cfg.rates
    b = SlotBoard(clock)
    for name in INPUTS:
        b.add(name, getattr(r.inputs, name).timeout_s)
    b.add("goal", None)
    b.add("gps_goal", None)
    b.add("camera_info", None)
    b.add("gt_classes", r.inputs.camera.timeout_s)
    b.add("observation", max(2.0 / r.tasks.observation_hz, r.inputs.lidar.timeout_s))
    b.add("elevation", max(2.0 / r.tasks.observation_hz, r.inputs.lidar.timeout_s))
    b.add("cost_image", max(2.0 / r.tasks.segmentation_hz, r.inputs.camera.timeout_s))
    # The generator writes candidates at every step; "no new plan for too long" (RELIABILITY #2)
    # is this slot going stale, whatever the re-evaluation does to the plan in between.
    b.add("candidates", cfg.safety.plan_timeout_s)
    b.add("plan", None)  # semnav.selection.switching.ExecutingPlan
    b.add("recovery", None)
    b.add("command", None)
    b.add("goal_state", None)
    b.add("status", None)
    return b


class PoseHistory:
    """Odometry poses by sensor stamp, to place a cloud or an image at the pose it was taken from.

    Sensors arrive late (a LiDAR scan after its rotation, an image after encoding and transport);
    the pose at arrival is not the pose at capture. `at(stamp)` interpolates between the two
    odometry messages around `stamp` and clamps outside the kept window (the newest or oldest).
    """

    def __init__(self, maxlen: int = 200):
        self._t: deque[float] = deque(maxlen=maxlen)
        self._p: deque[tuple[float, float, float]] = deque(maxlen=maxlen)

    def append(self, stamp_s: float, pose: Pose2D) -> None:
        if self._t and stamp_s <= self._t[-1]:
            return  # out of order or repeated: keep the history monotonic
        self._t.append(stamp_s)
        self._p.append((pose.x_m, pose.y_m, pose.yaw_rad))

    def at(self, stamp_s: float) -> Pose2D | None:
        if not self._t:
            return None
        t = self._t
        if stamp_s >= t[-1]:
            return Pose2D(*self._p[-1])
        if stamp_s <= t[0]:
            return Pose2D(*self._p[0])
        k = bisect.bisect_right(t, stamp_s)  # t[k-1] <= stamp < t[k]
        a, b = self._p[k - 1], self._p[k]
        f = (stamp_s - t[k - 1]) / (t[k] - t[k - 1])
        dyaw = math.atan2(math.sin(b[2] - a[2]), math.cos(b[2] - a[2]))
        return Pose2D(a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * dyaw)


@dataclass(frozen=True)
class VoxelSettings:
    voxel_m: float  # model.voxel_m
    n_points: int  # N_p
    max_range_m: float | None  # labels.cloud_max_range_m: cropped as the training clouds were


class StoredCloud:
    """One LiDAR cloud in the base frame of the pose it was taken at, voxelised when first read.

    Its voxel sample is drawn from its own generator (seeded by the task's seed and the cloud's
    sequence number), so when, or in which thread, it is voxelised changes nothing. Two threads
    that read it at once both compute the same array; either result is kept.
    """

    __slots__ = ("_vox", "points", "pose", "seed")

    def __init__(self, points: NDArray[np.float32], pose: Pose2D, seed: tuple[int, int]):
        self.points = points  # (M, 4) finite, base frame at `pose`; never written
        self.pose = pose
        self.seed = seed
        self._vox: NDArray[np.float32] | None = None

    def voxelised(self, vs: VoxelSettings) -> NDArray[np.float32]:
        """(N_p, 4) float32 (zeros for an empty cloud)."""
        vox = self._vox
        if vox is None:
            rng = np.random.default_rng(self.seed)
            vox, _ = voxelise(self.points, vs.voxel_m, vs.n_points, rng, vs.max_range_m)
            self._vox = vox
        return vox


@dataclass(frozen=True)
class CloudStack:
    """NaVAE's LiDAR input (Sec. III-A.1), built only when a reader asks for it.

    The observation task runs at the LiDAR's rate (10 Hz) and the generator at 0.5 Hz, so building
    the (N_l, N_p, 4) stack at every scan would voxelise ~17 of every 20 clouds for nothing.
    """

    clouds: tuple[StoredCloud, ...]  # the last N_l or fewer, oldest first
    n_l: int
    settings: VoxelSettings

    def in_frame(self, pose: Pose2D) -> NDArray[np.float32]:
        """(N_l, N_p, 4) voxelised, in the base frame of `pose`, oldest first. Before N_l clouds
        exist the oldest is repeated, so the network sees real points, not zeros."""
        n_l, n_p = self.n_l, self.settings.n_points
        out = np.zeros((n_l, n_p, 4), np.float32)
        first = n_l - len(self.clouds)
        for k, c in enumerate(self.clouds):
            vox = c.voxelised(self.settings)
            out[first + k] = (
                vox if c.pose == pose else transform_points3(vox, planar_to_matrix4(c.pose.relative_to(pose)))
            )
        if self.clouds:
            out[:first] = out[first]
        return out


@dataclass(frozen=True)
class Observation:
    """Observation processing's output: NaVAE's inputs at one instant.

    `clouds` is computed on first read (`CloudStack.in_frame`), in the reader's thread.
    """

    pose: Pose2D  # odom pose of the current base frame
    stamp: float  # monotonic time [s]
    cloud_stack: CloudStack  # NaVAE's LiDAR input, built when `clouds` is first read
    states: NDArray[np.float32]  # (S, 4) x, y, vx, vy in the current base frame, oldest first
    goal_odom: tuple[float, float] | None
    goal_polar: tuple[float, float] | None  # (rho [m], theta [rad]) in the robot frame
    n_clouds: int  # how many real clouds are behind `clouds` (< N_l right after start)
    detour: bool = False  # strayed past the detour budget: J_goal pulls harder (selection.detour)
    # the point the selection scores toward: a route's look-ahead point (semnav.route), else the goal
    target_odom: tuple[float, float] | None = None
    visited: VisitedCells | None = None  # the places the robot has been (the `visited` scorer)

    @property
    def scoring_goal(self) -> tuple[float, float] | None:
        """The goal J_goal and the progress scorer measure to (odometry frame)."""
        return self.target_odom if self.target_odom is not None else self.goal_odom

    @functools.cached_property
    def clouds(self) -> NDArray[np.float32]:
        """(N_l, N_p, 4) voxelised, in the current base frame, oldest first.

        Read only in the generator's worker (runtime.candidates). On Python 3.11 a cached_property
        holds one lock for all instances, so a second reader elsewhere (never the event loop)
        would wait for the first one's voxelising."""
        return self.cloud_stack.in_frame(self.pose)


@dataclass(frozen=True)
class ElevationState:
    map: ElevationMap  # in the base frame of `pose`
    obstacles: ObstacleMap
    pose: Pose2D
    stamp: float
    seen_s: NDArray[np.float32] | None = None  # (n_x, n_y) when each height was seen; -inf never
    # `footprint_max_map` of `map`, with its hole map, computed once by the observation task
    # (None: hand-made; `footprint_of` computes it)
    footprint: FootprintMap | None = None
    # unknown.mode holes: the hole cells found by this scan and remembered from earlier ones
    # (`semnav.control.obstacles.remember_holes`), counted in `footprint` and `obstacles`
    holes: ObstacleMap | None = None


def footprint_of(elev: ElevationState, footprint_m: float) -> FootprintMap:
    """The footprint map of `elev` (Eq. filtro-col's z_i): the observation task's, else computed."""
    if elev.footprint is not None:
        return elev.footprint
    return footprint_max_map(elev.map, footprint_m)

    @functools.cached_property
    def terrain(self) -> Terrain:
        """The map's ground heights for waypoint placement (`selection.terrain_placement`), made
        once per map, in the first reader's thread."""
        return Terrain.of(self.map, self.pose)


def terrain_for(elev: ElevationState | None, cfg: RootConfig) -> Terrain | None:
    """The terrain to place waypoints on: the elevation map's with `selection.terrain_placement`,
    else None (z = 0)."""
    return elev.terrain if elev is not None and cfg.selection.terrain_placement else None


@dataclass(frozen=True)
class CostImage:
    """Segmentation's output: I_c aligned with the camera image it came from."""

    cost: NDArray[np.float32]  # (H, W)
    pose: Pose2D  # odom pose of the base when the image was taken
    stamp: float
    backend: str
    image_seq: int
    keep_out: KeepOutCells | None = None  # remembered keep-out cells (odometry frame)
    ground: GroundCosts | None = None  # remembered ground costs (selection.ground_memory_s)


@dataclass(frozen=True)
class CandidateSet:
    trajs_odom: NDArray[np.float64]  # (K, T, 2)
    feasible: NDArray[np.bool_]  # (K,)
    first_collision: NDArray[np.int64]  # (K,) -1 = none
    cost: NDArray[np.float64]  # (K,) total; inf where infeasible
    best: int | None
    pose: Pose2D
    stamp: float
    cost_image_seq: int
    source: str = ""  # "navae" | "arcs"
    trajs_base: NDArray[np.float64] | None = None  # (K, T, 2) in the base frame of `pose`


@dataclass(frozen=True)
class RecoveryRequest:
    id: int
    angle_rad: float  # signed; + = counter-clockwise
    started: float


@dataclass(frozen=True)
class GoalState:
    reached: bool
    distance_m: float | None
