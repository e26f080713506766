"""The runtime's internal messages: frozen dataclasses with units in their names.

Drivers decode transport payloads (ROS 2 CDR over Zenoh, MCAP replay, the in-process simulator)
into these, validate them, and write them into the latest-value slots. Nothing downstream of a
slot ever sees a ROS type, a NaN or a mis-sized array: `validate_*` raise `MessageError` with the
reason, and the drivers count and log the rejection (RELIABILITY #6).

Frames: `base` is the robot base (x forward, y left, z up); `odom` is the odometry frame. Every
message keeps the frame_id it came with; `semnav.frames` checks it at intake and refuses a frame it
has no transform for (RELIABILITY #16).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


class MessageError(ValueError):
    """A rejected input. `reason` is a short stable key for counting (e.g. "nan", "size")."""

    def __init__(self, reason: str, detail: str):
        self.reason = reason
        super().__init__(f"{reason}: {detail}")


@dataclass(frozen=True)
class PointCloud:
    points: np.ndarray  # (N, 4) float32: x, y, z [m], intensity, in `frame_id`
    stamp_s: float  # sensor time [s]
    frame_id: str = "base"


@dataclass(frozen=True)
class CameraImage:
    rgb: np.ndarray  # (H, W, 3) uint8
    stamp_s: float
    frame_id: str = "camera"


@dataclass(frozen=True)
class ClassImage:
    """Ground-truth class id per pixel, published by the simulator for the oracle segmenter only."""

    classes: np.ndarray  # (H, W) uint8 class ids of semnav.sim.classes
    stamp_s: float


@dataclass(frozen=True)
class CameraIntrinsics:
    width_px: int
    height_px: int
    K: np.ndarray  # (3, 3)
    distortion: np.ndarray  # (5,) k1 k2 p1 p2 k3


@dataclass(frozen=True)
class Odometry:
    """Planar pose and velocity of the base (`child_frame_id`) in the odometry frame (`frame_id`)."""

    x_m: float
    y_m: float
    yaw_rad: float
    v_mps: float  # forward speed
    w_radps: float  # yaw rate
    stamp_s: float
    frame_id: str = "odom"
    child_frame_id: str = "base"


@dataclass(frozen=True)
class GoalPose:
    """A goal position in `frame_id`; the runtime moves it into the odometry frame at intake.

    `route` (ours, semnav.route): optionally the points of a coarse route to it in the same frame,
    the last one the goal; the selection then scores toward a look-ahead point along it."""

    x_m: float
    y_m: float
    frame_id: str = "odom"
    route: tuple[tuple[float, float], ...] | None = None


@dataclass(frozen=True)
class GpsFix:
    lat_deg: float
    lon_deg: float
    alt_m: float
    stamp_s: float


@dataclass(frozen=True)
class GpsGoal:
    lat_deg: float
    lon_deg: float


@dataclass(frozen=True)
class VelocityCommand:
    v_mps: float
    w_radps: float
    reason: str = ""  # why the safety gate changed it, if it did
    meta: dict[str, float] = field(default_factory=dict)


# --------------------------------------------------------------------------------------------------
# Validation (shared by every driver)
# --------------------------------------------------------------------------------------------------
def _finite(name: str, *values: float) -> None:
    for v in values:
        if not math.isfinite(v):
            raise MessageError("nan", f"{name} is not finite ({v})")


def validate_cloud(cloud: PointCloud, max_points: int = 1 << 21) -> PointCloud:
    """Shape and size checks. Non-finite points are NOT an error: the elevation map drops and counts them."""
    p = cloud.points
    if p.ndim != 2 or p.shape[1] != 4:
        raise MessageError("shape", f"cloud must be (N, 4), got {p.shape}")
    if p.shape[0] > max_points:
        raise MessageError("size", f"cloud has {p.shape[0]} points, limit {max_points}")
    _finite("cloud stamp", cloud.stamp_s)
    if p.dtype != np.float32:
        cloud = PointCloud(p.astype(np.float32), cloud.stamp_s, cloud.frame_id)
    return cloud


def validate_image(img: CameraImage, max_pixels: int = 4096 * 4096) -> CameraImage:
    a = img.rgb
    if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
        raise MessageError("shape", f"image must be (H, W, 3) uint8, got {a.shape} {a.dtype}")
    if a.shape[0] == 0 or a.shape[1] == 0:
        raise MessageError("empty", "image has no pixels")
    if a.shape[0] * a.shape[1] > max_pixels:
        raise MessageError("size", f"image {a.shape[1]}x{a.shape[0]} over {max_pixels} pixels")
    _finite("image stamp", img.stamp_s)
    return img


def validate_odometry(
    o: Odometry,
    max_speed_mps: float = 10.0,
    max_position_m: float = 1.0e7,
    max_yaw_rate_radps: float = 20.0,
) -> Odometry:
    """Finite, and within bounds no ground robot leaves: |v|, |w| and |x|, |y| (1e300 overflows
    everything downstream of it). The runtime's own position bound, frames.max_odom_position_m, is
    tighter (semnav.frames.InputChecks)."""
    _finite("odometry", o.x_m, o.y_m, o.yaw_rad, o.v_mps, o.w_radps, o.stamp_s)
    if abs(o.v_mps) > max_speed_mps:
        raise MessageError("range", f"odometry speed {o.v_mps} m/s over {max_speed_mps}")
    if abs(o.w_radps) > max_yaw_rate_radps:
        raise MessageError("range", f"odometry yaw rate {o.w_radps} rad/s over {max_yaw_rate_radps}")
    if abs(o.x_m) > max_position_m or abs(o.y_m) > max_position_m:
        raise MessageError(
            "range", f"odometry position ({o.x_m:.6g}, {o.y_m:.6g}) m beyond {max_position_m:g}"
        )
    return o


def validate_goal(g: GoalPose, max_range_m: float = 10_000.0) -> GoalPose:
    _finite("goal", g.x_m, g.y_m)
    if math.hypot(g.x_m, g.y_m) > max_range_m:
        raise MessageError("range", f"goal {g.x_m, g.y_m} farther than {max_range_m} m")
    if g.route is not None:
        from semnav.route import route_problems

        errs = route_problems(g.route, (g.x_m, g.y_m))
        if errs:
            raise MessageError("route", "; ".join(errs))
        far = max(math.hypot(x, y) for x, y in g.route)
        if far > max_range_m:
            raise MessageError("range", f"a route point is {far:.0f} m out, farther than {max_range_m} m")
    return g


def validate_gps(f: GpsFix) -> GpsFix:
    _finite("gps", f.lat_deg, f.lon_deg, f.alt_m, f.stamp_s)
    if not (-90 <= f.lat_deg <= 90 and -180 <= f.lon_deg <= 180):
        raise MessageError("range", f"gps fix ({f.lat_deg}, {f.lon_deg}) out of range")
    return f


def validate_gps_goal(g: GpsGoal) -> GpsGoal:
    _finite("gps goal", g.lat_deg, g.lon_deg)
    if not (-90 <= g.lat_deg <= 90 and -180 <= g.lon_deg <= 180):
        raise MessageError("range", f"gps goal ({g.lat_deg}, {g.lon_deg}) out of range")
    return g


def validate_command(c: VelocityCommand) -> VelocityCommand:
    _finite("command", c.v_mps, c.w_radps)
    return c
