"""The asyncio runtime: clock, latest-value slots, rate keeper, tasks and the two schedulers."""

from runtime.clock import Clock, SimClock, WallClock
from runtime.ratekeeper import RateKeeper
from runtime.realtime import RealtimeScheduler
from runtime.simulated import SimScheduler
from runtime.slots import Slot, SlotBoard, Stamped
from runtime.task import Task

__all__ = [
    "Clock",
    "RateKeeper",
    "RealtimeScheduler",
    "SimClock",
    "SimScheduler",
    "Slot",
    "SlotBoard",
    "Stamped",
    "Task",
    "WallClock",
]
