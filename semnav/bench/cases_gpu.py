"""Bench case `gpu_pipeline`: one camera frame through CLIPSeg, then one NaVAE step, on a CUDA GPU.

fast      ClipSegSegmenter.segment on the GPU in half precision (bf16 where the card has it, else
          fp16: `select_dtype`; `segmentation.clipseg.precision` fp16 / bf16 picks one), then
          NavaeGenerator: PointNet + I_seg on the 3 clouds and K = 200 candidates in one batch with
          both filters. Both return host arrays, so each call ends with the GPU's work done.
baseline  the same frame and step on the same GPU with transformers' documented CLIPSeg call in
          fp32 (CLIPSegProcessor, the image repeated per prompt), then the same NaVAE step.

The target (issue 23) is CLIPSeg + NaVAE under 25 ms on one modern GPU. No CUDA graphs or
torch.compile are used: nothing here was measured on a GPU yet. Without a CUDA device (a CPU build
of torch, or no card) the case is skipped and says so. CLIPSeg's weights are the real ones when
found locally, otherwise random weights of the rd64-refined architecture (same cost; `notes`).
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Any

import numpy as np

from semnav.bench import BenchCase, BenchContext, BenchSkipped, median_ms

TARGET_MS = 25.0


def _cuda_or_skip() -> str:
    import torch

    if not torch.cuda.is_available():
        build = "a CPU build of torch" if torch.version.cuda is None else f"CUDA {torch.version.cuda} build"
        raise BenchSkipped(
            f"no CUDA device (torch {torch.__version__}, {build}: torch.cuda.is_available() is False)"
        )
    return torch.cuda.get_device_name(0)


def measure(ctx: BenchContext) -> dict[str, Any]:
    gpu = _cuda_or_skip()
    import cv2
    import torch
    from transformers import CLIPSegProcessor
    from transformers.models.vit.image_processing_pil_vit import ViTImageProcessorPil

    from semnav.bench.cases_clipseg import BENCH_CLASSES, _load, synthetic_frame
    from semnav.bench.cases_models import _generator, _inputs
    from semnav.perception.clipseg import ClipSegEngine, ClipSegSegmenter
    from semnav.selection.costmap import cost_image

    cc = ctx.cfg.segmentation.clipseg
    gctx = dataclasses.replace(ctx, device="cuda")
    ref, tok, pre, weights_note = _load(gctx, "rd64-refined")
    precision = cc.precision if cc.precision in ("fp16", "bf16") else "auto"
    engine = ClipSegEngine(copy.deepcopy(ref), tok, device="cuda", precision=precision, preprocessor=pre)
    seg = ClipSegSegmenter(engine, BENCH_CLASSES, ctx.cfg.segmentation.prompt_template, cc.output_size_px)
    ref = ref.eval().to("cuda")
    gen, gen_note = _generator(gctx)
    clouds, states, goal = _inputs(gctx, np.random.default_rng(0))
    frame = synthetic_frame()
    prompts = [ctx.cfg.segmentation.prompt_template.format(n) for n, _ in BENCH_CLASSES]
    costs = np.array([c for _, c in BENCH_CLASSES], np.float32)
    processor = CLIPSegProcessor(
        image_processor=ViTImageProcessorPil(
            size={"height": pre.size_hw[0], "width": pre.size_hw[1]},
            image_mean=list(pre.mean),
            image_std=list(pre.std),
            resample=2,
        ),
        tokenizer=tok,
    )

    def clipseg() -> Any:
        return seg.segment(frame).cost_image

    def navae() -> Any:
        return gen.generate(gen.process_observation(clouds), states, goal, seed=0)

    def standard_clipseg() -> Any:
        inputs = processor(text=prompts, images=[frame] * len(prompts), padding=True, return_tensors="pt")
        with torch.inference_mode():
            logits = ref(**{k: v.to("cuda") for k, v in inputs.items()}).logits
        probs = torch.sigmoid(logits.float()).reshape(len(prompts), *logits.shape[-2:]).cpu().numpy()
        return cv2.resize(cost_image(probs, costs), frame.shape[1::-1], interpolation=cv2.INTER_NEAREST)

    reps = 5 if ctx.quick else max(ctx.repeats, 20)
    ms = median_ms(lambda: (clipseg(), navae()), reps, warmup=3)
    base_ms = median_ms(lambda: (standard_clipseg(), navae()), reps, warmup=3)
    clip_ms, navae_ms = median_ms(clipseg, reps, warmup=3), median_ms(navae, reps, warmup=3)
    return {
        "ms": ms,
        "baseline_ms": base_ms,
        "baseline": "transformers' CLIPSeg call in fp32 (image repeated per prompt) + the same NaVAE step, same GPU",
        "notes": f"{weights_note}; NaVAE: {gen_note}; no CUDA graphs or torch.compile",
        "gpu": gpu,
        "clipseg_path": engine.path_name,
        "clipseg_ms": round(clip_ms, 2),
        "navae_ms": round(navae_ms, 2),
        "target": f"CLIPSeg + NaVAE <= {TARGET_MS:.0f} ms: {'met' if ms <= TARGET_MS else 'not met'}",
    }


CASES = [
    BenchCase(
        name="gpu_pipeline",
        baseline="transformers' CLIPSeg call in fp32 + the same NaVAE step, same GPU",
        custom=measure,
        notes="CLIPSeg (half precision, one vision pass) + NaVAE K = 200 on one CUDA GPU",
    )
]
