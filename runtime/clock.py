"""The injected clock. Tasks never call time.* themselves: they get a Clock.

`now()` is monotonic seconds and drives every deadline and freshness check, so a wall-clock jump
changes nothing (RELIABILITY #9). `wall()` is epoch seconds, used only to stamp outgoing messages.
"""

from __future__ import annotations

import asyncio
import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Monotonic time [s]."""
        ...

    def wall(self) -> float:
        """Epoch time [s], for message stamps only."""
        ...

    async def sleep_until(self, deadline: float) -> None:
        """Return at or after the monotonic `deadline`."""
        ...


class WallClock:
    """The real clock: time.monotonic for deadlines, time.time for stamps."""

    def now(self) -> float:
        return time.monotonic()

    def wall(self) -> float:
        return time.time()

    async def sleep_until(self, deadline: float) -> None:
        delay = deadline - time.monotonic()
        if delay > 0:
            await asyncio.sleep(delay)
        else:
            await asyncio.sleep(0)  # still yield, so a late task cannot starve the loop


class SimClock:
    """Simulated time, advanced only by the discrete-event scheduler.

    `wall()` is `epoch0 + now()`, so stamps are deterministic for a run.
    """

    def __init__(self, start_s: float = 0.0, epoch0_s: float = 1_700_000_000.0):
        self._t = float(start_s)
        self._epoch0 = float(epoch0_s)

    def now(self) -> float:
        return self._t

    def wall(self) -> float:
        return self._epoch0 + self._t

    def advance_to(self, t: float) -> None:
        if t < self._t:
            raise ValueError(f"simulated time cannot go back ({t} < {self._t})")
        self._t = float(t)

    async def sleep_until(self, deadline: float) -> None:  # pragma: no cover - not used by the sim scheduler
        raise RuntimeError("SimClock is advanced by SimScheduler; tasks must not sleep on it")
