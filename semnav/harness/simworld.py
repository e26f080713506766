"""The simulator as a runtime task: the in-process world for closed-loop tests and evaluation.

At `physics_hz` it applies the latest gated velocity command to the simulated robot and delivers
odometry; at their own rates it delivers LiDAR scans and camera frames (with the ground-truth class
image, for the oracle segmenter only). Everything goes through `Runtime.deliver`, the same
validation path as real drivers. It stops the scheduler on a collision or a timeout.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from runtime.task import Task
from semnav.geometry import latlon_from_enu
from semnav.messages import CameraImage, ClassImage, GoalPose, GpsFix, GpsGoal, Odometry, PointCloud
from semnav.sim.episode import SimEpisode

#: Latitude/longitude of the simulated world's origin (its south-west corner) for GPS fixes.
SIM_ORIGIN_LATLON = (45.0628, 7.6601)


#: A robot that stays within this of where it stood `stall_s` before has stalled [m].
STALL_RADIUS_M = 2.0


class SimWorldTask(Task):
    name = "sim"

    def __init__(
        self,
        episode: SimEpisode,
        board: Any,
        deliver: Callable[[str, object], None],
        physics_hz: float = 50.0,
        lidar_hz: float = 10.0,
        camera_hz: float = 10.0,
        odom_hz: float = 50.0,
        stop: Callable[[str], None] | None = None,
        timeout_s: float | None = None,
        faults: dict[str, Any] | None = None,
        record_commands: bool = False,
        camera_rgb: bool = True,
        camera_scale: float = 1.0,
        gps_hz: float | None = None,
        stall_s: float | None = None,
        stall_radius_m: float = STALL_RADIUS_M,
        route_odom: tuple[tuple[float, float], ...] | None = None,
    ):
        super().__init__(rate_hz=physics_hz)
        self.route_odom = route_odom  # a route to the goal sent with it (odometry frame), or None
        self.ep = episode
        self.board = board
        self.deliver = deliver
        self.stop = stop
        self.timeout_s = timeout_s
        # stall_s: stop ("stalled") once the robot has stayed within stall_radius_m of an anchor
        # for that long (turning in place, blocked); the anchor moves to the robot whenever it
        # leaves that disc. It saves waiting out the rest of the time limit. None = never.
        self.stall_s = stall_s if stall_s is not None and stall_s > 0 else None
        self.stall_radius_m = stall_radius_m
        self._anchor: tuple[float, float, float] | None = None  # (t, x, y) the robot stays near
        self.periods = {"lidar": 1.0 / lidar_hz, "camera": 1.0 / camera_hz, "odom": 1.0 / odom_hz}
        self._next = {k: 0.0 for k in self.periods}
        self._last_t: float | None = None
        # Fault injection: {stream: (t_from, t_to)} silences a stream over [t_from, t_to);
        # {stream: (t_from, t_to, "nan")} sends it with NaN fields instead, and
        # {"lidar": (t_from, t_to, "empty")} sends empty clouds (streams: odom, lidar, camera).
        self.faults = {
            k: (float(v[0]), float(v[1]), v[2] if len(v) > 2 else "drop") for k, v in (faults or {}).items()
        }
        self.goal_sent = False
        self.record_commands = record_commands
        self.applied: list[tuple[float, float, float]] = []  # (t, v, w) applied to the robot
        # camera_rgb=False: the segmenter reads only the ground-truth classes (the oracle), so the
        # frame is rendered without shading and the image slot gets a black frame of the right size.
        self.camera_rgb = camera_rgb
        self.camera_scale = camera_scale
        self._black: np.ndarray | None = None
        # gps_hz: a GPS-like fix of the true position (world x = east, y = north, around SIM_ORIGIN)
        # and the goal sent as latitude/longitude, as on a robot with GPS-RTK (the paper's).
        self.gps = gps_hz is not None and gps_hz > 0
        if self.gps:
            self.periods["gps"] = 1.0 / float(gps_hz)  # type: ignore[arg-type]
            self._next["gps"] = 0.0

    def _fault(self, name: str, now: float) -> str | None:
        f = self.faults.get(name)
        return f[2] if f is not None and f[0] <= now < f[1] else None

    def step(self, now: float) -> None:
        if self._last_t is not None:
            cmd = self.board["command"].value
            v, w = (cmd.v_mps, cmd.w_radps) if cmd is not None else (0.0, 0.0)
            self.ep.step(v, w, now - self._last_t)
            if self.record_commands:
                self.applied.append((now, v, w))
        self._last_t = now
        if not self.goal_sent:
            if self.gps:
                self.deliver("gps_goal", GpsGoal(*latlon_from_enu(*self.ep.goal_xy, *SIM_ORIGIN_LATLON)))
            else:
                self.deliver("goal", GoalPose(*self.ep.goal_odom, "odom", self.route_odom))
            self.goal_sent = True
        o = self.ep.odometry()
        due = {k: now >= self._next[k] - 1e-9 for k in self.periods}
        nan = float("nan")
        if due["odom"] and (f := self._fault("odom", now)) != "drop":
            x = nan if f == "nan" else o.x_m
            self.deliver("odom", Odometry(x, o.y_m, o.yaw_rad, o.v_mps, o.w_radps, now))
        if due["lidar"] and (f := self._fault("lidar", now)) != "drop":
            if f == "empty":
                pts = np.zeros((0, 4), np.float32)
            else:
                pts = self.ep.lidar_scan().points
                if f == "nan":
                    pts = np.full_like(pts, nan)
            self.deliver("lidar", PointCloud(pts, now, "base"))
        if self.gps and due["gps"] and (xy := self.ep.sim.gps()) is not None:
            self.deliver("gps", GpsFix(*latlon_from_enu(*xy, *SIM_ORIGIN_LATLON), 0.0, now))
        if due["camera"] and (f := self._fault("camera", now)) != "drop":
            frame = self.ep.camera_frame(rgb=self.camera_rgb, scale=self.camera_scale)
            rgb = frame.rgb
            if rgb is None:
                if self._black is None or self._black.shape[:2] != frame.classes.shape:
                    self._black = np.zeros((*frame.classes.shape, 3), np.uint8)
                rgb = self._black
            self.deliver("gt_classes", ClassImage(frame.classes, now))
            self.deliver("camera", CameraImage(rgb, now if f != "nan" else nan))
        for k, is_due in due.items():
            if is_due:
                self._next[k] = max(self._next[k] + self.periods[k], now - 1e-9)
        if self.stop is not None:
            if self.ep.done:
                self.stop("collision")
            elif (gs := self.board["goal_state"].value) is not None and gs.reached:
                self.stop("goal reached")
            elif self.timeout_s is not None and now >= self.timeout_s:
                self.stop("timeout")
            elif self._stalled(now):
                self.stop("stalled")

    def _stalled(self, now: float) -> bool:
        """True once the true position has stayed within `stall_radius_m` of an anchor for
        `stall_s`; the anchor moves to the robot whenever it leaves that disc."""
        if self.stall_s is None:
            return False
        x, y = (float(v) for v in self.ep.sim.state.pose[:2])
        a = self._anchor
        if a is None or math.hypot(x - a[1], y - a[2]) > self.stall_radius_m:
            self._anchor = (now, x, y)
            return False
        return now - a[0] >= self.stall_s

    def status(self) -> dict[str, Any]:
        return {"t_s": round(self.ep.t_s, 3), "collisions": self.ep.log.collisions}
