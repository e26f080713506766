"""Frames and stamps of the inputs, checked at intake rather than trusted (RELIABILITY #16).

`TransformTable` holds the static transforms of config `frames`: base <- frame for the sensor
frames a cloud or an image may be stamped in, and odom <- frame for the frames a goal may be given
in. The built-in frames are the base (`frames.base_frame`, `frames.base_aliases` and semnav's own
name `base`: identity), `lidar` (config `lidar.T_base_lidar`, the LiDAR mount) and `camera` (the
inverse of config `camera.T_rc`, the camera's optical frame); `frames.transforms` adds frames by a
transform to a parent (one of these or another entry), e.g. an Ouster's `os_lidar` below its
`os_sensor`. A frame that is not in the table is refused with reason "frame", never guessed (tf2
answers the same lookup with a `LookupException`).

`InputChecks` is what `runtime.assembly.Runtime.deliver` runs after the structural validators:
the frame of every cloud, image, odometry and goal; the stamp of every LiDAR cloud, image,
odometry and GPS fix against the runtime's clock ("stale_stamp" / "future_stamp", tolerance
`frames.stamp_tolerance_s`); the odometry's position bound ("range") and that its stamps never go
back ("backwards_stamp"). A refused message raises `MessageError` with that reason; the runtime
counts it by reason and never writes it to a slot.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from semnav.messages import CameraImage, GoalPose, GpsFix, MessageError, Odometry, PointCloud

if TYPE_CHECKING:
    from runtime.clock import Clock
    from semnav.config.schema import RootConfig

#: semnav's own names for the base and the odometry frame (the in-process simulator uses them).
BASE = "base"
ODOM = "odom"
#: Built-in sensor frames whose transforms come from other config blocks.
LIDAR = "lidar"  # lidar.T_base_lidar
CAMERA = "camera"  # inverse of camera.T_rc
#: Inputs whose stamps are checked against the clock.
STAMPED_INPUTS = ("lidar", "camera", "odom", "gps")

_RIGID_TOL = 1e-4
_SAME_TOL = 1e-6


# --------------------------------------------------------------------------------------------------
# Rigid transforms (also used by the config schema's validation)
# --------------------------------------------------------------------------------------------------
def rigid_problem(T: ArrayLike) -> str | None:
    """Why `T` is not a rigid 4x4 transform (orthonormal rotation, det +1, last row 0 0 0 1), or None."""
    a = np.asarray(T, dtype=np.float64)
    if a.shape != (4, 4):
        return f"must be a 4x4 matrix (got shape {a.shape})"
    if not np.isfinite(a).all():
        return "must be finite"
    if not np.allclose(a[3], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
        return f"last row must be [0, 0, 0, 1] (got {a[3].tolist()})"
    rot = a[:3, :3]
    ortho = float(np.abs(rot @ rot.T - np.eye(3)).max())
    if ortho > _RIGID_TOL:
        return f"rotation is not orthonormal (max |R R^T - I| = {ortho:.3g})"
    det = float(np.linalg.det(rot))
    if abs(det - 1.0) > _RIGID_TOL:
        return f"rotation must have det +1 (got {det:.4g})"
    return None


def quaternion_problem(q_xyzw: ArrayLike) -> str | None:
    """Why `q_xyzw` is not a unit quaternion (x, y, z, w), or None."""
    q = np.asarray(q_xyzw, dtype=np.float64)
    if q.shape != (4,):
        return f"rotation_quat_xyzw must have 4 values x, y, z, w (got {q.size})"
    if not np.isfinite(q).all():
        return "rotation_quat_xyzw must be finite"
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > 1e-3:
        return f"rotation_quat_xyzw must have unit norm (got {norm:.6g})"
    return None


def matrix_from_pose(translation_m: ArrayLike, q_xyzw: ArrayLike) -> NDArray[np.float64]:
    """(4, 4) rigid transform from a translation [m] and a unit quaternion (x, y, z, w), as in
    geometry_msgs/Transform: p_parent = R(q) p_child + t."""
    x, y, z, w = (float(v) for v in np.asarray(q_xyzw, dtype=np.float64) / np.linalg.norm(q_xyzw))
    T = np.eye(4)
    T[:3, :3] = [
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ]
    T[:3, 3] = np.asarray(translation_m, dtype=np.float64).reshape(3)
    return T


def resolve_chain(
    entries: Mapping[str, tuple[str | None, ArrayLike]],
    roots: Mapping[str, ArrayLike],
    default_parent: str,
) -> dict[str, NDArray[np.float64]]:
    """root <- frame for every entry {frame: (parent or None, parent <- frame)}, by walking up
    the parents to a root. Raises ValueError (one line) for a redefined root, an unknown parent
    or a cycle."""
    out = {name: np.asarray(T, dtype=np.float64) for name, T in roots.items()}
    for name in entries:
        if name in roots:
            raise ValueError(f"{name!r} is a built-in frame and cannot be redefined")

    def walk(name: str, path: tuple[str, ...]) -> NDArray[np.float64]:
        if name in out:
            return out[name]
        if name in path:
            raise ValueError(f"frame {name!r} is its own ancestor ({' -> '.join((*path, name))})")
        if name not in entries:
            known = ", ".join(sorted({*roots, *entries}))
            raise ValueError(f"parent {name!r} of {path[-1]!r} is not a known frame (known: {known})")
        parent, T = entries[name]
        out[name] = walk(parent or default_parent, (*path, name)) @ np.asarray(T, dtype=np.float64)
        return out[name]

    for name in entries:
        walk(name, ())
    return out


# --------------------------------------------------------------------------------------------------
# The table
# --------------------------------------------------------------------------------------------------
class TransformTable:
    """Static transforms: `base_from(frame)` for sensor frames, `odom_from(frame)` for goal frames."""

    def __init__(
        self,
        base_frame: str,
        base_names: Iterable[str],
        odom_frame: str,
        odom_names: Iterable[str],
        base_from: Mapping[str, ArrayLike],
        odom_from: Mapping[str, ArrayLike] | None = None,
    ):
        self.base_frame, self.odom_frame = base_frame, odom_frame
        self.base_names = frozenset({BASE, base_frame, *base_names})
        self.odom_names = frozenset({ODOM, odom_frame, *odom_names})
        self._base_from = {n: np.asarray(T, np.float64) for n, T in base_from.items()}  # (4, 4) each
        for n in self.base_names:
            self._base_from[n] = np.eye(4)
        self._odom_from = {n: np.asarray(T, np.float64) for n, T in (odom_from or {}).items()}
        for n in self.odom_names:
            self._odom_from[n] = np.eye(4)

    @classmethod
    def from_config(cls, cfg: RootConfig) -> TransformTable:
        f = cfg.frames
        base_roots = {n: np.eye(4) for n in {BASE, f.base_frame, *f.base_aliases}}
        base_roots[LIDAR] = np.asarray(cfg.lidar.T_base_lidar, np.float64)
        base_roots[CAMERA] = np.linalg.inv(np.asarray(cfg.camera.T_rc, np.float64))
        sensors = resolve_chain(
            {n: (t.parent, t.matrix4()) for n, t in f.transforms.items()}, base_roots, f.base_frame
        )
        odom_roots = {n: np.eye(4) for n in {ODOM, f.odom_frame, *f.odom_aliases}}
        goals = resolve_chain(
            {n: (t.parent, t.matrix4()) for n, t in f.odom_transforms.items()}, odom_roots, f.odom_frame
        )
        return cls(f.base_frame, f.base_aliases, f.odom_frame, f.odom_aliases, sensors, goals)

    @property
    def sensor_frames(self) -> list[str]:
        return sorted(self._base_from)

    @property
    def goal_frames(self) -> list[str]:
        return sorted(self._odom_from)

    def is_base(self, frame_id: str) -> bool:
        return frame_id in self.base_names

    def base_from(self, frame_id: str) -> NDArray[np.float64]:
        """(4, 4) base <- `frame_id`; MessageError("frame") for an empty or unknown frame."""
        T = self._base_from.get(frame_id)
        if T is None:
            raise MessageError(
                "frame", self._unknown(frame_id, self.base_frame, self.sensor_frames, "transforms")
            )
        return T

    def odom_from(self, frame_id: str) -> NDArray[np.float64]:
        """(4, 4) odom <- `frame_id` for a goal; MessageError("frame") when there is no transform."""
        T = self._odom_from.get(frame_id)
        if T is None:
            raise MessageError(
                "frame", self._unknown(frame_id, self.odom_frame, self.goal_frames, "odom_transforms")
            )
        return T

    def check_camera(self, frame_id: str) -> None:
        """An image must be in the camera's frame: the projection uses camera.T_rc whatever it says."""
        T = self.base_from(frame_id)
        if not np.allclose(T, self._base_from[CAMERA], atol=_SAME_TOL):
            raise MessageError(
                "frame",
                f"image in frame {frame_id!r}, which is not the camera's (camera.T_rc); "
                f"if it is, map it with frames.transforms.{frame_id}: {{parent: camera}}",
            )

    @staticmethod
    def _unknown(frame_id: str, target: str, known: list[str], key: str) -> str:
        if not frame_id:
            return f"empty frame_id (no transform to {target!r} can be chosen)"
        return (
            f"frame {frame_id!r} has no transform to {target!r} (known: {', '.join(known)}; "
            f"add it under frames.{key})"
        )


