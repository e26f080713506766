"""The simulator as a runtime task: the in-process world for closed-loop tests and evaluation.

At `physics_hz` it applies the latest gated velocity command to the simulated robot and delivers
odometry; at their own rates it delivers LiDAR scans and camera frames (with the ground-truth class
image, for the oracle segmenter only). Everything goes through `Runtime.deliver`, the same
validation path as real drivers. It stops the scheduler on a collision or a timeout.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from runtime.task import Task
from semnav.messages import CameraImage, ClassImage, GoalPose, Odometry, PointCloud
from semnav.sim.episode import SimEpisode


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
    ):
        super().__init__(rate_hz=physics_hz)
        self.ep = episode
        self.board = board
        self.deliver = deliver
        self.stop = stop
        self.timeout_s = timeout_s
        self.periods = {"lidar": 1.0 / lidar_hz, "camera": 1.0 / camera_hz, "odom": 1.0 / odom_hz}
        self._next = {k: 0.0 for k in self.periods}
        self._last_t: float | None = None
        # Fault injection for tests: {"odom": (t_from, t_to)} silences a stream over an interval.
        self.faults = faults or {}
        self.goal_sent = False

    def _silenced(self, name: str, now: float) -> bool:
        win = self.faults.get(name)
        return win is not None and win[0] <= now < win[1]

    def step(self, now: float) -> None:
        if self._last_t is not None:
            cmd = self.board["command"].value
            v, w = (cmd.v_mps, cmd.w_radps) if cmd is not None else (0.0, 0.0)
            self.ep.step(v, w, now - self._last_t)
        self._last_t = now
        if not self.goal_sent:
            self.deliver("goal", GoalPose(*self.ep.goal_odom))
            self.goal_sent = True
        o = self.ep.odometry()
        due = {k: now >= self._next[k] - 1e-9 for k in self.periods}
        if due["odom"] and not self._silenced("odom", now):
            self.deliver("odom", Odometry(o.x_m, o.y_m, o.yaw_rad, o.v_mps, o.w_radps, now))
        if due["lidar"] and not self._silenced("lidar", now):
            scan = self.ep.lidar_scan()
            self.deliver("lidar", PointCloud(scan.points, now, "base"))
        if due["camera"] and not self._silenced("camera", now):
            frame = self.ep.camera_frame()
            self.deliver("gt_classes", ClassImage(frame.classes, now))
            self.deliver("camera", CameraImage(frame.rgb, now))
        for k, is_due in due.items():
            if is_due:
                self._next[k] = max(self._next[k] + self.periods[k], now - 1e-9)
        if self.stop is not None:
            if self.ep.done:
                self.stop("collision")
            elif self.timeout_s is not None and now >= self.timeout_s:
                self.stop("timeout")
            else:
                gs = self.board["goal_state"].value
                if gs is not None and gs.reached:
                    self.stop("goal reached")

    def status(self) -> dict[str, Any]:
        return {"t_s": round(self.ep.t_s, 3), "collisions": self.ep.log.collisions}
