"""The runtime task: a small class with a rate and a step over the slots.

Light tasks override `step(now)`, which runs on the event loop. Heavy tasks (model inference) set
`heavy = True` and split the step in three so that the compute can run off the loop:

    inputs  = task.snapshot(now)          # on the loop: read the slots it needs (cheap)
    outputs = task.compute(inputs, now)   # in a worker thread (real time), or at once (simulated)
    task.publish(outputs, done_at)        # on the loop: write its result slots

Under the simulated scheduler `publish` happens `latency_s` after the step started, so the rest of
the system sees the result exactly as late as it would on the robot.
"""

from __future__ import annotations

from typing import Any

from semnav.log import get_logger


class Task:
    name: str = "task"
    heavy: bool = False

    def __init__(self, name: str | None = None, rate_hz: float = 1.0, latency_s: float | None = None):
        if name is not None:
            self.name = name
        if not rate_hz > 0:
            raise ValueError(f"{self.name}: rate must be > 0 (got {rate_hz})")
        self.rate_hz = float(rate_hz)
        # Simulated compute latency [s]; None = measured from the compute's wall time.
        self.latency_s = latency_s
        self.errors = 0
        self.log = get_logger("runtime", task=self.name)

    # ---- light tasks ---------------------------------------------------------------------------
    def step(self, now: float) -> None:
        """One step on the event loop. Heavy tasks use snapshot/compute/publish instead."""
        self.publish(self.compute(self.snapshot(now), now), now)

    # ---- heavy tasks ---------------------------------------------------------------------------
    def snapshot(self, now: float) -> Any:
        return None

    def compute(self, inputs: Any, now: float) -> Any:
        return None

    def publish(self, outputs: Any, now: float) -> None:
        return None

    # ---- lifecycle -----------------------------------------------------------------------------
    def on_start(self, now: float) -> None:
        """Called once before the first step."""

    def on_stop(self) -> None:
        """Called once when the task is cancelled (in the scheduler's stop order)."""

    def status(self) -> dict[str, Any]:
        """Task-specific figures for the status structure (counts, last result)."""
        return {}
