"""The epoch loop both trainers use: shuffle, step, validate, keep the best, checkpoint, resume."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from semnav.models.checkpoint import load_checkpoint, load_train_state, save_checkpoint, save_train_state
from semnav.models.navae import NaVAE
from semnav.models.pointnet import PointNet
from semnav.train.common import (
    DistInfo,
    EpochLog,
    barrier,
    epoch_permutation,
    make_optimizer,
    progress,
    reduce_mean,
)


@dataclass(frozen=True)
class LoopOptions:
    out: Path
    epochs: int
    batch_size: int
    lr: float
    weight_decay: float
    lr_decay: float
    lr_decay_every: int
    seed: int
    resume: bool = False
    best_metric: str = "val_loss"
    best_mode: str = "min"  # or "max"
    max_steps_per_epoch: int | None = None  # for smoke tests
    meta: dict[str, Any] = field(default_factory=dict)


StepFn = Callable[[np.ndarray, int], tuple[torch.Tensor, dict[str, float]]]  # (indices, epoch) -> loss, logs
ValFn = Callable[[int], dict[str, float]]


def run_epochs(
    opts: LoopOptions,
    info: DistInfo,
    trainable: nn.Module,  # the module whose parameters are optimised (possibly DDP-wrapped)
    n_train: int,
    step: StepFn,
    validate: ValFn,
    save_models: Callable[[], tuple[PointNet, NaVAE | None]],
) -> dict[str, Any]:
    """Train for opts.epochs; returns the final summary (also written into the checkpoints' meta)."""
    opt, sched = make_optimizer(
        trainable.parameters(), opts.lr, opts.weight_decay, opts.lr_decay, opts.lr_decay_every
    )
    log = EpochLog(opts.out, info.is_main)
    start_epoch, best, best_epoch, elapsed_s = 0, None, -1, 0.0
    last = opts.out / "last"
    if opts.resume and (last / "train_state.json").exists():
        scal = load_train_state(last, opt)
        ckpt = load_checkpoint(last)
        pn, nv = save_models()
        pn.load_state_dict(ckpt.pointnet.state_dict())
        if nv is not None and ckpt.navae is not None:
            nv.load_state_dict(ckpt.navae.state_dict())
        sched.load_state_dict(scal["sched"])
        start_epoch = int(scal["epoch"]) + 1
        best, best_epoch, elapsed_s = (
            scal.get("best"),
            int(scal.get("best_epoch", -1)),
            float(scal.get("elapsed_s", 0.0)),
        )
        if info.is_main:
            print(f"resumed from {last} at epoch {start_epoch} (best {opts.best_metric}={best})", flush=True)
    elif opts.resume and info.is_main:
        print(f"--resume: nothing to resume in {last}; starting fresh", flush=True)
    summary: dict[str, Any] = {}
    for epoch in range(start_epoch, opts.epochs):
        t0 = time.monotonic()
        trainable.train()
        perm = epoch_permutation(n_train, opts.seed, epoch, info)
        batches = [perm[i : i + opts.batch_size] for i in range(0, len(perm), opts.batch_size)]
        if opts.max_steps_per_epoch is not None:
            batches = batches[: opts.max_steps_per_epoch]
        sums: dict[str, float] = {}
        bar = progress(batches, len(batches), f"epoch {epoch + 1}/{opts.epochs}", info.is_main)
        for idx in bar:
            loss, logs = step(idx, epoch)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(trainable.parameters(), 10.0)
            opt.step()
            for k, v in logs.items():
                sums[k] = sums.get(k, 0.0) + v
            if hasattr(bar, "set_postfix"):
                shown = logs["total"] if "total" in logs else float(loss.detach())
                bar.set_postfix(loss=f"{shown:.3f}", refresh=False)
        train = reduce_mean({f"train_{k}": v / max(1, len(batches)) for k, v in sums.items()}, info)
        lr = sched.get_last_lr()[0]
        sched.step()
        val: dict[str, float] = {}
        if info.is_main:
            trainable.eval()
            val = validate(epoch)
        barrier(info)
        elapsed_s += time.monotonic() - t0
        record: dict[str, Any] = {
            "epoch": epoch + 1,
            "lr": lr,
            "seconds": round(time.monotonic() - t0, 2),
            **train,
            **val,
        }
        if info.is_main:
            metric = record.get(opts.best_metric)
            improved = metric is not None and (
                best is None or (metric < best if opts.best_mode == "min" else metric > best)
            )
            if improved:
                best, best_epoch = metric, epoch + 1
            record["best_epoch"] = best_epoch
            log.write(record)
            summary = {
                **opts.meta,
                "epochs_done": epoch + 1,
                "best_metric": opts.best_metric,
                "best_value": best,
                "best_epoch": best_epoch,
                "train_seconds": round(elapsed_s, 1),
                "last_epoch": record,
            }
            pn, nv = save_models()
            save_checkpoint(last, pn, nv, {**summary, "which": "last"})
            save_train_state(
                last,
                opt,
                {
                    "epoch": epoch,
                    "sched": sched.state_dict(),
                    "best": best,
                    "best_epoch": best_epoch,
                    "elapsed_s": elapsed_s,
                },
            )
            if improved:
                save_checkpoint(
                    opts.out / "best", pn, nv, {**summary, "which": "best", "best_record": record}
                )
        barrier(info)
    if info.is_main and summary:
        (opts.out / "summary.json").write_text(
            json.dumps(summary, indent=2, sort_keys=True, default=str) + "\n"
        )
    return summary
