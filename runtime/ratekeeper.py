"""One rate keeper for every task: monotonic deadlines, no catch-up burst, count the lag.

Deadlines lie on a grid `origin + k * period`. A step that ends before the next grid point waits
for it, so a task that keeps its rate stays phase-locked to its start. A step that ends after it
(an overrun) is followed by the next step at once, and the grid is re-anchored there: the
deadlines the step overran are dropped (counted as skipped), never run as a burst of back-to-back
catch-up steps (openpilot Ratekeeper, lerobot CycleTimer), and no idle wait for the next boundary
is added either. A task whose steps take d > period therefore runs every d, as fast as it can
(a 450 ms segmenter at 2.5 Hz: 2.2 Hz, not 1.25 Hz), and its status says so: the configured rate
(`rate_hz`), the achieved one, the step time and the rate it allows (`max_hz`, `keeps_rate`). A
warning is logged when a task's median step time falls behind its period, and an info line when it
keeps up again.

Lateness (start time minus deadline) is measured on every step and a warning is logged when a step
starts more than `lag_warn_fraction` of a period late, at most once per `warn_every_s` per task
(RELIABILITY #5). After an overrun the deadline is the overrun's end, so lateness measures the
scheduler's delay in starting a step, not the task's own slowness (that is `overruns`).

This keeper is the one record of a task's timing: the schedulers report its `stats()` for every
task, and no task keeps its own.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any

import numpy as np

#: Step durations the keep-up verdict is the median of (the latest ones).
DURATION_WINDOW = 20
#: Fewest steps measured before the verdict (and its warning) is given.
MIN_STEPS_FOR_VERDICT = 3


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
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / rate_hz
        self.log = log
        self.lag_warn_s = lag_warn_fraction * self.period_s
        self.warn_every_s = warn_every_s
        self.next_deadline: float = math.nan
        self.steps = 0
        self.overruns = 0  # steps that ended after the next deadline
        self.skipped = 0  # grid deadlines dropped because of overruns (never run late in a burst)
        self.late_steps = 0  # steps that started more than lag_warn_s late
        self.last_lateness_s = 0.0
        self.max_lateness_s = 0.0
        self.last_duration_s = 0.0
        self._last_start: float | None = None
        self._last_warn = -math.inf
        self._behind = False  # the median step time is longer than the period (warned once)
        self.periods_s: deque[float] = deque(maxlen=history)  # measured start-to-start periods
        self.durations_s: deque[float] = deque(maxlen=DURATION_WINDOW)  # the latest step durations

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
        """Record a step end; returns the next deadline: the next grid point, or `now` after an
        overrun (the grid re-anchored there, the overrun deadlines skipped)."""
        self.steps += 1
        self.last_duration_s = now - getattr(self, "_step_start", now)
        self.durations_s.append(self.last_duration_s)
        self._k += 1
        self.next_deadline = self._origin + self._k * self.period_s
        if now > self.next_deadline:
            # The grid points passed during the step: the next one is served by the step starting
            # now, the others are dropped.
            k_now = math.floor((now - self._origin) / self.period_s + 1e-9)
            self.overruns += 1
            self.skipped += k_now - self._k
            self._origin, self._k = now, 0
            self.next_deadline = now
        self._check_keeps_up()
        return self.next_deadline

    # ---- what the status reports -----------------------------------------------------------------
    def step_s_p50(self) -> float | None:
        """Median duration of the latest steps [s] (snapshot to publish for heavy tasks)."""
        return float(np.median(self.durations_s)) if self.durations_s else None

    def max_hz(self) -> float | None:
        """The highest rate the latest steps allow: 1 / their median duration (None: not measured,
        or steps of no duration, as light tasks have under the simulated clock)."""
        d = self.step_s_p50()
        return 1.0 / d if d is not None and d > 0 else None

    def keeps_rate(self) -> bool | None:
        """Whether the median step fits in the period; None before `MIN_STEPS_FOR_VERDICT` steps."""
        d = self.step_s_p50()
        if d is None or len(self.durations_s) < MIN_STEPS_FOR_VERDICT:
            return None
        return d <= self.period_s

    def _check_keeps_up(self) -> None:
        keeps = self.keeps_rate()
        if keeps is None or (not keeps) == self._behind:
            return  # no verdict yet, or no change
        self._behind = not keeps
        if self.log is None:
            return
        max_hz = self.max_hz()
        figures = {
            "configured_hz": round(self.rate_hz, 4),
            "max_hz": None if max_hz is None else round(max_hz, 3),
            "step_ms_p50": round((self.step_s_p50() or 0.0) * 1e3, 1),
        }
        if self._behind:
            self.log.warning("task slower than its configured rate; running it as fast as it can", **figures)
        else:
            self.log.info("task keeps its configured rate again", **figures)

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
        hz, max_hz, step_s = self.achieved_hz(), self.max_hz(), self.step_s_p50()
        return {
            "rate_hz": round(self.rate_hz, 4),  # configured
            "achieved_hz": None if hz is None else round(hz, 3),  # over the latest 50 periods
            "max_hz": None if max_hz is None else round(max_hz, 3),  # what the step time allows
            "keeps_rate": self.keeps_rate(),
            "step_ms_p50": None if step_s is None else round(step_s * 1e3, 3),
            "steps": self.steps,
            "overruns": self.overruns,
            "skipped": self.skipped,
            "late_steps": self.late_steps,
            "last_latency_ms": round(self.last_duration_s * 1e3, 3),
            "max_lateness_ms": round(self.max_lateness_s * 1e3, 3),
        }
