"""Replay a recording through the runtime tasks under the simulated clock.

The recorded inputs are decoded with `drivers.ros_codec` (exactly as the Zenoh sensor driver
decodes them) and handed to `Runtime.deliver` in log-time order. Time is the recording's: replay
time 0 is the first message's log time, and before each message the discrete-event scheduler runs
the tasks up to that message's time. At equal times a recorded input is delivered before any task
event of that instant, which is the order of the in-process simulator task (registered first).
Nothing reads the wall clock, so the same recording and the same config give identical outputs
(with `latency.mode` "configured" or "zero"; "measured" models latency by the wall time of each
compute and is therefore not reproducible, which `replay` warns about).

Outputs are collected as they happen: every command the control task sends (through the
`CommandSink`), and every new plan, candidate set, cost image and status structure, read from their
slots after each scheduler step (steps end at every recorded message, at least every `poll_s`).
"""

from __future__ import annotations

import hashlib
import json
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import semnav
from drivers.base import CommandSink
from runtime.assembly import Runtime
from runtime.candidates import CandidateSource, make_source
from runtime.clock import SimClock
from runtime.simulated import SimScheduler
from semnav.config.schema import RootConfig
from semnav.log import get_logger
from semnav.messages import MessageError, VelocityCommand
from semnav.perception.factory import build_segmenter
from semnav.perception.segmenter import Segmenter
from semnav.recording import read_messages, recording_files
from semnav.replay.outputs import ReplayOutputs
from semnav.replay.recorded_config import config_sets
from semnav.replay.topics import input_topics, output_topics


class ReplayClock(SimClock):
    """A SimClock that lets the scheduler step back by a rounding error.

    `SimScheduler.run(d)` moves the clock to `now + d` even when an event lies within its 1e-9 s
    end tolerance before that, and the next `run` then asks to go back by about 1e-17 s, which
    SimClock refuses. Replay ends its runs at recorded message times, which land on the same
    grids as the task deadlines, so it meets this; steps back under `slack_s` keep the later time.
    """

    slack_s = 1e-6

    def advance_to(self, t: float) -> None:
        if self.now() - self.slack_s <= t < self.now():
            return
        super().advance_to(t)


class _Commands(CommandSink):
    """Keeps every command with the replay time it was sent at."""

    def __init__(self, clock: SimClock, out: ReplayOutputs, t0: float):
        self.clock, self.out, self.t0 = clock, out, t0

    def send(self, cmd: VelocityCommand) -> None:
        self.out.cmd_t.append(self.clock.now() - self.t0)
        self.out.cmd_vw.append((float(cmd.v_mps), float(cmd.w_radps)))
        self.out.cmd_reason.append(cmd.reason)

    def close(self) -> None:
        pass


@dataclass
class ReplayStats:
    messages: int = 0
    delivered: Counter[str] = field(default_factory=Counter)
    undecodable: Counter[str] = field(default_factory=Counter)  # "input/reason"
    outputs_in_recording: Counter[str] = field(default_factory=Counter)
    other_topics: Counter[str] = field(default_factory=Counter)
    duration_s: float = 0.0

    def as_dict(self) -> dict[str, Any]:
        return {
            "messages": self.messages,
            "delivered": dict(sorted(self.delivered.items())),
            "undecodable": dict(sorted(self.undecodable.items())),
            "outputs_in_recording": dict(sorted(self.outputs_in_recording.items())),
            "other_topics": dict(sorted(self.other_topics.items())),
            "duration_s": round(self.duration_s, 6),
        }


def file_sha256(paths: Iterable[Path]) -> str:
    h = hashlib.sha256()
    for p in paths:
        with open(p, "rb") as f:
            for block in iter(lambda: f.read(1 << 20), b""):
                h.update(block)
    return h.hexdigest()


