"""`semnav bench`: per-module timings, each next to a baseline measured in the same run.

A case module exposes `CASES: list[BenchCase]` and is listed in `CASE_MODULES`. The runner warms up
each callable, then reports the median of repeated calls, interleaving fast path and baseline so
that machine noise hits both alike. A case that cannot run on this machine (`gpu_pipeline` without
a CUDA device) raises `BenchSkipped`, and the table gives its reason in place of its figures.
"""

from __future__ import annotations

import importlib
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from semnav.config import RootConfig

# Dotted module names, imported lazily; each exposes CASES.
CASE_MODULES: list[str] = [
    "semnav.bench.cases_models",
    "semnav.bench.cases_clipseg",
    "semnav.bench.cases_selection",
    "semnav.bench.cases_sim",
    "semnav.bench.cases_recording",
    "semnav.bench.cases_runtime",
    "semnav.bench.cases_gpu",
]


@dataclass(frozen=True)
class BenchContext:
    cfg: RootConfig
    device: str = "cpu"
    threads: int = 2
    repeats: int = 20
    quick: bool = False  # fewer repeats, for tests


Fn = Callable[[], Any]


class BenchSkipped(Exception):
    """Raised by a case that cannot run on this machine (e.g. no GPU); its message says why."""


@dataclass(frozen=True)
class BenchCase:
    name: str
    baseline: str  # what the baseline is, in words
    setup: Callable[[BenchContext], tuple[Fn, Fn]] | None = None
    custom: Callable[[BenchContext], dict[str, Any]] | None = None
    notes: str = ""
    # Baselines that take seconds get fewer repeats.
    baseline_repeats: int | None = None


@dataclass
class BenchResult:
    name: str
    ms: float
    baseline_ms: float
    baseline: str
    notes: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    skipped: str | None = None  # why the case did not run here (`BenchSkipped`); None: it ran

    @property
    def speedup(self) -> float:
        return self.baseline_ms / self.ms if self.ms > 0 else float("inf")

    def to_json(self) -> dict[str, Any]:
        if self.skipped is not None:
            return {"skipped": self.skipped, "baseline": self.baseline}
        out: dict[str, Any] = {"ms": self.ms, "baseline_ms": self.baseline_ms, "baseline": self.baseline}
        if self.notes:
            out["notes"] = self.notes
        out.update(self.extra)
        return out


def all_cases() -> list[BenchCase]:
    cases: list[BenchCase] = []
    for name in CASE_MODULES:
        cases.extend(importlib.import_module(name).CASES)
    return cases


def median_ms(fn: Fn, repeats: int, warmup: int = 2) -> float:
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(samples)


def run_case(case: BenchCase, ctx: BenchContext) -> BenchResult:
    try:
        return _run_case(case, ctx)
    except BenchSkipped as exc:
        return BenchResult(case.name, float("nan"), float("nan"), case.baseline, case.notes, skipped=str(exc))


def _run_case(case: BenchCase, ctx: BenchContext) -> BenchResult:
    if case.custom is not None:
        d = dict(case.custom(ctx))
        ms, base_ms, base = float(d.pop("ms")), float(d.pop("baseline_ms")), str(d.pop("baseline"))
        notes = str(d.pop("notes", case.notes))
        return BenchResult(case.name, ms, base_ms, base, notes, d)
    assert case.setup is not None, f"bench case {case.name} has neither setup nor custom"
    fast, baseline = case.setup(ctx)
    reps = 3 if ctx.quick else ctx.repeats
    base_reps = 1 if ctx.quick else (case.baseline_repeats or reps)
    # Interleave rounds so drift in machine load affects both sides alike.
    rounds = 3 if not ctx.quick else 1
    fast_s: list[float] = []
    base_s: list[float] = []
    for _ in range(rounds):
        fast_s.append(median_ms(fast, max(1, reps // rounds), warmup=1))
        base_s.append(median_ms(baseline, max(1, base_reps // rounds), warmup=1 if not ctx.quick else 0))
    return BenchResult(
        case.name, statistics.median(fast_s), statistics.median(base_s), case.baseline, case.notes
    )


def format_table(results: list[BenchResult]) -> str:
    rows = [("module", "ms", "baseline ms", "speed-up", "baseline")]
    for r in results:
        if r.skipped is not None:
            rows.append((r.name, "-", "-", "-", f"skipped: {r.skipped}"))
        else:
            rows.append((r.name, f"{r.ms:.3f}", f"{r.baseline_ms:.3f}", f"{r.speedup:.1f}x", r.baseline))
    widths = [max(len(row[i]) for row in rows) for i in range(4)]
    lines = []
    for i, row in enumerate(rows):
        cells = [row[0].ljust(widths[0])] + [row[j].rjust(widths[j]) for j in (1, 2, 3)] + [row[4]]
        lines.append("  ".join(cells))
        if i == 0:
            lines.append("  ".join("-" * w for w in widths) + "  " + "-" * 8)
    notes = [f"  {r.name}: {r.notes}" for r in results if r.notes and r.skipped is None]
    extras = [f"  {r.name}: {k} = {v}" for r in results for k, v in r.extra.items()]
    if notes or extras:
        lines.append("")
        lines.append("notes:")
        lines.extend(notes + extras)
    return "\n".join(lines)
