"""Status, at `rates.tasks.status_hz`: one JSON-ready structure for introspection.

It holds each task's achieved rate, overruns and last latency, the age of every slot, the current
plan and mode, and the counts of switches, recoveries and rejected inputs. The Zenoh queryable
`semnav/status` replies with the latest one.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from runtime.slots import SlotBoard
from runtime.task import Task


class StatusTask(Task):
    name = "status"

    def __init__(self, rate_hz: float, board: SlotBoard, collect: Callable[[float], dict[str, Any]]):
        super().__init__(rate_hz=rate_hz)
        self.board = board
        self.collect = collect

    def step(self, now: float) -> None:
        self.board["status"].write(self.collect(now))