def replay(
    paths: str | Path | Iterable[str | Path],
    cfg: RootConfig,
    *,
    segmenter: Segmenter | None = None,
    source: CandidateSource | None = None,
    seed: int = 0,
    tail_s: float = 0.0,
    poll_s: float = 0.1,
) -> tuple[ReplayOutputs, ReplayStats]:
    """Feed the recording(s) at `paths` through the runtime tasks; return what they produced.

    `tail_s` runs the tasks on for that long after the last message (inputs then go stale, so the
    gate stops the robot). The segmenter and candidate source default to the configured ones.
    """
    log = get_logger("replay")
    files = recording_files(paths if isinstance(paths, Iterable) and not isinstance(paths, str) else [paths])
    if not files:
        raise FileNotFoundError(f"no .mcap files in {paths}")
    if not poll_s > 0:
        raise ValueError(f"poll_s must be > 0 (got {poll_s})")
    if cfg.latency.mode == "measured":
        log.warning(
            "latency.mode is 'measured': outputs depend on this machine's speed and are not reproducible"
        )
    by_topic = input_topics(cfg)
    outputs_by_topic = {t: name for name, t in output_topics(cfg).items()}

    out = ReplayOutputs()
    out.cost_levels = np.unique([c.cost for c in cfg.segmentation.classes]).astype(np.float64)
    stats = ReplayStats()

    messages = iter(read_messages(files))
    first = next(messages, None)
    if first is None:
        raise ValueError(f"{', '.join(map(str, files))}: the recording holds no messages")
    t0_ns = first.log_time_ns
    clock = ReplayClock(start_s=0.0, epoch0_s=t0_ns / 1e9)
    seg = segmenter or build_segmenter(cfg.segmentation, cfg.sim)
    src = source or make_source(cfg)
    sink = _Commands(clock, out, 0.0)
    rt = Runtime(cfg, clock, seg, src, command_sink=sink, seed=seed)
    sched = SimScheduler(rt.tasks, clock=clock, latency_mode=cfg.latency.mode)
    rt.scheduler_status = sched.status
    seen = {"plan": 0, "candidates": 0, "cost_image": 0, "status": 0}

    def collect() -> None:
        b = rt.board
        s = b["plan"].latest()
        if s is not None and s.seq != seen["plan"] and s.value is not None:
            seen["plan"] = s.seq
            out.plan_t.append(s.stamp)
            out.plan_cost.append(float(s.value.cost))
            out.plan_n_traversed.append(int(s.value.n_traversed))
            out.plan_waypoints.append(np.asarray(s.value.waypoints_odom, np.float64).copy())
        s = b["candidates"].latest()
        if s is not None and s.seq != seen["candidates"]:
            seen["candidates"] = s.seq
            c = s.value
            out.cand_t.append(s.stamp)
            out.cand_best.append(-1 if c.best is None else int(c.best))
            out.cand_feasible.append(np.asarray(c.feasible, bool).copy())
            out.cand_cost.append(np.asarray(c.cost, np.float64).copy())
            out.cand_trajs_odom.append(np.asarray(c.trajs_odom, np.float32).copy())
        s = b["cost_image"].latest()
        if s is not None and s.seq != seen["cost_image"]:
            seen["cost_image"] = s.seq
            out.add_cost_image(s.stamp, s.value.cost)
        s = b["status"].latest()
        if s is not None and s.seq != seen["status"]:
            seen["status"] = s.seq
            out.status_t.append(s.stamp)
            out.status_json.append(json.dumps(s.value, sort_keys=True, default=str))

    def run_to(t: float) -> None:
        while clock.now() < t - 1e-9:
            sched.run(min(poll_s, t - clock.now()))
            collect()

    def feed(msg: Any) -> None:
        stats.messages += 1
        t = (msg.log_time_ns - t0_ns) / 1e9
        row = by_topic.get(msg.topic)
        if row is None:
            (stats.outputs_in_recording if msg.topic in outputs_by_topic else stats.other_topics)[
                msg.topic
            ] += 1
            return
        run_to(t)
        sched.run(0.0)  # starts the tasks at t = 0; processes nothing
        try:
            value = row.decode(msg.cdr_bytes, schema=msg.ros_type or None)
        except MessageError as err:
            stats.undecodable[f"{row.name}/{err.reason}"] += 1
            rt.counters.rejected(row.name, err)
            return
        rt.deliver(row.name, value)
        stats.delivered[row.name] += 1

    feed(first)
    for msg in messages:
        feed(msg)
    stats.duration_s = clock.now()
    run_to(clock.now() + max(0.0, tail_s))
    collect()
    sched.shutdown()
    out.meta = {
        "inputs": [str(p) for p in files],
        "input_sha256": file_sha256(files),
        "config_sets": config_sets(cfg),
        "seed": seed,
        "tail_s": tail_s,
        "semnav_version": getattr(semnav, "__version__", ""),
        "segmenter": rt.segmentation.backend,
        "generator": src.name,
        "stats": stats.as_dict(),
        "counts": out.counts(),
        "final_status": rt.collect_status(clock.now())["counts"],
    }
    return out, stats
