"""The config schema: one frozen pydantic model per block of config.yaml.

Every parameter of the paper (../shared/SPEC.md) has a field here, with its unit in the name or the
comment. Every rule lives on the models, so loading a file, `--set`, and a live prompt update
(`runtime.assembly.Runtime.set_prompts`) apply the same checks: ranges and types on the fields,
rules between fields of one block in that block's validator, and rules that span blocks (staleness
against the rate table, keep-out classes against the class list) in `RootConfig`'s. The simulator's
section (`sim`) lives in semnav/config/sim.py.
"""

from __future__ import annotations

import math
import string
from collections.abc import Sequence
from typing import Literal

from pydantic import Field, ValidationError, field_validator, model_validator
from pydantic_core import InitErrorDetails, PydanticCustomError

from semnav.config.base import Section
from semnav.config.sim import OdometryNoise as OdometryNoise  # re-exported: the path most modules use
from semnav.config.sim import SimConfig as SimConfig
from semnav.config.sim import WorldProfile as WorldProfile
from semnav.frames import (
    BASE,
    CAMERA,
    LIDAR,
    ODOM,
    matrix_from_pose,
    quaternion_problem,
    resolve_chain,
    rigid_problem,
)

#: The largest class cost accepted (config and live updates). The paper's costs are 0-4 and the
#: keep-out term adds 20; a bound keeps J (Eq. selection-cost-function, a float32 sum over the
#: waypoints) finite and still able to resolve the hysteresis epsilon (float32 spacing near
#: 12 x 1000 is 0.001), where 1e308 turned every candidate's cost into inf.
MAX_CLASS_COST = 1000.0

#: One rule that a model's validator found broken: (location inside the model, reason).
Problem = tuple[tuple[str | int, ...], str]


def raise_problems(model: str, problems: Sequence[Problem]) -> None:
    """Raise every problem at once as a ValidationError, each at its own field path.

    A ValidationError raised in a validator is nested under the model's own path, so the loader
    prints e.g. `rates.inputs.odom.timeout_s: must be ...` for a rule of `InputRate`.
    """
    if problems:
        raise ValidationError.from_exception_data(
            model,
            [
                InitErrorDetails(
                    type=PydanticCustomError("rule", "{reason}", {"reason": why}), loc=loc, input=None
                )
                for loc, why in problems
            ],
        )


def template_problems(template: str) -> list[str]:
    """A prompt template must hold exactly one empty `{}` field, where the class name goes."""
    try:
        fields = [f for _, f, _, _ in string.Formatter().parse(template) if f is not None]
    except ValueError as exc:
        return [f"not a valid format string ({exc}): {template!r}"]
    if fields != [""]:
        return [f"needs exactly one '{{}}' placeholder for the class name, got {template!r}"]
    return []


def _rigid(v: list[list[float]]) -> list[list[float]]:
    problem = rigid_problem(v)  # the one rigid-transform check (semnav.frames), as frames.transforms use
    if problem is not None:
        raise ValueError(problem)
    return v


# --------------------------------------------------------------------------------------------------
# Logging
# --------------------------------------------------------------------------------------------------
class LoggingConfig(Section):
    level: Literal["debug", "info", "warning", "error"] = "info"
    # auto: readable on a terminal, JSON lines otherwise (journald); console/json force one.
    format: Literal["auto", "console", "json"] = "auto"


# --------------------------------------------------------------------------------------------------
# The one rate table
# --------------------------------------------------------------------------------------------------
class TaskRates(Section):
    """Rate of every runtime task [Hz]. The paper: f_gen 0.5, f_clip 2.5, local planner 50."""

    observation_hz: float = Field(10.0, gt=0)
    generator_hz: float = Field(0.5, gt=0)
    segmentation_hz: float = Field(2.5, gt=0)
    reevaluation_hz: float = Field(2.5, gt=0)
    planner_hz: float = Field(50.0, gt=0)
    status_hz: float = Field(1.0, gt=0)
    outputs_hz: float = Field(2.0, gt=0)  # plan / candidates / cost image for tools


class InputRate(Section):
    """Expected rate of a sensor stream and its staleness timeout."""

    rate_hz: float = Field(gt=0)
    timeout_s: float = Field(gt=0)  # older than this = stale; must be >= 2 periods

    @model_validator(mode="after")
    def _two_periods(self) -> InputRate:
        period = 1.0 / self.rate_hz
        if self.timeout_s < 2 * period:
            why = f"must be >= 2 input periods ({2 * period:g} s at {self.rate_hz:g} Hz) (got {self.timeout_s:g})"
            raise_problems("InputRate", [(("timeout_s",), why)])
        return self


class InputRates(Section):
    lidar: InputRate = InputRate(rate_hz=10.0, timeout_s=1.0)
    camera: InputRate = InputRate(rate_hz=10.0, timeout_s=1.0)
    odom: InputRate = InputRate(rate_hz=50.0, timeout_s=0.2)  # 10 periods (RELIABILITY #1)
    gps: InputRate = InputRate(rate_hz=5.0, timeout_s=2.0)


class RatesConfig(Section):
    tasks: TaskRates = TaskRates()
    inputs: InputRates = InputRates()


# --------------------------------------------------------------------------------------------------
# Robot and sensors
# --------------------------------------------------------------------------------------------------
class RobotConfig(Section):
    """Husarion Panther-like differential drive."""

    height_m: float = Field(0.8, gt=0)  # canopy cut = canopy_factor x height
    footprint_m: float = Field(0.9, gt=0)  # d_foot: side of the square footprint
    max_speed_mps: float = Field(2.0, gt=0)  # also the velocity normaliser of NaVAE
    min_speed_mps: float = Field(-0.5, le=0)  # reverse limit
    max_yaw_rate_radps: float = Field(1.5, gt=0)
    max_accel_mps2: float = Field(1.0, gt=0)
    max_yaw_accel_radps2: float = Field(3.0, gt=0)


Matrix4 = list[list[float]]


