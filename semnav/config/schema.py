"""The config schema: one frozen pydantic model per block of config.yaml.

Every parameter of the paper (../shared/SPEC.md) has a field here, with its unit in the name or the
comment. Structural checks (types, ranges, unknown keys) live on the fields; the cross-checks that
span blocks (staleness against the rate table, extrinsics, class lists) live in `cross_check`.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import Field, field_validator

from semnav.config.base import Section

PositiveFloat = float  # documented alias; ranges are set per field with Field(gt=...)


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


class LidarConfig(Section):
    """Ouster OS1-64-like spinning LiDAR."""

    beams: int = Field(64, gt=0)
    vertical_fov_deg: float = Field(33.2, gt=0, le=180)  # +-16.6 deg
    columns: Literal[512, 1024, 2048] = 1024
    min_range_m: float = Field(0.3, ge=0)
    max_range_m: float = Field(60.0, gt=0)
    dropout: float = Field(0.02, ge=0, le=1)  # fraction of returns dropped at random
    range_noise_m: float = Field(0.01, ge=0)
    # base <- lidar transform (4x4, row-major): the LiDAR's pose in the robot base frame.
    T_base_lidar: Matrix4 = [
        [1.0, 0.0, 0.0, 0.1],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.85],
        [0.0, 0.0, 0.0, 1.0],
    ]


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
    T_rc: Matrix4 = [
        [0.0, -1.0, 0.0, 0.0],
        [-0.139173, 0.0, -0.990268, 0.939952],
        [0.990268, 0.0, -0.139173, -0.221338],
        [0.0, 0.0, 0.0, 1.0],
    ]

    @field_validator("distortion")
    @classmethod
    def _five_coefficients(cls, v: list[float]) -> list[float]:
        if len(v) != 5:
            raise ValueError(f"needs 5 coefficients k1 k2 p1 p2 k3 (got {len(v)})")
        return v


# --------------------------------------------------------------------------------------------------
# Trajectory selection (Sec. III-B)
# --------------------------------------------------------------------------------------------------
class ElevationConfig(Section):
    """Forward-facing elevation map: max height per cell, unknown where no return."""

    length_m: float = Field(18.0, gt=0)  # along x (forward)
    width_m: float = Field(18.0, gt=0)  # along y, centred on the robot
    x_min_m: float = -1.0  # rear edge, so the footprint at the origin is on the map
    resolution_m: float = Field(0.1, gt=0)
    canopy_factor: float = Field(1.5, gt=0)  # points above factor x robot height are ignored


class UnknownPolicy(Section):
    """What an unknown elevation cell means to the collision filter."""

    mode: Literal["free", "blocked", "blocked_beyond"] = "free"
    range_m: float = Field(12.0, gt=0)  # for blocked_beyond: unknown cells farther than this block


class CollisionConfig(Section):
    """Eq. (filtro-col): discard a trajectory if any slope theta_i > theta_max."""

    theta_max_deg: float = Field(25.0, gt=0, lt=90)
    densify_step_m: float = Field(0.1, gt=0)  # sampling step between waypoints
    unknown: UnknownPolicy = UnknownPolicy()


class ScorerConfig(Section):
    name: Literal["semantic", "goal", "smoothness", "length"]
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
    alpha1: float = Field(2.0, ge=0)  # goal distance weight
    alpha2: float = Field(0.2, ge=0)  # final heading weight
    occlusion_cost: float = Field(2.0, ge=0)  # C_u
    occlusion_threshold: float = 2.0  # T_occ: a waypoint whose I_c > T_occ is occluded
    out_of_image_cost: float = Field(2.0, ge=0)  # waypoints behind the camera or off the image
    hysteresis: float = Field(0.5, ge=0)  # epsilon: switch only if J_new < J_curr - epsilon
    policy: Literal["async", "fixf"] = "async"
    scorers: list[ScorerConfig] = Field(
        default_factory=lambda: [ScorerConfig(name="semantic"), ScorerConfig(name="goal")]
    )


# --------------------------------------------------------------------------------------------------
# Segmentation (Sec. III-B.2)
# --------------------------------------------------------------------------------------------------
class ClassCost(Section):
    name: str = Field(min_length=1)
    cost: float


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
    cache_dir: str | None = None  # None: the Hugging Face default cache
    input_size_px: int = Field(352, gt=0)
    output_size_px: int = Field(352, gt=0)  # per-class map resolution before resizing to the image
    precision: Literal["auto", "fp32", "bf16", "fp16"] = "auto"
    threads: int = Field(2, ge=1)


class OracleConfig(Section):
    """Noise of the ground-truth segmenter used in simulation (never used unless configured)."""

    pixel_flip_prob: float = Field(0.01, ge=0, le=1)
    blobs_per_frame: float = Field(0.5, ge=0)  # mean number of misclassified blobs
    blob_radius_px: float = Field(25.0, gt=0)
    confusion_prob: float = Field(0.02, ge=0, le=1)  # whole-region class confusion


class SegmentationConfig(Section):
    backend: Literal["oracle", "clipseg", "flat"] = "oracle"
    prompt_template: str = "a photo of a {}"
    classes: list[ClassCost] = Field(default_factory=_default_classes)
    clipseg: ClipSegConfig = ClipSegConfig()
    oracle: OracleConfig = OracleConfig()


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


class GeneratorConfig(Section):
    kind: Literal["navae", "arcs"] = "navae"  # arcs: a fixed fan, for tests and `semnav frame`
    checkpoint: str = "semnav/assets/navae/campus"
    samples: int = Field(200, gt=0)  # K
    max_accel_mps2: float = Field(0.5, gt=0)  # inference filter (Sec. III-A.3)
    # speed: |d|v|/dt| between 1 s waypoints (turns allowed); vector: |dv/dt| incl. centripetal
    accel_mode: Literal["speed", "vector"] = "speed"
    seg_filter: bool = True  # drop candidates falling in non-traversable I_seg
    seg_threshold: float = Field(0.8, ge=0, le=2)  # a waypoint with I_seg below this is non-traversable
    velocity_noise: float = Field(1.0, ge=0)  # scale of the per-step velocity sampling noise (1 = paper)
    device: Literal["auto", "cpu", "cuda"] = "auto"
    threads: int = Field(2, ge=1)


class BetaSchedule(Section):
    start: float = Field(0.0, ge=0)
    end: float = Field(1.0, ge=0)
    warmup_epochs: int = Field(5, ge=0)  # beta stays at start until reconstruction is good
    ramp_epochs: int = Field(10, ge=0)


class TrainingConfig(Section):
    lr: float = Field(1e-3, gt=0)
    weight_decay: float = Field(1e-4, ge=0)
    lr_decay: float = Field(0.9, gt=0, le=1)  # exponential decay factor...
    lr_decay_every_epochs: int = Field(10, gt=0)  # ...applied every this many epochs
    epochs: int = Field(40, gt=0)
    batch_size: int = Field(32, gt=0)
    seed: int = 0
    loss: Literal["lme", "musevae"] = "lme"  # musevae = the BaseL ablation
    collision_loss: bool = True  # false = the NoCol ablation
    collision_weight: float = Field(10.0, ge=0)  # lambda
    beta: BetaSchedule = BetaSchedule()
    collision_sigma_px: float = Field(2.0, gt=0)  # GK: smoothing of the semantic map for L_col [px]
    collision_soft_weight: float = Field(0.25, ge=0, le=1)  # M_sem value of soft cells (strict = 1)
    val_fraction: float = Field(0.1, ge=0, lt=1)  # held-out worlds for validation
    pointnet_epochs: int = Field(8, gt=0)
    pointnet_batch_size: int = Field(16, gt=0)
    pointnet_class_weights: list[float] = Field(default=[1.0, 3.0])  # traversable, not


class LabelsConfig(Section):
    """Automatic ground-truth futures (Sec. IV-A made automatic)."""

    r_max_m: float = Field(15.0, gt=0)
    diversity_m: float = Field(0.5, gt=0)
    max_paths: int = Field(8, gt=0)
    sample_dt_s: float = Field(0.5, gt=0)
    speed_mps: float = Field(1.2, gt=0)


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
    clearance_m: float = Field(0.3, ge=0)
    dwa: DwaConfig = DwaConfig()


class SafetyConfig(Section):
    decel_mps2: float = Field(0.5, gt=0)  # stop ramp (RELIABILITY #3)
    yaw_decel_radps2: float = Field(2.0, gt=0)
    plan_timeout_s: float = Field(4.0, gt=0)  # 2 generator periods (RELIABILITY #2)
    stop_distance_m: float = Field(0.5, gt=0)  # an obstacle inside it stops at once


class RecoveryConfig(Section):
    angle_deg: float = Field(90.0, gt=0)
    yaw_rate_radps: float = Field(0.6, gt=0)


class GoalConfig(Section):
    tolerance_m: float = Field(1.5, gt=0)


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
    ground_truth_classes: str = "sim/classes"
    cmd_vel: str = "cmd_vel"
    plan: str = "semnav/plan"
    candidates: str = "semnav/candidates"
    cost_image: str = "semnav/cost_image"


class ZenohConfig(Section):
    session_config: str = "deploy/zenoh/peer.json5"  # JSON5 file, relative to config.yaml
    keys: ZenohKeys = ZenohKeys()
    max_payload_bytes: int = Field(16 * 1024 * 1024, gt=0)  # RELIABILITY #7


class RecordingConfig(Section):
    enabled: bool = False
    directory: str = "recordings"
    chunk_size_bytes: int = Field(256 * 1024, gt=0)
    chunk_max_s: float = Field(1.0, gt=0)  # RELIABILITY #12
    rotate_s: float = Field(300.0, gt=0)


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
    # The simulated world is owned by semnav.sim; kept as a free mapping until it lands.
    sim: dict[str, object] = Field(default_factory=dict)
