"""Bench: the caller's cost of recording a LiDAR-sized message, queued vs written synchronously.

`Recorder.write` only queues; a writer thread compresses and writes. The baseline is what the event
loop would pay if it wrote synchronously: mcap's writer with the same chunk size and zstd, the chunk
finished (compressed and written) on the caller's thread whenever it is full.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from mcap.writer import CompressionType, Writer

from semnav.bench import BenchCase, BenchContext
from semnav.recording import Recorder

N_MESSAGES = 200
CLOUD_BYTES = 6144 * 16  # 6,144 points x (x, y, z, intensity) float32, ~96 KiB


def _payloads() -> list[bytes]:
    rng = np.random.default_rng(0)
    # A CDR-like payload: float32 points, compressible about as well as a real cloud.
    return [rng.standard_normal(CLOUD_BYTES // 4).astype(np.float32).tobytes() for _ in range(8)]


def _stats(ms: list[float]) -> dict[str, float]:
    return {"p50": statistics.median(ms), "p99": float(np.percentile(ms, 99)), "max": max(ms)}


def _recorder_ms(ctx: BenchContext, directory: Path, payloads: list[bytes]) -> list[float]:
    cfg = ctx.cfg.recording
    out = []
    with Recorder(directory, chunk_size_bytes=cfg.chunk_size_bytes, chunk_max_s=cfg.chunk_max_s) as rec:
        for i in range(N_MESSAGES):
            t0 = time.perf_counter()
            rec.write("/ouster/points", "sensor_msgs/msg/PointCloud2", payloads[i % len(payloads)], i)
            out.append((time.perf_counter() - t0) * 1e3)
    return out


def _synchronous_ms(ctx: BenchContext, directory: Path, payloads: list[bytes]) -> list[float]:
    out = []
    with open(directory / "sync.mcap", "wb") as f:
        w = Writer(f, chunk_size=ctx.cfg.recording.chunk_size_bytes, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library="bench")
        sid = w.register_schema("sensor_msgs/msg/PointCloud2", "ros2msg", b"")
        cid = w.register_channel("/ouster/points", "cdr", sid)
        for i in range(N_MESSAGES):
            t0 = time.perf_counter()
            w.add_message(cid, i, payloads[i % len(payloads)], i)
            out.append((time.perf_counter() - t0) * 1e3)
        w.finish()
    return out


def _write_cost(ctx: BenchContext) -> dict[str, Any]:
    payloads = _payloads()
    with tempfile.TemporaryDirectory() as tmp:
        fast = _recorder_ms(ctx, Path(tmp) / "rec", payloads)
        slow = _synchronous_ms(ctx, Path(tmp), payloads)
    f, s = _stats(fast), _stats(slow)
    return {
        "ms": f["p50"],
        "baseline_ms": s["p50"],
        "baseline": "mcap Writer.add_message on the caller's thread (zstd chunks of chunk_size_bytes)",
        "p99_ms": f["p99"],
        "max_ms": f["max"],
        "baseline_p99_ms": s["p99"],
        "baseline_max_ms": s["max"],
        "messages": N_MESSAGES,
        "message_bytes": CLOUD_BYTES,
    }


CASES = [
    BenchCase(
        name="recording_write",
        baseline="synchronous mcap writer on the caller's thread",
        custom=_write_cost,
        notes="per-call time on the caller (the event loop); p99/max show the chunk-finish spikes",
    )
]
