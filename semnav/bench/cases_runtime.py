"""The `planner_loop` bench case: the 50 Hz loop's period under perception load (RELIABILITY #4).

The whole runtime (observation, segmentation with the CLIPSeg fast path, NaVAE generator,
re-evaluation, DWA + safety gate, status) runs under the real asyncio scheduler on the wall clock,
fed by a light on-loop task that replays pre-rendered simulator frames (LiDAR 10 Hz, camera 10 Hz)
and integrates the commanded velocity into 50 Hz odometry. Rendering is done before timing, so
the load is the runtime's own.

Baseline: the same runtime with the heavy steps (CLIPSeg, NaVAE) run on the event loop thread
instead of in worker threads: what the loop would suffer without the executor.

Weights: real CLIPSeg weights and the shipped NaVAE checkpoint when found; otherwise the real
architectures with seeded random weights (timing does not depend on weight values) - the notes
say which.
"""

from __future__ import annotations

import asyncio
import math
from typing import Any

import numpy as np

from semnav.bench import BenchCase, BenchContext

BASELINE = "heavy steps (CLIPSeg, NaVAE) on the event loop thread"


def _segmenter(ctx: BenchContext) -> tuple[Any, str]:
    from semnav.bench.cases_clipseg import _load
    from semnav.perception.clipseg import ClipSegEngine, ClipSegSegmenter

    cc = ctx.cfg.segmentation.clipseg
    model, tok, pre, note = _load(ctx, "rd64-refined")
    engine = ClipSegEngine(
        model,
        tok,
        device=ctx.device,
        precision=cc.precision,
        preprocessor=pre,
        channels_last=cc.channels_last,
        threads=max(1, ctx.threads - 1),  # leave the event loop a core
    )
    seg = ClipSegSegmenter(
        engine,
        ctx.cfg.segmentation.classes,
        ctx.cfg.segmentation.prompt_template,
        cc.output_size_px,
        label=note.split(":")[0],
    )
    return seg, note.split(":")[0]


def _frames(cfg: Any, n: int = 8) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """n LiDAR scans (base frame) and camera images along a straight drive in a generated world."""
    from semnav.sim.simulator import Simulator
    from semnav.sim.worldgen import generate_world

    sim = Simulator(cfg, generate_world(cfg.sim, "campus", 3, size_m=80.0))
    sim.reset(0)
    clouds, images = [], []
    for _ in range(n):
        clouds.append(sim.lidar_scan().points)
        images.append(sim.render_camera().rgb)
        for _ in range(5):
            sim.step((1.0, 0.05), 0.02)
    return clouds, images


def _feeder(rt: Any, clouds: list[np.ndarray], images: list[np.ndarray], rate_hz: float) -> Any:
    from runtime.task import Task
    from semnav.messages import CameraImage, GoalPose, Odometry, PointCloud

    class Feeder(Task):
        name = "feeder"

        def __init__(self) -> None:
            super().__init__(rate_hz=rate_hz)
            self.x = self.y = self.yaw = 0.0
            self.k = 0
            self._last: float | None = None

        def step(self, now: float) -> None:
            cmd = rt.board["command"].value
            v, w = (cmd.v_mps, cmd.w_radps) if cmd is not None else (0.0, 0.0)
            dt = 0.0 if self._last is None else now - self._last
            self._last = now
            self.yaw += w * dt
            self.x += v * dt * math.cos(self.yaw)
            self.y += v * dt * math.sin(self.yaw)
            if self.k == 0:
                rt.deliver("goal", GoalPose(1e3, 0.0))  # far away: the robot never arrives
            rt.deliver("odom", Odometry(self.x, self.y, self.yaw, v, w, now))
            if self.k % 5 == 0:  # 10 Hz sensors
                i = (self.k // 5) % len(clouds)
                rt.deliver("lidar", PointCloud(clouds[i], now, "base"))
                rt.deliver("camera", CameraImage(images[i], now))
            self.k += 1

    return Feeder()


def _run_loop(ctx: BenchContext, seg: Any, gen: Any, frames: Any, duration_s: float, on_loop: bool) -> dict:
    from runtime.assembly import Runtime
    from runtime.candidates import NavaeSource
    from runtime.clock import WallClock
    from runtime.realtime import RealtimeScheduler

    cfg = ctx.cfg
    clock = WallClock()
    rt = Runtime(cfg, clock, seg, NavaeSource(cfg, generator=gen))
    feeder = _feeder(rt, *frames, cfg.rates.tasks.planner_hz)
    tasks = [feeder, *rt.tasks]
    if on_loop:
        for t in tasks:
            t.heavy = False  # step() = snapshot -> compute -> publish, on the loop thread
    sched = RealtimeScheduler(tasks, clock=clock, handle_signals=False)
    asyncio.run(sched.run(duration_s=duration_s))
    stats = sched.keepers["planner"].period_stats_ms()
    st = sched.status()
    return {
        **{k: round(v, 3) for k, v in stats.items()},
        "segmentation_frames": st["segmentation"]["frames"],
        "generator_steps": st["generator"]["steps"],
        "planner_overruns": st["planner"]["overruns"],
    }


def measure(ctx: BenchContext) -> dict[str, Any]:
    import torch

    from semnav.bench.cases_models import _generator
    from semnav.jit import warm_up

    cfg = ctx.cfg
    seg, seg_note = _segmenter(ctx)
    gen, gen_note = _generator(ctx)
    frames = _frames(cfg)
    warm_up()  # as `semnav run` does (RuntimeApp.build): no kernel compiles inside the timed loop
    seg.segment(frames[1][0])  # warm-up (allocations, one-off kernels)
    torch.set_num_threads(max(1, ctx.threads - 1))  # leave the loop a core on a 2-core machine
    duration = 8.0 if ctx.quick else 30.0
    fast = _run_loop(ctx, seg, gen, frames, duration, on_loop=False)
    base = _run_loop(ctx, seg, gen, frames, duration / 2, on_loop=True)
    nominal = 1e3 / cfg.rates.tasks.planner_hz
    return {
        "ms": fast["period_p99_ms"],
        "baseline_ms": base["period_p99_ms"],
        "baseline": BASELINE,
        "notes": (
            f"p99 period of the {cfg.rates.tasks.planner_hz:g} Hz planner over {duration:g} s with "
            f"segmentation (CLIPSeg fast path, {seg_note}) and NaVAE ({gen_note}) at their rates; "
            f"torch threads {torch.get_num_threads()}"
        ),
        "planner_loop": {
            k: fast[k] for k in ("period_p50_ms", "period_p99_ms", "period_max_ms", "mean_period_ms")
        },
        "mean_period_error_pct": round(100 * abs(fast["mean_period_ms"] - nominal) / nominal, 2),
        "segmenter": seg.backend_name,
        "generator_weights": gen_note,
        "segmentation_frames": fast["segmentation_frames"],
        "generator_steps": fast["generator_steps"],
        "baseline_planner_loop": {
            k: base[k] for k in ("period_p50_ms", "period_p99_ms", "period_max_ms", "mean_period_ms")
        },
    }


CASES = [BenchCase(name="planner_loop", baseline=BASELINE, custom=measure)]