# --------------------------------------------------------------------------------------------------
# Intake checks
# --------------------------------------------------------------------------------------------------
class InputChecks:
    """Frame, stamp and magnitude checks of one runtime's inputs (stateful: the last odometry stamp).

    The clock decides what "now" is for a stamp. With `frames.stamp_clock` "wall" a stamp is epoch
    seconds (ROS time on a robot; replay's clock is the recording's log time); with "monotonic" it
    is the clock's `now()` (the in-process simulator stamps its messages so); "auto" compares it
    with whichever of the two it is nearer, which are ~1.7e9 s apart, so a stamp that is off by
    an hour is still judged against the right one.
    """

    def __init__(self, cfg: RootConfig, clock: Clock, table: TransformTable | None = None):
        f = cfg.frames
        self.table = table if table is not None else TransformTable.from_config(cfg)
        self.clock = clock
        self.tolerance_s = f.stamp_tolerance_s
        self.stamp_clock = f.stamp_clock
        self.max_position_m = f.max_odom_position_m
        self.last_odom_stamp_s = -math.inf
        self.last_age_s: dict[str, float] = {}  # input -> now - stamp of the last accepted message [s]

    def check(self, name: str, msg: Any) -> Any:
        """The message to write (a goal is moved into the odometry frame), or MessageError."""
        if name == "lidar" and isinstance(msg, PointCloud):
            self.table.base_from(msg.frame_id)
        elif name == "camera" and isinstance(msg, CameraImage):
            self.table.check_camera(msg.frame_id)
        elif name == "odom" and isinstance(msg, Odometry):
            self._odometry_frames(msg)
            if abs(msg.x_m) > self.max_position_m or abs(msg.y_m) > self.max_position_m:
                raise MessageError(
                    "range",
                    f"odometry position ({msg.x_m:.6g}, {msg.y_m:.6g}) m beyond "
                    f"frames.max_odom_position_m {self.max_position_m:g}",
                )
        elif name == "goal" and isinstance(msg, GoalPose):
            msg = self._goal_in_odom(msg)
        age_s = None
        if name in STAMPED_INPUTS and isinstance(msg, PointCloud | CameraImage | Odometry | GpsFix):
            age_s = self._stamp(msg.stamp_s)
        if name == "odom" and isinstance(msg, Odometry):
            if msg.stamp_s < self.last_odom_stamp_s:
                raise MessageError(
                    "backwards_stamp",
                    f"odometry stamp {msg.stamp_s:.6f} is {self.last_odom_stamp_s - msg.stamp_s:.6f} s "
                    f"before the last accepted one",
                )
            self.last_odom_stamp_s = msg.stamp_s
        if age_s is not None:
            self.last_age_s[name] = age_s
        return msg

    def _odometry_frames(self, o: Odometry) -> None:
        t = self.table
        if o.frame_id not in t.odom_names:
            raise MessageError(
                "frame",
                f"odometry in frame {o.frame_id!r}, expected the odometry frame "
                f"({', '.join(sorted(t.odom_names))}; frames.odom_frame / odom_aliases)",
            )
        if o.child_frame_id and not t.is_base(o.child_frame_id):
            raise MessageError(
                "frame",
                f"odometry of child frame {o.child_frame_id!r}, expected the base "
                f"({', '.join(sorted(t.base_names))}; frames.base_frame / base_aliases)",
            )

    def _goal_in_odom(self, g: GoalPose) -> GoalPose:
        if g.frame_id in self.table.odom_names:
            return g if g.frame_id == ODOM else GoalPose(g.x_m, g.y_m, ODOM, g.route)
        T = self.table.odom_from(g.frame_id)
        x, y, _ = T[:3, :3] @ np.array([g.x_m, g.y_m, 0.0]) + T[:3, 3]
        route = None
        if g.route is not None:  # the route's points moved alike (z = 0)
            p = np.asarray(g.route, np.float64) @ T[:2, :2].T + T[:2, 3]
            route = tuple((float(a), float(b)) for a, b in p)
            route = (*route[:-1], (float(x), float(y)))  # the same goal bits
        return GoalPose(float(x), float(y), ODOM, route)

    def age_s(self, stamp_s: float) -> tuple[float, str]:
        """(now - stamp [s], which clock "now" was read from)."""
        wall = self.clock.wall() - stamp_s
        if self.stamp_clock == "wall":
            return wall, "wall clock"
        mono = self.clock.now() - stamp_s
        if self.stamp_clock == "monotonic" or abs(mono) < abs(wall):
            return mono, "monotonic clock"
        return wall, "wall clock"

    def _stamp(self, stamp_s: float) -> float:
        """The stamp's age [s]; MessageError beyond the tolerance."""
        age, which = self.age_s(stamp_s)
        if self.tolerance_s is None:
            return age
        if age > self.tolerance_s:
            raise MessageError(
                "stale_stamp",
                f"stamp {stamp_s:.3f} is {age:.3f} s old by the {which} (tolerance {self.tolerance_s:g} s)",
            )
        if age < -self.tolerance_s:
            raise MessageError(
                "future_stamp",
                f"stamp {stamp_s:.3f} is {-age:.3f} s in the future by the {which} "
                f"(tolerance {self.tolerance_s:g} s)",
            )
        return age