class LidarIntakeConfig(Section):
    """Cleaning of every decoded LiDAR cloud before it is used (semnav.lidar_intake)."""

    # Rows whose x, y, z are all exactly 0 in the frame the cloud arrives in are no-return pixels
    # (Ouster drivers publish an organised cloud with zeros there) and are dropped.
    drop_zeros: bool = True
    # Returns inside this base-frame box are the robot's own body and are dropped:
    # [x_min, x_max, y_min, y_max, z_min, z_max] [m]; null: the robot's square footprint and its
    # height (robot.footprint_m, robot.height_m) grown by body_margin_m on every side.
    body_box_m: tuple[float, float, float, float, float, float] | None = None
    body_margin_m: float = Field(0.1, ge=0)
    # Ground-plane check: the median over azimuth sectors of each sector's lowest return between
    # these horizontal ranges from the base origin [m] should sit at z = 0 in the base frame.
    ground_ring_m: tuple[float, float] = (1.0, 8.0)
    ground_warn_m: float = Field(0.2, gt=0)  # |ground z| beyond this warns (lidar.T_base_lidar?) [m]

    @field_validator("body_box_m")
    @classmethod
    def _box_ordered(
        cls, v: tuple[float, float, float, float, float, float] | None
    ) -> tuple[float, float, float, float, float, float] | None:
        if v is not None and not (v[0] < v[1] and v[2] < v[3] and v[4] < v[5]):
            raise ValueError(
                f"must be [x_min, x_max, y_min, y_max, z_min, z_max], each min < max (got {list(v)})"
            )
        return v

    @field_validator("ground_ring_m")
    @classmethod
    def _ring_ordered(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not 0 <= v[0] < v[1]:
            raise ValueError(f"must be 0 <= near < far (got {list(v)})")
        return v


class LidarConfig(Section):
    """Ouster OS1-64-like spinning LiDAR."""

    beams: int = Field(64, gt=0)
    vertical_fov_deg: float = Field(33.2, gt=0, le=180)  # +-16.6 deg
    # Elevation of the vertical field of view's centre [deg]: 0 for an OS1 (+-16.6 deg); about
    # -11.4 for an HDL-64E (+2 to -24.8 deg).
    vertical_center_deg: float = Field(0.0, ge=-90, le=90)
    columns: Literal[512, 1024, 2048] = 1024
    min_range_m: float = Field(0.3, ge=0)
    max_range_m: float = Field(60.0, gt=0)
    dropout: float = Field(0.02, ge=0, le=1)  # fraction of returns dropped at random
    range_noise_m: float = Field(0.01, ge=0)
    # base <- lidar transform (4x4, row-major): the LiDAR's pose in the robot base frame.
    T_base_lidar: Matrix4 = Field(
        default_factory=lambda: [
            [1.0, 0.0, 0.0, 0.1],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.85],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )
    intake: LidarIntakeConfig = LidarIntakeConfig()

    _rigid_extrinsics = field_validator("T_base_lidar")(_rigid)

    @model_validator(mode="after")
    def _range_ordered(self) -> LidarConfig:
        if not self.min_range_m < self.max_range_m:
            raise_problems("LidarConfig", [(("min_range_m",), "must be below lidar.max_range_m")])
        return self


class CameraConfig(Section):
    """Pinhole camera with plumb-bob distortion; one model for projection and rendering."""

    width_px: int = Field(640, gt=0)
    height_px: int = Field(480, gt=0)
    fx: float = Field(320.0, gt=0)
    fy: float = Field(320.0, gt=0)
    cx: float = 320.0
    cy: float = 240.0
    distortion: list[float] = Field(default=[0.0, 0.0, 0.0, 0.0, 0.0])  # k1 k2 p1 p2 k3

    # T_rc: robot (base) -> camera optical frame, y_cam = T_rc y_robot (Eq. projection).
    # Default: camera 0.35 m ahead of the base origin, 0.9 m up, pitched 8 deg down.
    T_rc: Matrix4 = Field(
        default_factory=lambda: [
            [0.0, -1.0, 0.0, 0.0],
            [-0.139173, 0.0, -0.990268, 0.939952],
            [0.990268, 0.0, -0.139173, -0.221338],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )

    _rigid_extrinsics = field_validator("T_rc")(_rigid)

    @field_validator("distortion")
    @classmethod
    def _five_coefficients(cls, v: list[float]) -> list[float]:
        if len(v) != 5:
            raise ValueError(f"needs 5 coefficients k1 k2 p1 p2 k3 (got {len(v)})")
        return v


class FrameTransform(Section):
    """parent <- frame, as a 4x4 `matrix` or a `translation_m` and a unit `rotation_quat_xyzw`
    (geometry_msgs/Transform: p_parent = R p_frame + t). A bare 4x4 list is read as `matrix`."""

    parent: str | None = None  # None: the base (frames.transforms) or the odometry frame (odom_transforms)
    matrix: Matrix4 | None = None
    translation_m: list[float] = Field(default_factory=lambda: [0.0, 0.0, 0.0])
    rotation_quat_xyzw: list[float] = Field(default_factory=lambda: [0.0, 0.0, 0.0, 1.0])

    @model_validator(mode="before")
    @classmethod
    def _bare_matrix(cls, data: object) -> object:
        return {"matrix": data} if isinstance(data, list) else data

    @model_validator(mode="after")
    def _rigid(self) -> FrameTransform:
        if self.matrix is not None:
            if {"translation_m", "rotation_quat_xyzw"} & self.model_fields_set:
                raise ValueError("give matrix or translation_m / rotation_quat_xyzw, not both")
            problem = rigid_problem(self.matrix)
            if problem is not None:
                raise ValueError(f"matrix {problem}")
            return self
        if len(self.translation_m) != 3 or not all(math.isfinite(v) for v in self.translation_m):
            raise ValueError(f"translation_m must be 3 finite values x, y, z [m] (got {self.translation_m})")
        problem = quaternion_problem(self.rotation_quat_xyzw)
        if problem is not None:
            raise ValueError(problem)
        return self

    def matrix4(self) -> list[list[float]]:
        """The (4, 4) parent <- frame transform."""
        if self.matrix is not None:
            return self.matrix
        return matrix_from_pose(self.translation_m, self.rotation_quat_xyzw).tolist()


def _default_sensor_frames() -> dict[str, FrameTransform]:
    return {
        "os_sensor": FrameTransform(parent="lidar"),
        # The Ouster driver's lidar_to_sensor_transform: os_lidar is os_sensor turned 180 deg about z,
        # 36.18 mm up (OS1; its beam origin).
        "os_lidar": FrameTransform(
            parent="os_sensor", translation_m=[0.0, 0.0, 0.03618], rotation_quat_xyzw=[0.0, 0.0, 1.0, 0.0]
        ),
        "velodyne": FrameTransform(parent="lidar"),
        "camera_color_optical_frame": FrameTransform(parent="camera"),
    }


class FramesConfig(Section):
    """Frame ids and stamps of the inputs, checked at intake (RELIABILITY #16; semnav/frames.py).

    Built-in frames: the base (base_frame, base_aliases and `base`: identity), `lidar`
    (lidar.T_base_lidar) and `camera` (the inverse of camera.T_rc, its optical frame).
    """

    base_frame: str = Field("base_link", min_length=1)
    base_aliases: list[str] = Field(default_factory=lambda: ["base_footprint"])  # taken as the base itself
    odom_frame: str = Field("odom", min_length=1)
    odom_aliases: list[str] = Field(default_factory=list)
    # base <- frame for the frames a cloud or an image may come in; parent None: the base.
    transforms: dict[str, FrameTransform] = Field(default_factory=_default_sensor_frames)
    # odom <- frame for the frames a goal may come in (e.g. map); a goal in any other frame is refused.
    odom_transforms: dict[str, FrameTransform] = Field(default_factory=dict)
    # A LiDAR, camera, odometry or GPS stamp older or newer than this is refused [s]; None: unchecked.
    stamp_tolerance_s: float | None = Field(0.5, gt=0)
    # What a stamp is compared with: wall (epoch), monotonic (the clock's now: the simulator), auto
    # (whichever of the two it is nearer; they are ~1.7e9 s apart).
    stamp_clock: Literal["auto", "wall", "monotonic"] = "auto"
    # Odometry |x| or |y| beyond this is refused [m] (the decoder refuses beyond 1e7 m in any case).
    max_odom_position_m: float = Field(1.0e6, gt=0, le=1.0e7)

    @model_validator(mode="after")
    def _chains(self) -> FramesConfig:
        eye = [[1.0 if i == j else 0.0 for j in range(4)] for i in range(4)]
        base_roots = {n: eye for n in {BASE, self.base_frame, *self.base_aliases, LIDAR, CAMERA}}
        odom_roots = {n: eye for n in {ODOM, self.odom_frame, *self.odom_aliases}}
        for key, entries, roots, default in (
            ("transforms", self.transforms, base_roots, self.base_frame),
            ("odom_transforms", self.odom_transforms, odom_roots, self.odom_frame),
        ):
            try:
                resolve_chain({n: (t.parent, t.matrix4()) for n, t in entries.items()}, roots, default)
            except ValueError as err:
                raise ValueError(f"{key}: {err}") from None
        both = {self.base_frame, *self.base_aliases, BASE} & {self.odom_frame, *self.odom_aliases, ODOM}
        if both:
            raise ValueError(f"{', '.join(sorted(both))}: named both a base and an odometry frame")
        return self


# --------------------------------------------------------------------------------------------------
# Trajectory selection (Sec. III-B)
# --------------------------------------------------------------------------------------------------
class SupportConfig(Section):
    """Least support of a cell's height (semnav.selection.elevation): the smallest obstacle face that
    must be seen, face_m (width, height), gives at horizontal range r about
    face_w face_h / (r^2 d_az d_el) returns with the LiDAR's angular steps; a cell's height is its
    highest return with at least max(min_returns, fill x that) returns of its 3x3 cells at or above
    it less face_h, times the cloud's density (its points over a full scan's, for decimated
    clouds). A stray return (the robot's body, dust) is not an obstacle."""

    face_m: tuple[float, float] = (0.05, 0.1)  # smallest obstacle face: width, height [m]
    fill: float = Field(0.5, ge=0, le=1)  # share of that face's returns required (dropout, edges)
    min_returns: int = Field(2, ge=1)  # at every range

    @field_validator("face_m")
    @classmethod
    def _positive(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not (v[0] > 0 and v[1] > 0):
            raise ValueError(f"must be positive (got {list(v)})")
        return v


class ElevationConfig(Section):
    """Forward-facing elevation map: max height per cell, unknown where no return."""

    length_m: float = Field(18.0, gt=0)  # along x (forward)
    width_m: float = Field(18.0, gt=0)  # along y, centred on the robot
    x_min_m: float = -1.0  # rear edge, so the footprint at the origin is on the map
    resolution_m: float = Field(0.1, gt=0)
    canopy_factor: float = Field(1.5, gt=0)  # points above factor x robot height are ignored
    # The local planner's obstacle cells that the newest scan does not see stay for this long [s]
    # (moved with odometry): the LiDAR's near blind ring (~2.8 m for an OS1-64 at 0.85 m) would
    # otherwise forget an obstacle just as the robot reaches it. 0 = single-scan obstacles.
    memory_s: float = Field(3.0, ge=0)
    # Cells the newest scan leaves unknown take the heights earlier scans saw there, moved with
    # odometry, for this long [s] (semnav.selection.elevation.carry_forward). 0 = newest scan only.
    fill_s: float = Field(2.0, ge=0)
    support: SupportConfig = SupportConfig()


class UnknownPolicy(Section):
    """What an unknown elevation cell means to the collision filter."""

    # holes: footprints holding a drop block: along a ray, unseen ground longer than two ring
    # spacings whose far side comes back up and that no line of sight hides
    # (semnav.selection.collision.gap_cells: a hole or ditch), and the same hole cells are
    # obstacles of the local planner's map (semnav.control.obstacles)
    mode: Literal["free", "blocked", "blocked_beyond", "blocked_near", "holes"] = "holes"
    range_m: float = Field(12.0, gt=0)  # for blocked_beyond: unknown cells farther than this block
    # for blocked_near: unknown footprints at near_m[0] < r <= near_m[1] from the robot block. There
    # the LiDAR sees flat ground in every footprint, so no return means a drop (hole, ditch) or a
    # shadow; inside near_m[0] lies its blind ring, beyond near_m[1] its rings are too far apart.
    near_m: tuple[float, float] = (3.0, 7.0)
    # holes: the hole cells found stay for this long [s], moved with odometry, until a scan returns
    # from one at ground level (runtime/tasks/observation.py). A hole 3-8 m ahead passes into the
    # blind ring, where no scan can see it, seconds before the robot reaches it; the local
    # planner's 3 s obstacle memory (elevation.memory_s) forgot it first: eval route 2, 152 s.
    hole_memory_s: float = Field(20.0, ge=0)

    @field_validator("near_m")
    @classmethod
    def _ordered(cls, v: tuple[float, float]) -> tuple[float, float]:
        if not 0 <= v[0] < v[1]:
            raise ValueError(f"must be 0 <= near < far (got {list(v)})")
        return v


class CollisionConfig(Section):
    """Eq. (filtro-col): discard a trajectory if any slope theta_i > theta_max."""

    theta_max_deg: float = Field(25.0, gt=0, lt=90)
    densify_step_m: float = Field(0.1, gt=0)  # arc-length sampling step along each path [m]
    # z_{i-1} is read this far behind z_i along the path [m] (one robot length): the robot's pitch.
    slope_baseline_m: float = Field(0.9, gt=0)
    # A map cell whose returns span more than this in height holds a vertical face [m]. A sample
    # whose footprint holds one, with no ground known within the baseline before it, measures its
    # slope from the last known ground over the baseline (not over the whole unseen gap).
    face_min_m: float = Field(0.1, gt=0)
    # Unknown cells in the LiDAR's blind ring (where its lowest beam meets no level ground) are
    # level ground at the height last known (the robot's own, z = 0), for the same baseline rule.
    blind_ring_level: bool = True
    unknown: UnknownPolicy = UnknownPolicy()


class ScorerConfig(Section):
    name: Literal["semantic", "goal", "progress", "visited", "smoothness", "length"]
    weight: float = 1.0

    @field_validator("weight")
    @classmethod
    def _finite(cls, v: float) -> float:
        if not math.isfinite(v):
            raise ValueError(f"must be finite (got {v})")
        return v


class SelectionConfig(Section):
    """Semantic and goal costs (Eq. selection-cost-function) and the update policy (Sec. III-B.4)."""

    gamma: float = Field(0.8, gt=0, le=1)  # discount per waypoint
    alpha1: float = Field(4.0, ge=0)  # goal distance weight
    alpha2: float = Field(0.2, ge=0)  # final heading weight
    # J_goal measures distance to the goal, or to a point this far toward it when the goal is
    # farther (a carrot on the straight line); null: the goal itself, as the paper [m]
    goal_horizon_m: float | None = Field(None, gt=0)
    # Detour bound (ours, semnav/selection/detour.py): once the robot is this much farther from the
    # goal than the closest it has been, J_goal measures to a point detour_horizon_m toward the
    # goal until the robot is closer than ever; null: no bound, as the paper [m]
    detour_budget_m: float | None = Field(15.0, gt=0)
    detour_horizon_m: float = Field(20.0, gt=0)
    occlusion_cost: float = Field(2.0, ge=0)  # C_u
    occlusion_threshold: float = 2.0  # T_occ: a waypoint whose I_c > T_occ is occluded
    out_of_image_cost: float = Field(2.0, ge=0)  # waypoints behind the camera or off the image
    hysteresis: float = Field(0.5, ge=0)  # epsilon: switch only if J_new < J_curr - epsilon
    # (ours) a margin that grows with the costs: switch only if J_new < J_curr - epsilon
    # - hysteresis_rel min(J'(y_curr), J'(y_new)), the cheaper plan's semantic cost; 0: the paper's
    # epsilon alone
    hysteresis_rel: float = Field(0.0, ge=0, lt=1)
    # (ours) a plan is finished once its last waypoint is within this distance of the robot, or all
    # but its last waypoint are passed (a new best then replaces it); 0: only when every waypoint
    # is passed, as before [m]
    plan_finish_radius_m: float = Field(0.0, ge=0)
    policy: Literal["async", "fixf"] = "async"
    # (ours) waypoints put on the elevation map's ground (each cell's lowest return; unknown cells
    # on the plane through the known ones) before projection, in the generator and the
    # re-evaluation alike; false: on z = 0 of the base frame
    terrain_placement: bool = False
    # (ours) ground cost memory (semnav/selection/ground_memory.py): the c_j of ground seen in the
    # camera kept in an odometry-frame grid for ground_memory_s and read for waypoints now in front
    # of the camera but off the image; C_out for the rest. 0: off (C_out for every unseen one)
    ground_memory_s: float = Field(0.0, ge=0)
    ground_memory_cell_m: float = Field(0.5, gt=0)  # the memory's cell side [m]
    ground_memory_range_m: float = Field(15.0, gt=0)  # ground farther from the camera is not kept [m]
    # (ours) the "progress" scorer's goal: a route's look-ahead point this far along the route
    # past the robot's nearest point on it (a route comes with the goal, semnav.route) [m]
    route_lookahead_m: float = Field(15.0, gt=0)
    # (ours) the "visited" scorer's memory (semnav/selection/visited.py): odometry-frame cells the
    # robot stood in, forgotten visited_memory_s after; waypoints in cells visited at least
    # visited_min_age_s ago count (kept only when the scorer is in the list)
    visited_cell_m: float = Field(2.0, gt=0)
    visited_memory_s: float = Field(600.0, gt=0)
    visited_min_age_s: float = Field(30.0, ge=0)
    # Keep-out classes (this project's addition, semnav/selection/keepout.py): ground-level classes
    # the robot must not enter (holes, ditches, water). Their pixels are put on the ground and
    # remembered; a path segment (or its footprint's sides) that comes near one adds keep_out_cost
    # to its c_j.
    keep_out_classes: list[str] = Field(default_factory=lambda: ["hole"])
    keep_out_cost: float = Field(20.0, ge=0)  # added to c_j of a segment that touches a cell
    keep_out_margin_m: float = Field(0.6, ge=0)  # side lines' offset from the path [m]
    keep_out_step_m: float = Field(0.25, gt=0)  # sample spacing along each segment [m]
    keep_out_cell_m: float = Field(0.1, gt=0)  # remembered cells' size [m]
    keep_out_memory_s: float = Field(10.0, ge=0)  # a cell is forgotten this long after last seen
    keep_out_min_frames: int = Field(2, ge=1)  # a cell counts once seen in this many frames
    keep_out_range_m: float = Field(10.0, gt=0)  # keep-out pixels farther on the ground are ignored
    scorers: list[ScorerConfig] = Field(
        default_factory=lambda: [ScorerConfig(name="semantic"), ScorerConfig(name="goal")]
    )


# --------------------------------------------------------------------------------------------------
# Segmentation (Sec. III-B.2)
# --------------------------------------------------------------------------------------------------
class ClassCost(Section):
    """One prompt class and its cost c_i (the C of Eq. vlm_costmap): finite, 0..MAX_CLASS_COST."""

    name: str = Field(min_length=1)
    cost: float = Field(ge=0, le=MAX_CLASS_COST, allow_inf_nan=False)

    @field_validator("name")
    @classmethod
    def _not_blank(cls, v: str) -> str:
        if not v.strip():
            raise ValueError("must not be blank")
        return v


def _default_classes() -> list[ClassCost]:
    costs = {
        "pavement": 0.0,
        "grass": 2.0,
        "tree": 3.0,
        "wall": 3.0,
        "stairs": 3.0,
        "person": 3.0,
        "hole": 3.0,
        "sky": 4.0,
    }
    return [ClassCost(name=k, cost=v) for k, v in costs.items()]


class ClipSegConfig(Section):
    model: str = "CIDAS/clipseg-rd64-refined"  # a hub id or a local directory
    cache_dir: str | None = None  # None: the Hugging Face default cache (HF_HUB_CACHE / HF_HOME)
    allow_download: bool = False  # fetch at start-up when not cached (never with HF_HUB_OFFLINE)
    input_size_px: int = Field(352, gt=0)  # square model input; a multiple of the patch size (16)
    output_size_px: int = Field(352, gt=0)  # per-class map resolution before resizing to the image
    # The CPU inference path (semnav.perception.clipseg_paths): either "auto" times every available
    # path at start-up and keeps the fastest whose logits agree with torch fp32.
    backend: Literal["auto", "torch", "onnxruntime", "openvino"] = "auto"
    precision: Literal["auto", "fp32", "bf16", "fp16", "int8"] = "auto"
    max_rel_logit_diff: float = Field(0.05, gt=0.0, le=1.0)  # agreement guard of a path (of the range)
    select_calls: int = Field(2, ge=1, le=50)  # timed calls per path at start-up
    # The ONNX export and the start-up choice kept on disk (semnav.perception.clipseg_cache), keyed
    # by the weights, model config, input size, candidates, prompts, CPU and package versions.
    path_cache: bool = True
    path_cache_dir: str | None = None  # None: $XDG_CACHE_HOME/semnav/clipseg, else ~/.cache/semnav/clipseg
    device: Literal["auto", "cpu", "cuda"] = "auto"
    threads: int = Field(2, ge=1)  # torch intra-op threads
    channels_last: bool = True  # memory format of the convolutions


class OracleConfig(Section):
    """Noise of the ground-truth segmenter used in simulation (never used unless configured)."""

    pixel_flip_prob: float = Field(0.01, ge=0, le=1)  # per pixel, to a random other class
    blobs_per_frame: float = Field(0.5, ge=0)  # mean (Poisson) number of misclassified blobs
    blob_radius_px: float = Field(25.0, gt=0)  # mean blob semi-axis
    blob_classes: list[str] = Field(default_factory=list)  # classes a blob is read as; empty: any
    confusion_prob: float = Field(0.02, ge=0, le=1)  # per class per frame: whole-region confusion
    seed: int = 0
    map_stride_px: int = Field(4, ge=1)  # probs are (C, H / stride, W / stride)
    # Simulator class name -> prompt class name, for sim classes whose name is not a prompt class.
    aliases: dict[str, str] = Field(default_factory=dict)
    # Prompt class for sim classes with no match; None: the most expensive class (conservative).
    unmapped_class: str | None = None


class SegmentationConfig(Section):
    # oracle: simulator ground truth + noise (simulation only); clipseg: the paper's model;
    # flat: every pixel is the cheapest class (no perception).
    backend: Literal["oracle", "clipseg", "flat"] = "oracle"
    prompt_template: str = "a photo of a {}"  # exactly one {} where the class name goes
    classes: list[ClassCost] = Field(default_factory=_default_classes)
    clipseg: ClipSegConfig = ClipSegConfig()
    oracle: OracleConfig = OracleConfig()

    @field_validator("prompt_template")
    @classmethod
    def _one_placeholder(cls, v: str) -> str:
        errs = template_problems(v)
        if errs:
            raise ValueError(errs[0])
        return v

    @model_validator(mode="after")
    def _classes_usable(self) -> SegmentationConfig:
        """A non-empty list of unique names, and every class the oracle names is one of them.

        The same rules judge a live prompt update (`Runtime.set_prompts` validates the whole config
        with the new classes in it; `PromptBank` validates a `SegmentationConfig`).
        """
        problems: list[Problem] = []
        if not self.classes:
            problems.append((("classes",), "must not be empty"))
        seen: set[str] = set()
        for i, c in enumerate(self.classes):
            if c.name in seen:
                problems.append((("classes", i, "name"), f"duplicate class {c.name!r}"))
            seen.add(c.name)
        known = f"(classes: {', '.join(sorted(seen))})"
        ora = self.oracle
        for k, t in ora.aliases.items():
            if t not in seen:
                problems.append((("oracle", "aliases", k), f"{t!r} is not a segmentation class {known}"))
        for i, b in enumerate(ora.blob_classes):
            if b not in seen:
                problems.append((("oracle", "blob_classes", i), f"{b!r} is not a segmentation class {known}"))
        if ora.unmapped_class is not None and ora.unmapped_class not in seen:
            why = f"{ora.unmapped_class!r} is not a segmentation class {known}"
            problems.append((("oracle", "unmapped_class"), why))
        raise_problems("SegmentationConfig", problems)
        return self


# --------------------------------------------------------------------------------------------------
# NaVAE (Sec. III-A)
# --------------------------------------------------------------------------------------------------
class ModelConfig(Section):
    n_clouds: int = Field(3, gt=0)  # N_l
    n_points: int = Field(2560, gt=0)  # N_p per cloud, after voxelisation
    voxel_m: float = Field(0.15, gt=0)
    history_states: int = Field(10, gt=0)
    history_dt_s: float = Field(0.5, gt=0)
    n_waypoints: int = Field(12, gt=0)  # N_w
    waypoint_dt_s: float = Field(1.0, gt=0)
    feature_dim: int = Field(256, gt=0)
    latent_dim: int = Field(512, gt=0)  # N_z
    decoder_hidden: int = Field(256, gt=0)  # GRU hidden size of the NaVAE decoder
    heatmap_resolution_m: float = Field(0.2, gt=0)
    heatmap_size_m: float = Field(18.0, gt=0)
    heatmap_x_min_m: float = -1.0  # rear edge of I_seg: forward-facing like the elevation map
    heatmap_sigma_px: float = Field(5.0, gt=0)
    velocity_std_max_mps: float = Field(0.5, gt=0)  # bound on the decoder's per-step velocity std


class GeneratorConfig(Section):
    kind: Literal["navae", "arcs"] = "navae"  # arcs: a fixed fan, for tests and `semnav frame`
    checkpoint: str = "semnav/assets/navae/campus"
    samples: int = Field(200, gt=0)  # K
    max_accel_mps2: float = Field(0.5, gt=0)  # inference filter (Sec. III-A.3)
    # speed: |d|v|/dt| between 1 s waypoints (turns allowed); vector: |dv/dt| incl. centripetal
    accel_mode: Literal["speed", "vector"] = "speed"
    seg_filter: bool = True  # drop candidates falling in non-traversable I_seg
    seg_threshold: float = Field(0.8, ge=0, le=2)  # a waypoint with I_seg below this is non-traversable
    # scale of the per-step velocity sampling noise; 0 = integrate the mean velocities given z
    # (independent per-step noise breaks the acceleration filter: docs/MODEL_CARD.md)
    velocity_noise: float = Field(0.0, ge=0)
    device: Literal["auto", "cpu", "cuda"] = "auto"
    threads: int = Field(2, ge=1)


class BetaSchedule(Section):
    # a non-zero start: with beta = 0 the posterior drifts away from the prior (KL ~ 6,000 nats)
    # and prior samples land where the decoder never learnt anything (docs/MODEL_CARD.md)
    start: float = Field(0.1, ge=0)
    end: float = Field(1.0, ge=0)
    warmup_epochs: int = Field(0, ge=0)  # beta stays at start this many epochs...
    ramp_epochs: int = Field(4, ge=0)  # ...then ramps linearly to end

    @model_validator(mode="after")
    def _ramps_up(self) -> BetaSchedule:
        if self.start > self.end:
            raise_problems("BetaSchedule", [(("start",), "must be <= training.beta.end")])
        return self


class TrainingConfig(Section):
    lr: float = Field(1e-3, gt=0)
    weight_decay: float = Field(1e-4, ge=0)
    lr_decay: float = Field(0.9, gt=0, le=1)  # exponential decay factor...
    lr_decay_every_epochs: int = Field(10, gt=0)  # ...applied every this many epochs
    epochs: int = Field(40, gt=0)  # NaVAE epochs of the shipped recipe (docs/MODEL_CARD.md)
    batch_size: int = Field(32, gt=0)
    seed: int = 0
    loss: Literal["lme", "musevae"] = "lme"  # musevae = the BaseL ablation
    collision_loss: bool = True  # false = the NoCol ablation
    collision_weight: float = Field(10.0, ge=0)  # lambda
    beta: BetaSchedule = BetaSchedule()
    prior_samples: int = Field(6, gt=0)  # S prior samples z_p per context and step
    coverage_weight: float = Field(1.0, ge=0)  # prior coverage term (semnav.models.losses; 0 = paper)
    collision_sigma_px: float = Field(2.0, gt=0)  # GK: smoothing of the semantic map for L_col [px]
    collision_soft_weight: float = Field(0.25, ge=0, le=1)  # M_sem value of soft cells (strict = 1)
    val_fraction: float = Field(0.1, ge=0, lt=1)  # held-out worlds for validation
    pointnet_epochs: int = Field(6, gt=0)
    pointnet_batch_size: int = Field(16, gt=0)
    pointnet_class_weights: list[float] = Field(default=[1.0, 3.0])  # traversable, not
    # Fine-tuning from a checkpoint (`semnav train ... --init CKPT`): its own, shorter schedule.
    finetune_lr: float = Field(1e-4, gt=0)
    finetune_epochs: int = Field(8, gt=0)  # NaVAE; PointNet takes half as many (at least 1)
    finetune_beta_start: float = Field(1.0, ge=0)  # the KL weight is already at its end: no warm-up


class LabelsConfig(Section):
    """Automatic ground-truth futures and samples (Sec. IV-A made automatic; semnav.data.labels)."""

    r_max_m: float = Field(15.0, gt=0)  # R_max: Dijkstra to the reachable frontier within it
    diversity_m: float = Field(0.5, gt=0)  # keep a path only if its end is this far from the others
    max_paths: int = Field(8, gt=0)  # cap on ground-truth futures per sample (M_max)
    sample_dt_s: float = Field(0.5, gt=0)  # one sample every this along a driven route
    speed_mps: float = Field(1.2, gt=0)  # cruise speed of routes and futures
    speed_jitter_mps: float = Field(0.3, ge=0)  # per-route cruise speed drawn in +- this
    max_accel_mps2: float = Field(0.5, gt=0)  # longitudinal limit of futures (the inference filter's)
    max_lateral_accel_mps2: float = Field(0.5, gt=0)  # v^2 kappa limit in turns
    frontier_bearing_max_deg: float = Field(120.0, gt=0, le=180)  # frontiers behind the robot dropped
    plan_resolution_m: float = Field(0.2, gt=0)  # Dijkstra grid of the futures
    route_resolution_m: float = Field(0.5, gt=0)  # Dijkstra grid of the driven routes
    inflation_m: float = Field(0.5, ge=0)  # strict cells grown by this before planning
    cost_weight: float = Field(1.0, ge=0)  # edge cost = length * (1 + cost_weight * class cost)
    route_length_m: tuple[float, float] = (60.0, 240.0)  # straight-line start-goal distance range
    cloud_dt_s: float = Field(0.1, gt=0)  # spacing of the clouds of one sample (LiDAR period)
    cloud_max_range_m: float = Field(20.0, gt=0)  # points farther are dropped before voxelising
    semmap_resolution_m: float = Field(0.2, gt=0)  # local semantic map for the collision loss
    semmap_size_m: float = Field(18.0, gt=0)
    semmap_x_min_m: float = -1.0  # rear edge in the base frame (forward-facing like the elevation map)
    samples_per_shard: int = Field(256, gt=0)
    compress: bool = True  # np.savez_compressed shards
    # Labels from recorded drives (`semnav datagen --from-recording`, semnav.data.recorded):
    recorded_step_m: float = Field(0.3, gt=0)  # a cell whose returns span more is an obstacle [m]
    recorded_unseen_cost: float = Field(2.0, ge=0)  # class cost of a cell the LiDAR saw but no camera view
    recorded_goal_ahead_m: float = Field(50.0, gt=0)  # a sample's goal: this far along the driven path [m]
    recorded_map_window_s: float = Field(30.0, gt=0)  # a local map holds the data stamped within this [s]
    recorded_map_segment_s: float = Field(10.0, gt=0)  # samples this close in time share one local map [s]


# --------------------------------------------------------------------------------------------------
# Control
# --------------------------------------------------------------------------------------------------
class DwaConfig(Section):
    v_samples: int = Field(11, gt=1)
    w_samples: int = Field(21, gt=1)
    horizon_s: float = Field(1.5, gt=0)
    heading_weight: float = Field(1.0, ge=0)
    progress_weight: float = Field(1.0, ge=0)
    clearance_weight: float = Field(0.5, ge=0)
    speed_weight: float = Field(0.3, ge=0)


class PlannerConfig(Section):
    kind: Literal["dwa", "pure_pursuit"] = "dwa"
    lookahead_m: float = Field(1.5, gt=0)
    cruise_speed_mps: float = Field(1.2, gt=0)
    clearance_m: float = Field(0.4, ge=0)
    dwa: DwaConfig = DwaConfig()


class SafetyConfig(Section):
    decel_mps2: float = Field(0.5, gt=0)  # comfort stop ramp: goal reached, no plan yet (RELIABILITY #3)
    # Fault stop ramp: a stale input, a lost plan, a non-finite command, SIGTERM (RELIABILITY #1, #3).
    fault_decel_mps2: float = Field(2.0, gt=0)
    yaw_decel_radps2: float = Field(2.0, gt=0)
    plan_timeout_s: float = Field(4.0, gt=0)  # 2 generator periods (RELIABILITY #2)
    stop_distance_m: float = Field(0.5, gt=0)  # an obstacle inside it stops at once
    # A stale camera (rates.inputs.camera.timeout_s) degrades rather than stops: geometric scorers
    # only, and the speed capped at this (RELIABILITY #1).
    degraded_max_speed_mps: float = Field(0.5, gt=0)

    @model_validator(mode="after")
    def _fault_not_gentler(self) -> SafetyConfig:
        if self.fault_decel_mps2 < self.decel_mps2:
            raise ValueError(
                f"fault_decel_mps2 ({self.fault_decel_mps2}) must not be below decel_mps2 "
                f"({self.decel_mps2}): a fault stops at least as quickly as an ordinary stop"
            )
        return self


class RecoveryConfig(Section):
    angle_deg: float = Field(90.0, gt=0)
    yaw_rate_radps: float = Field(0.6, gt=0)
    # Also turn when a plan is followed but the robot has moved less than stuck_distance_m in
    # stuck_s (the local planner finds no admissible motion toward a plan the filter passes).
    stuck_s: float = Field(15.0, gt=0)
    stuck_distance_m: float = Field(0.3, ge=0)
    # (ours) a stuck turn drops the plan it was stuck on (the next generator step selects afresh);
    # false: the plan is kept and followed again after the turn
    stuck_drops_plan: bool = False


class GoalConfig(Section):
    tolerance_m: float = Field(1.5, gt=0)
    # A GPS goal's east/north offset is turned by the odometry frame's heading against ENU, as
    # estimated from the fixes over the last window of travel (semnav.gps_heading); false: the
    # odometry frame is taken as ENU-aligned (an odometry with an absolute heading).
    gps_heading: bool = True
    gps_heading_window_m: float = Field(30.0, gt=0)
    gps_heading_min_travel_m: float = Field(10.0, gt=0)  # taken as aligned until this much travel

    @model_validator(mode="after")
    def _travel_within_window(self) -> GoalConfig:
        if self.gps_heading_min_travel_m > self.gps_heading_window_m:
            raise ValueError(
                f"gps_heading_min_travel_m ({self.gps_heading_min_travel_m}) must not exceed "
                f"gps_heading_window_m ({self.gps_heading_window_m}): the window never holds that much travel"
            )
        return self


# --------------------------------------------------------------------------------------------------
# Transport, recording, modelled latency
# --------------------------------------------------------------------------------------------------
class ZenohKeys(Section):
    """Keys follow zenoh-bridge-ros2dds: the ROS 2 topic without its leading slash."""

    namespace: str = ""  # optional prefix, e.g. "panther"
    lidar: str = "ouster/points"
    camera: str = "camera/image_raw"
    camera_compressed: str = "camera/image_raw/compressed"
    camera_info: str = "camera/camera_info"
    odom: str = "odometry/filtered"
    goal: str = "goal_pose"
    gps: str = "gps/fix"
    gps_goal: str = "gps_goal"  # sensor_msgs/NavSatFix used as a goal (optional)
    ground_truth_classes: str = "sim/classes"
    sim_status: str = "sim/status"  # queryable of `semnav mock`: JSON ground truth (docs/INTERFACES.md)
    cmd_vel: str = "cmd_vel"
    plan: str = "semnav/plan"
    candidates: str = "semnav/candidates"
    cost_image: str = "semnav/cost_image"
    # introspection and control (queryables and the liveliness token), docs/INTERFACES.md
    status: str = "semnav/status"
    prompts: str = "semnav/prompts"
    goal_control: str = "semnav/goal"
    alive: str = "semnav/alive"


class ZenohConfig(Section):
    session_config: str = "deploy/zenoh/peer.json5"  # JSON5 file, relative to config.yaml
    # Overrides of the JSON5 file (None: as in the file), e.g. --set 'zenoh.connect=["tcp/127.0.0.1:7447"]'
    listen: list[str] | None = None  # endpoints to listen on
    connect: list[str] | None = None  # endpoints to connect to
    multicast_scouting: bool | None = None
    keys: ZenohKeys = ZenohKeys()
    camera_transport: Literal["raw", "compressed"] = "raw"  # which camera key to subscribe to
    max_payload_bytes: int = Field(16 * 1024 * 1024, gt=0)  # RELIABILITY #7: larger is counted "oversize"
    # The transport's own limit (zenoh rx max_message_size, plus framing): above max_payload_bytes
    # so that an oversize sample still reaches the driver and is counted; beyond this one zenoh
    # drops it unseen.
    transport_max_message_bytes: int = Field(64 * 1024 * 1024, gt=0)
    control_timeout_s: float = Field(2.0, gt=0)  # a prompt/goal set waits this long for the runtime
    # cmd_vel's type: geometry_msgs/Twist, or TwistStamped (ROS 2 Jazzy's diff_drive_controller),
    # stamped with the wall clock and this frame id.
    cmd_vel_type: Literal["Twist", "TwistStamped"] = "Twist"
    cmd_vel_frame_id: str = Field("base_link", min_length=1)

    @model_validator(mode="after")
    def _transport_above_payload(self) -> ZenohConfig:
        if self.transport_max_message_bytes < self.max_payload_bytes:
            raise ValueError(
                f"transport_max_message_bytes ({self.transport_max_message_bytes}) must not be below "
                f"max_payload_bytes ({self.max_payload_bytes}): an oversize sample would vanish uncounted"
            )
        return self


class RecordingConfig(Section):
    """MCAP recording (semnav.recording). A SIGKILL loses about the last `chunk_max_s` (RELIABILITY #12)."""

    enabled: bool = False
    directory: str = "recordings"
    chunk_size_bytes: int = Field(256 * 1024, gt=0)  # a chunk is finished once it outgrows this
    chunk_max_s: float = Field(0.5, gt=0, le=1.0)  # ...or once its oldest message is this old [s]
    rotate_s: float = Field(300.0, gt=0)  # a new file every this many seconds
    compression: Literal["zstd", "lz4", "none"] = "zstd"
    queue_max_bytes: int = Field(64 * 1024 * 1024, gt=0)  # writer queue; beyond it messages are dropped


class LatencyConfig(Section):
    """Compute latency modelled by the simulated scheduler [s] (paper Table I by default)."""

    mode: Literal["configured", "measured", "zero"] = "configured"
    observation_s: float = Field(0.010, ge=0)
    generator_s: float = Field(0.103 + 0.00028 + 0.003, ge=0)  # NaVAE + filter + costs
    segmentation_s: float = Field(0.398, ge=0)
    reevaluation_s: float = Field(0.003, ge=0)
    planner_s: float = Field(0.0, ge=0)


class RootConfig(Section):
    logging: LoggingConfig = LoggingConfig()
    rates: RatesConfig = RatesConfig()
    robot: RobotConfig = RobotConfig()
    lidar: LidarConfig = LidarConfig()
    camera: CameraConfig = CameraConfig()
    frames: FramesConfig = FramesConfig()
    elevation: ElevationConfig = ElevationConfig()
    collision: CollisionConfig = CollisionConfig()
    selection: SelectionConfig = SelectionConfig()
    segmentation: SegmentationConfig = SegmentationConfig()
    model: ModelConfig = ModelConfig()
    generator: GeneratorConfig = GeneratorConfig()
    training: TrainingConfig = TrainingConfig()
    labels: LabelsConfig = LabelsConfig()
    planner: PlannerConfig = PlannerConfig()
    safety: SafetyConfig = SafetyConfig()
    recovery: RecoveryConfig = RecoveryConfig()
    goal: GoalConfig = GoalConfig()
    zenoh: ZenohConfig = ZenohConfig()
    recording: RecordingConfig = RecordingConfig()
    latency: LatencyConfig = LatencyConfig()
    sim: SimConfig = SimConfig()

    @model_validator(mode="after")
    def _blocks_agree(self) -> RootConfig:
        """Rules between blocks: the plan timeout against the rate table, speeds, keep-out classes."""
        problems: list[Problem] = []
        gen_period = 1.0 / self.rates.tasks.generator_hz
        if self.safety.plan_timeout_s < 2 * gen_period:
            why = (
                f"must be >= 2 generator periods ({2 * gen_period:g} s) (got {self.safety.plan_timeout_s:g})"
            )
            problems.append((("safety", "plan_timeout_s"), why))
        if self.planner.cruise_speed_mps > self.robot.max_speed_mps:
            why = (
                f"must be <= robot.max_speed_mps ({self.robot.max_speed_mps:g}) "
                f"(got {self.planner.cruise_speed_mps:g})"
            )
            problems.append((("planner", "cruise_speed_mps"), why))
        names = {c.name for c in self.segmentation.classes}
        for i, name in enumerate(self.selection.keep_out_classes):
            if name not in names:
                why = f"{name!r} is not a segmentation class (classes: {', '.join(sorted(names))})"
                problems.append((("selection", "keep_out_classes", i), why))
        raise_problems("RootConfig", problems)
        return self
