"""What both training loops share: devices, seeds, DDP (torchrun), the optimiser and its schedule,
the run directory, and the per-epoch log.

Run directory layout (`--out DIR`):
    DIR/last/    checkpoint + optimiser state after the latest epoch (for `--resume`)
    DIR/best/    checkpoint with the best validation metric so far
    DIR/log.jsonl one JSON line per epoch (train losses, validation metrics, lr, seconds)
"""

from __future__ import annotations

import json
import os
import random
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.distributed as dist


@dataclass(frozen=True)
class DistInfo:
    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        return self.rank == 0


def resolve_device(name: str, dist_info: DistInfo | None = None) -> torch.device:
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda":
        if not torch.cuda.is_available():
            raise SystemExit("train: --device cuda but CUDA is not available")
        return torch.device("cuda", dist_info.local_rank if dist_info else 0)
    return torch.device("cpu")


def init_distributed(device_name: str) -> DistInfo:
    """Join the process group when launched by torchrun (WORLD_SIZE > 1): gloo on CPU, nccl on CUDA."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return DistInfo()
    info = DistInfo(int(os.environ["RANK"]), world, int(os.environ.get("LOCAL_RANK", "0")))
    use_cuda = device_name == "cuda" or (device_name == "auto" and torch.cuda.is_available())
    if use_cuda:
        torch.cuda.set_device(info.local_rank)
    if not dist.is_initialized():
        dist.init_process_group(backend="nccl" if use_cuda else "gloo")
    return info


def shutdown_distributed(info: DistInfo) -> None:
    if info.enabled and dist.is_initialized():
        dist.destroy_process_group()


def barrier(info: DistInfo) -> None:
    if info.enabled:
        dist.barrier()


def seed_everything(seed: int) -> None:
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)


def make_optimizer(
    params: Any, lr: float, weight_decay: float, decay: float, every_epochs: int
) -> tuple[torch.optim.Optimizer, torch.optim.lr_scheduler.StepLR]:
    """AdamW, lr 1e-3, with an exponential decay applied every N epochs (Sec. IV-A)."""
    opt = torch.optim.AdamW(params, lr=lr, weight_decay=weight_decay)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=every_epochs, gamma=decay)
    return opt, sched


def epoch_permutation(n: int, seed: int, epoch: int, info: DistInfo) -> np.ndarray:
    """This rank's shuffled sample order for one epoch (same on every rank, then sharded)."""
    perm = np.random.default_rng((seed, epoch)).permutation(n)
    if info.enabled:
        per = int(np.ceil(n / info.world_size))
        perm = np.resize(perm, per * info.world_size)  # pad by wrapping, like DistributedSampler
        perm = perm[info.rank :: info.world_size]
    return perm


def reduce_mean(values: dict[str, float], info: DistInfo) -> dict[str, float]:
    """Average scalar metrics over ranks."""
    if not info.enabled or not values:
        return values
    keys = sorted(values)
    t = torch.tensor([values[k] for k in keys], dtype=torch.float64)
    dist.all_reduce(t)
    return {k: float(v) / info.world_size for k, v in zip(keys, t.tolist(), strict=True)}


def progress(iterable: Any, total: int, desc: str, enabled: bool) -> Any:
    """tqdm on a terminal; sparse updates when logging to a file."""
    from tqdm import tqdm

    tty = sys.stderr.isatty()
    return tqdm(
        iterable,
        total=total,
        desc=desc,
        disable=not enabled,
        mininterval=0.5 if tty else 30.0,
        dynamic_ncols=True,
        leave=tty,
    )


class EpochLog:
    """Appends one JSON line per epoch to DIR/log.jsonl and echoes a short line to stdout."""

    def __init__(self, run_dir: Path, enabled: bool) -> None:
        self.path = run_dir / "log.jsonl"
        self.enabled = enabled
        self.t0 = time.monotonic()

    def write(self, record: dict[str, Any]) -> None:
        if not self.enabled:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("a") as f:
            f.write(json.dumps(record, sort_keys=True) + "\n")
        short = " ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in record.items())
        print(short, flush=True)


def read_log(run_dir: Path) -> list[dict[str, Any]]:
    p = run_dir / "log.jsonl"
    if not p.exists():
        return []
    return [json.loads(line) for line in p.read_text().splitlines() if line.strip()]


def git_commit() -> str | None:
    try:
        import subprocess

        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, check=False
        )
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None
