"""Latest-value slots: the only shared state between runtime tasks.

A slot holds the newest value with the monotonic stamp it was written at, a sequence number and,
from the rate table, a staleness timeout. Writers never block and never queue: a new value replaces
the old one (a flood of messages cannot grow memory, RELIABILITY #8). Readers take the newest value,
or await one newer than a sequence number they have already seen.

Writes happen on the event-loop thread. Transport threads hand values over with
`write_threadsafe(loop, value)`, which is `loop.call_soon_threadsafe` and returns at once.
"""

from __future__ import annotations

import asyncio
import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from runtime.clock import Clock

T = TypeVar("T")


@dataclass(frozen=True)
class Stamped(Generic[T]):
    value: T
    stamp: float  # monotonic time of the write [s]
    seq: int  # 1 for the first write


class Slot(Generic[T]):
    def __init__(self, name: str, clock: Clock, timeout_s: float | None = None):
        self.name = name
        self.timeout_s = timeout_s  # None: never stale once written
        self._clock = clock
        self._latest: Stamped[T] | None = None
        self._waiters: list[tuple[int, asyncio.Future[Stamped[T]]]] = []

    # ---- writing -------------------------------------------------------------------------------
    def write(self, value: T, stamp: float | None = None) -> int:
        """Store `value` as the newest; O(1), never blocks. Returns the new sequence number."""
        seq = (self._latest.seq if self._latest else 0) + 1
        item = Stamped(value, self._clock.now() if stamp is None else stamp, seq)
        self._latest = item  # one reference assignment: readers on other threads see old or new
        if self._waiters:
            keep = []
            for after, fut in self._waiters:
                if fut.done():
                    continue
                if seq > after:
                    fut.set_result(item)
                else:
                    keep.append((after, fut))
            self._waiters = keep
        return seq

    def write_threadsafe(self, loop: asyncio.AbstractEventLoop, value: T) -> None:
        """From a transport thread: schedule the write on the loop and return immediately."""
        loop.call_soon_threadsafe(self.write, value)

    # ---- reading -------------------------------------------------------------------------------
    def latest(self) -> Stamped[T] | None:
        return self._latest

    @property
    def value(self) -> T | None:
        return self._latest.value if self._latest else None

    @property
    def seq(self) -> int:
        return self._latest.seq if self._latest else 0

    def age(self, now: float | None = None) -> float:
        """Seconds since the last write; inf if never written."""
        if self._latest is None:
            return math.inf
        return (self._clock.now() if now is None else now) - self._latest.stamp

    def fresh(self, now: float | None = None) -> bool:
        """Written, and (if it has a timeout) not older than the timeout."""
        if self._latest is None:
            return False
        return self.timeout_s is None or self.age(now) <= self.timeout_s

    async def wait_newer(self, seq: int, timeout_s: float | None = None) -> Stamped[T]:
        """Wait for a value with sequence number > `seq` (returns at once if there is one)."""
        if self._latest is not None and self._latest.seq > seq:
            return self._latest
        fut: asyncio.Future[Stamped[T]] = asyncio.get_running_loop().create_future()
        self._waiters.append((seq, fut))
        if timeout_s is None:
            return await fut
        return await asyncio.wait_for(fut, timeout_s)


class SlotBoard:
    """A named set of slots sharing one clock; the runtime's whole shared state."""

    def __init__(self, clock: Clock):
        self.clock = clock
        self._slots: dict[str, Slot[Any]] = {}

    def add(self, name: str, timeout_s: float | None = None) -> Slot[Any]:
        if name in self._slots:
            raise KeyError(f"slot {name!r} already exists")
        slot: Slot[Any] = Slot(name, self.clock, timeout_s)
        self._slots[name] = slot
        return slot

    def __getitem__(self, name: str) -> Slot[Any]:
        return self._slots[name]

    def __contains__(self, name: str) -> bool:
        return name in self._slots

    def names(self) -> list[str]:
        return list(self._slots)

    def all_fresh(self, names: Iterable[str], now: float | None = None) -> bool:
        """openpilot's `valid`: every named input is fresh."""
        return all(self._slots[n].fresh(now) for n in names)

    def stale(self, names: Iterable[str], now: float | None = None) -> list[str]:
        return [n for n in names if not self._slots[n].fresh(now)]

    def ages(self, now: float | None = None) -> dict[str, float | None]:
        now = self.clock.now() if now is None else now
        out: dict[str, float | None] = {}
        for n, s in self._slots.items():
            a = s.age(now)
            out[n] = None if math.isinf(a) else round(a, 4)
        return out
