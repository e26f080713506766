"""The simulated-clock, discrete-event scheduler (evaluation, replay, tests).

It runs the same Task objects as the real-time scheduler, faster than real time and
deterministically. Events are ordered by (time, kind, order): at equal times, a heavy task's
result is published before any step starts, and tasks start in registration order.

Compute latency is modelled honestly: a heavy task's outputs are published `latency` seconds after
its step started, where the latency is the task's configured `latency_s`, or the measured wall time
of its compute when `latency_s` is None (or in `measured` mode). While a step is in flight the task
is busy, exactly like a worker thread: deadlines that pass meanwhile are skipped by the RateKeeper.
"""

from __future__ import annotations

import heapq
import time
from collections.abc import Callable, Sequence
from typing import Any, Literal

from runtime.clock import SimClock
from runtime.ratekeeper import RateKeeper
from runtime.task import Task
from semnav.log import get_logger

_PUBLISH, _START = 0, 1
LatencyMode = Literal["configured", "measured", "zero"]


class SimScheduler:
    def __init__(
        self,
        tasks: Sequence[Task],
        clock: SimClock | None = None,
        latency_mode: LatencyMode = "configured",
        measured_scale: float = 1.0,
    ):
        names = [t.name for t in tasks]
        if len(set(names)) != len(names):
            raise ValueError(f"task names must be unique (got {names})")
        self.tasks = list(tasks)
        self.clock = clock or SimClock()
        self.latency_mode = latency_mode
        self.measured_scale = measured_scale
        self.keepers = {t.name: RateKeeper(t.name, t.rate_hz, log=t.log) for t in self.tasks}
        self._order = {t.name: i for i, t in enumerate(self.tasks)}
        self._heap: list[tuple[float, int, int, int, Callable[[], None]]] = []
        self._counter = 0
        self._started = False
        self.stop_reason: str | None = None
        self.shutdown_hooks: list[Callable[[], Any]] = []
        self.log = get_logger("sim-scheduler")

    # ---- control -------------------------------------------------------------------------------
    def request_stop(self, reason: str = "requested") -> None:
        if self.stop_reason is None:
            self.stop_reason = reason

    def add_shutdown_hook(self, hook: Callable[[], Any]) -> None:
        self.shutdown_hooks.append(hook)

    def status(self) -> dict[str, Any]:
        return {
            t.name: {**self.keepers[t.name].stats(), "errors": t.errors, **t.status()} for t in self.tasks
        }

    # ---- events --------------------------------------------------------------------------------
    def _push(self, t: float, kind: int, order: int, fn: Callable[[], None]) -> None:
        self._counter += 1
        heapq.heappush(self._heap, (t, kind, order, self._counter, fn))

    def _latency(self, task: Task, wall_s: float) -> float:
        if self.latency_mode == "zero":
            return 0.0
        if self.latency_mode == "measured" or task.latency_s is None:
            return wall_s * self.measured_scale
        return float(task.latency_s)

    def _start_step(self, task: Task) -> None:
        rk = self.keepers[task.name]
        t0 = self.clock.now()
        rk.step_started(t0)
        try:
            if task.heavy:
                inputs = task.snapshot(t0)
                w0 = time.perf_counter()
                outputs = task.compute(inputs, t0)
                lat = self._latency(task, time.perf_counter() - w0)
                done = t0 + lat
                self._push(done, _PUBLISH, self._order[task.name], lambda: self._finish(task, outputs, done))
                return
            task.step(t0)
        except Exception as exc:
            task.errors += 1
            task.log.error("step failed", error=repr(exc), errors=task.errors, exc_info=True)
        self._schedule_next(task, t0)

    def _finish(self, task: Task, outputs: Any, done: float) -> None:
        try:
            task.publish(outputs, done)
        except Exception as exc:
            task.errors += 1
            task.log.error("publish failed", error=repr(exc), errors=task.errors, exc_info=True)
        self._schedule_next(task, done)

    def _schedule_next(self, task: Task, end: float) -> None:
        nxt = self.keepers[task.name].step_finished(end)
        self._push(nxt, _START, self._order[task.name], lambda: self._start_step(task))

    def _ensure_started(self) -> None:
        if self._started:
            return
        self._started = True
        now = self.clock.now()
        for task in self.tasks:
            self.keepers[task.name].start(now)
            task.on_start(now)
            self._push(now, _START, self._order[task.name], lambda task=task: self._start_step(task))

    # ---- running -------------------------------------------------------------------------------
    def run(self, duration_s: float) -> str:
        """Advance simulated time over [now, now + duration_s), or until a task calls request_stop.

        The window is half-open, so 60 s of a 50 Hz task is exactly 3000 steps, and a second call
        continues where the first stopped.
        """
        self._ensure_started()
        end = self.clock.now() + duration_s
        while self._heap and self.stop_reason is None:
            t = self._heap[0][0]
            if t >= end - 1e-9:
                break
            _, _, _, _, fn = heapq.heappop(self._heap)
            self.clock.advance_to(t)
            fn()
        if self.stop_reason is None:
            # Never past a pending event: one just under `end` (float rounding) runs next call.
            nxt = self._heap[0][0] if self._heap else end
            self.clock.advance_to(max(self.clock.now(), min(end, nxt)))
        return self.stop_reason or "duration elapsed"

    def shutdown(self) -> None:
        """Cancel in order, then the shutdown hooks: the same sequence as the real-time scheduler."""
        for task in self.tasks:
            try:
                task.on_stop()
            except Exception as exc:
                self.log.error("on_stop failed", task=task.name, error=repr(exc))
        for hook in self.shutdown_hooks:
            try:
                hook()
            except Exception as exc:
                self.log.error("shutdown hook failed", error=repr(exc))
