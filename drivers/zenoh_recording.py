"""The recording tap: every sample on the runtime's input and output keys, into the MCAP recorder.

It declares its own subscribers next to the sensor source's (a session's subscribers also receive
that session's own puts, so `cmd_vel`, the plan and the cost image are recorded as sent). The
callback runs on zenoh's thread (`direct_callback`: no zenoh-python queue in between), copies the payload and queues it with `Recorder.write`, which never blocks (a full queue
drops and counts); the bytes are written exactly as received, CDR as on the wire, under the ROS 2
topic of the key (`ouster/points` -> `/ouster/points`). The keys and their types are the published
rows of the one topic table (`drivers.topics.recorded_keys`): every input on both camera
transports, and the command, plan, candidate set and cost image.
"""

from __future__ import annotations

import time
from functools import partial
from typing import Any

from drivers.topics import recorded_keys
from drivers.zenoh_session import direct_callback
from semnav.config.schema import ZenohConfig
from semnav.log import get_logger


class RecordingTap:
    def __init__(self, session: Any, cfg: ZenohConfig, recorder: Any):
        self.recorder = recorder
        self.keys = recorded_keys(cfg)  # {zenoh key: ROS 2 type}
        self.errors = 0
        self._log = get_logger("drivers.zenoh_recording")
        self._subs = [
            session.declare_subscriber(k, direct_callback(partial(self._on_sample, k, t)))
            for k, t in self.keys.items()
        ]

    def _on_sample(self, topic: str, ros_type: str, sample: Any) -> None:
        """Zenoh thread: copy and queue (Recorder.write never blocks)."""
        try:
            self.recorder.write(topic, ros_type, sample.payload.to_bytes(), time.time_ns())
        except Exception:
            self.errors += 1

    def close(self) -> None:
        for s in self._subs:
            try:
                s.undeclare()
            except Exception as exc:
                self._log.debug("undeclare failed", error=str(exc))
        self._subs.clear()
