"""One rate keeper for every task: monotonic deadlines, skip rather than burst, count the lag.

After an overrun the keeper moves the next deadline to the first period boundary still ahead, so a
task that fell behind does not run a burst of back-to-back steps to catch up (openpilot
Ratekeeper, lerobot CycleTimer). Lateness (start time minus deadline) is measured on every step and
a warning is logged when a step starts more than `lag_warn_fraction` of a period late, at most
once per `warn_every_s` per task (RELIABILITY #5).
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np


class RateKeeper:
    def __init__(
        self,
        name: str,
        rate_hz: float,
        log: Any = None,
        lag_warn_fraction: float = 0.5,
        warn_every_s: float = 5.0,
        history: int = 3000,
    ):
        if not rate_hz > 0:
            raise ValueError(f"{name}: rate must be > 0 (got {rate_hz})")
        self.name = name
        self.period_s = 1.0 / rate_hz
        self.log = log
        self.lag_warn_s = lag_warn_fraction * self.period_s
        self.warn_every_s = warn_every_s
        self.next_deadline: float = math.nan
        self.steps = 0
        self.overruns = 0  # steps that ended after the next deadline
        self.skipped = 0  # deadlines dropped because of overruns
        self.late_steps = 0  # steps that started more than lag_warn_s late
        self.last_lateness_s = 0.0
        self.max_lateness_s = 0.0
        self.last_duration_s = 0.0
        self._last_start: float | None = None
        self._last_warn = -math.inf
        self.periods_s: deque[float] = deque(maxlen=history)  # measured start-to-start periods

    def start(self, now: float) -> None:
        # Deadlines are origin + k * period with an integer k, so they never drift with rounding.
        self._origin = now
        self._k = 0
        self.next_deadline = now

    def step_started(self, now: float) -> float:
        """Record a step start; returns its lateness [s]."""
        lateness = max(0.0, now - self.next_deadline)
        self.last_lateness_s = lateness
        self.max_lateness_s = max(self.max_lateness_s, lateness)
        if self._last_start is not None:
            self.periods_s.append(now - self._last_start)
        self._last_start = now
        self._step_start = now
        if lateness > self.lag_warn_s:
            self.late_steps += 1
            if self.log is not None and now - self._last_warn >= self.warn_every_s:
                self._last_warn = now
                self.log.warning(
                    "task late",
                    lateness_ms=round(lateness * 1e3, 2),
                    period_ms=round(self.period_s * 1e3, 2),
                    late_steps=self.late_steps,
                    overruns=self.overruns,
                )
        return lateness

    def step_finished(self, now: float) -> float:
        """Record a step end; returns the next deadline (skipping any already missed)."""
        self.steps += 1
        self.last_duration_s = now - getattr(self, "_step_start", now)
        self._k += 1
        self.next_deadline = self._origin + self._k * self.period_s
        if now > self.next_deadline:
            k_now = math.ceil((now - self._origin) / self.period_s - 1e-9)
            self.overruns += 1
            self.skipped += k_now - self._k
            self._k = k_now
            self.next_deadline = self._origin + self._k * self.period_s
        return self.next_deadline

    def achieved_hz(self) -> float | None:
        if not self.periods_s:
            return None
        recent = list(self.periods_s)[-50:]
        mean = sum(recent) / len(recent)
        return 1.0 / mean if mean > 0 else None

    def period_stats_ms(self) -> dict[str, float]:
        if not self.periods_s:
            return {}
        p = np.asarray(self.periods_s) * 1e3
        return {
            "mean_period_ms": float(p.mean()),
            "period_p50_ms": float(np.percentile(p, 50)),
            "period_p99_ms": float(np.percentile(p, 99)),
            "period_max_ms": float(p.max()),
        }

    def stats(self) -> dict[str, Any]:
        hz = self.achieved_hz()
        return {
            "rate_hz": round(1.0 / self.period_s, 4),
            "achieved_hz": None if hz is None else round(hz, 3),
            "steps": self.steps,
            "overruns": self.overruns,
            "skipped": self.skipped,
            "late_steps": self.late_steps,
            "last_latency_ms": round(self.last_duration_s * 1e3, 3),
            "max_lateness_ms": round(self.max_lateness_s * 1e3, 3),
        }
