"""The driver interfaces: where sensor data comes from, where commands and tool outputs go.

Each driver is one file implementing one of these (`zenoh_sensors`, `zenoh_command`,
`zenoh_outputs`), paired with an in-memory fake in `drivers/memory.py` that tests hand to the
runtime tasks instead.

Threading contract: a `SensorSource` may receive on any thread, but it calls `deliver` ON THE EVENT
LOOP THREAD, with an already validated `semnav.messages` object, so the runtime writes it straight
into a latest-value slot. `CommandSink.send` and the `OutputSink` methods are called from the loop
and must not block.
"""

from __future__ import annotations

import asyncio
from abc import ABC, abstractmethod
from collections.abc import Callable

import numpy as np

from semnav.messages import VelocityCommand

#: (input name, validated semnav.messages object); called on the event loop thread.
Deliver = Callable[[str, object], None]

#: Input names and the internal type delivered under each.
INPUTS: dict[str, str] = {
    "lidar": "PointCloud",
    "camera": "CameraImage",
    "camera_info": "CameraIntrinsics",
    "odom": "Odometry",
    "goal": "GoalPose",
    "gps": "GpsFix",
    "gps_goal": "GpsGoal",  # optional
    "gt_classes": "ClassImage",  # simulator only: ground truth for the oracle segmenter
}


class SensorSource(ABC):
    """Delivers validated sensor messages into the runtime."""

    @abstractmethod
    def start(self, loop: asyncio.AbstractEventLoop, deliver: Deliver) -> None:
        """Begin delivering; `deliver` is always called on `loop`'s thread."""

    @abstractmethod
    def close(self) -> None:
        """Stop delivering and release the transport. Idempotent."""

    @abstractmethod
    def stats(self) -> dict:
        """{"received": {name: n}, "rejected": {name: {reason: n}}, "superseded": {name: n}}.

        "superseded" counts messages replaced by a newer one before they were decoded (latest
        value wins under a flood). Safe to call from any thread.
        """


class CommandSink(ABC):
    """Sends velocity commands to the robot."""

    @abstractmethod
    def send(self, cmd: VelocityCommand) -> None:
        """Publish one command (called at the planner rate). Never sends a non-finite value."""

    @abstractmethod
    def close(self) -> None:
        """Publish a zero command, then release the transport. Idempotent."""


class OutputSink(ABC):
    """Low-rate outputs for tools (plan, candidate set, cost image)."""

    @abstractmethod
    def publish_plan(self, waypoints_odom: np.ndarray, stamp_s: float) -> None:
        """The executing plan, (T, 2) waypoints [m] in the odometry frame."""

    @abstractmethod
    def publish_candidates(
        self,
        trajs_base: np.ndarray,
        feasible: np.ndarray,
        costs: np.ndarray,
        selected: int | None,
        stamp_s: float,
    ) -> None:
        """The K candidates (K, T, 2) [m] in the base frame, feasible (K,) bool, costs (K,), the
        selected index (None when no candidate is feasible)."""

    @abstractmethod
    def publish_cost_image(self, cost: np.ndarray, max_cost: float, stamp_s: float) -> None:
        """The semantic cost image I_c (H, W) float32 and the cost that maps to white."""

    def close(self) -> None:  # noqa: B027 - optional: sinks without resources need nothing
        """Release the transport. Idempotent."""
