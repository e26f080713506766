"""In-memory drivers implementing the interfaces of drivers/base.py, for tests and in-process runs.

They keep the contracts of the Zenoh drivers (deliver on the loop thread, latest value wins, zero
command on close, non-finite commands never sent, malformed outputs refused and counted) without
any transport, so the runtime tasks can be tested against them.
"""

from __future__ import annotations

import asyncio
import threading
from collections import deque
from dataclasses import dataclass

import numpy as np

from drivers.base import INPUTS, CommandSink, Deliver, OutputSink, SensorSource
from drivers.rejections import InputCounters
from semnav.messages import MessageError, VelocityCommand, validate_command


class MemorySensorSource(SensorSource):
    """Messages pushed by the test, delivered on the loop thread.

    `push(name, msg)` may be called from any thread (like a transport callback): it keeps only the
    latest message per input until the loop flushes it. `deliver_now(name, msg)` delivers at once
    and must be called on the loop thread (simulated-clock tests). `reject(name, reason)` counts a
    rejection as a real driver would.
    """

    def __init__(self, inputs: tuple[str, ...] = tuple(INPUTS)):
        self.inputs = inputs
        self.counters = InputCounters(source="memory")
        self._lock = threading.Lock()
        self._pending: dict[str, object] = {}
        self._flush_scheduled = False
        self._loop: asyncio.AbstractEventLoop | None = None
        self._deliver: Deliver | None = None
        self.closed = False

    def start(self, loop: asyncio.AbstractEventLoop, deliver: Deliver) -> None:
        self._loop, self._deliver = loop, deliver

    def _check(self, name: str) -> None:
        if name not in self.inputs:
            raise KeyError(f"unknown input {name!r}; known: {list(self.inputs)}")
        if self._loop is None:
            raise RuntimeError("MemorySensorSource.start() has not been called")

    def push(self, name: str, msg: object) -> None:
        self._check(name)
        with self._lock:
            if self.closed:
                return
            if name in self._pending:
                self.counters.superseded(name)
            self._pending[name] = msg
            schedule = not self._flush_scheduled
            self._flush_scheduled = True
        if schedule:
            assert self._loop is not None
            self._loop.call_soon_threadsafe(self._flush)

    def deliver_now(self, name: str, msg: object) -> None:
        self._check(name)
        if not self.closed:
            assert self._deliver is not None
            self.counters.received(name)
            self._deliver(name, msg)

    def reject(self, name: str, reason: str, detail: str = "test") -> None:
        self.counters.rejected(name, MessageError(reason, detail))

    def _flush(self) -> None:
        with self._lock:
            out, self._pending = self._pending, {}
            self._flush_scheduled = False
        if self.closed:
            return
        assert self._deliver is not None
        for name, msg in out.items():
            self.counters.received(name)
            self._deliver(name, msg)

    def close(self) -> None:
        self.closed = True

    def stats(self) -> dict:
        return self.counters.stats()


class MemoryCommandSink(CommandSink):
    """Records the commands it was sent (the last `maxlen`); `close()` records a zero."""

    def __init__(self, maxlen: int = 100_000):
        self.commands: deque[VelocityCommand] = deque(maxlen=maxlen)
        self.sent = 0
        self.refused = 0
        self.closed = False

    def send(self, cmd: VelocityCommand) -> None:
        if self.closed:
            return
        try:
            validate_command(cmd)
        except MessageError:
            self.refused += 1
            cmd = VelocityCommand(0.0, 0.0, reason="zero")
        self.commands.append(cmd)
        self.sent += 1

    @property
    def last(self) -> VelocityCommand | None:
        return self.commands[-1] if self.commands else None

    def close(self) -> None:
        if not self.closed:
            self.commands.append(VelocityCommand(0.0, 0.0, reason="zero"))
            self.sent += 1
            self.closed = True

    def stats(self) -> dict:
        return {"sent": self.sent, "refused": self.refused, "errors": 0}


@dataclass(frozen=True)
class Candidates:
    trajs_base: np.ndarray  # (K, T, 2)
    feasible: np.ndarray  # (K,) bool
    costs: np.ndarray  # (K,)
    selected: int | None
    stamp_s: float


class MemoryOutputSink(OutputSink):
    """Keeps the latest of each output, with the same shape checks as the Zenoh sink."""

    def __init__(self) -> None:
        self.plan: tuple[np.ndarray, float] | None = None
        self.candidates: Candidates | None = None
        self.cost_image: tuple[np.ndarray, float, float] | None = None
        self.counters = InputCounters(source="memory-outputs")

    def publish_plan(self, waypoints_odom: np.ndarray, stamp_s: float) -> None:
        wp = np.asarray(waypoints_odom, dtype=np.float64)
        if wp.ndim != 2 or wp.shape[1] != 2:
            self.counters.rejected("plan", MessageError("shape", f"plan must be (T, 2), got {wp.shape}"))
        elif not np.isfinite(wp).all():
            self.counters.rejected("plan", MessageError("nan", "plan has non-finite waypoints"))
        else:
            self.plan = (wp.copy(), float(stamp_s))
            self.counters.received("plan")

    def publish_candidates(
        self,
        trajs_base: np.ndarray,
        feasible: np.ndarray,
        costs: np.ndarray,
        selected: int | None,
        stamp_s: float,
    ) -> None:
        trajs = np.asarray(trajs_base, dtype=np.float32)
        k = trajs.shape[0] if trajs.ndim == 3 else -1
        feas, cost = np.asarray(feasible).reshape(-1), np.asarray(costs, dtype=np.float32).reshape(-1)
        if trajs.ndim != 3 or trajs.shape[2] != 2 or feas.shape != (k,) or cost.shape != (k,):
            self.counters.rejected(
                "candidates", MessageError("shape", f"candidates {trajs.shape}, {feas.shape}, {cost.shape}")
            )
            return
        if selected is not None and not 0 <= selected < k:
            self.counters.rejected("candidates", MessageError("range", f"selected {selected} for K = {k}"))
            return
        self.candidates = Candidates(trajs.copy(), feas.astype(bool), cost.copy(), selected, float(stamp_s))
        self.counters.received("candidates")

    def publish_cost_image(self, cost: np.ndarray, max_cost: float, stamp_s: float) -> None:
        c = np.asarray(cost, dtype=np.float32)
        if c.ndim != 2 or not (np.isfinite(max_cost) and max_cost > 0):
            self.counters.rejected(
                "cost_image", MessageError("shape", f"cost {c.shape}, max_cost {max_cost}")
            )
            return
        self.cost_image = (c.copy(), float(max_cost), float(stamp_s))
        self.counters.received("cost_image")

    def stats(self) -> dict:
        s = self.counters.stats()
        return {"published": s["received"], "refused": s["rejected"]}
