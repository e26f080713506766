"""Bench case `clipseg`: one 640 x 480 camera frame to the cost image, 9 prompts at 352 x 352.

fast      ClipSegSegmenter.segment: preprocessing, ONE vision pass (up to the deepest extract
          layer), ONE decoder pass batched over the 9 cached prompt embeddings, sigmoid, the cost
          image I_c (Eq. vlm_costmap) and its resize to the camera image, on the path the runtime
          would choose at start-up (segmentation.clipseg.backend / precision; `clipseg_paths`).
          Every path the config allows is timed the same way, round-robin, and reported.
baseline  transformers' documented call: CLIPSegProcessor(text=prompts, images=[image] * 9) and
          CLIPSegForImageSegmentation in fp32 (the vision encoder runs once per prompt, and the
          text encoder every frame), then the same sigmoid / cost image.

The architecture is CIDAS/clipseg-rd64-refined (ViT-B/16, extract layers [3, 6, 9], reduce_dim 64,
complex transposed convolution). Its weights are used when found locally; otherwise random weights
of the same architecture (same cost), and the notes say so. Extra fields: the CPU (torch capability,
ISA flags, cores), each path's ms per frame and ratio to the standard call, its largest logit
difference and argmax agreement against the fp32 standard call (random weights give tiny argmax
margins, so the logit difference is the meaningful guard there), the skipped paths with the reason,
peak memory, and a per-stage split of the chosen path.
"""

from __future__ import annotations

import copy
import resource
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from semnav.bench import BenchCase, BenchContext

#: The paper's 8 classes plus "sand" (the paper's added-class experiment): 9 prompts.
BENCH_CLASSES = (
    ("pavement", 0.0),
    ("grass", 2.0),
    ("tree", 3.0),
    ("wall", 3.0),
    ("stairs", 3.0),
    ("person", 3.0),
    ("hole", 3.0),
    ("sky", 4.0),
    ("sand", 1.0),
)
BASELINE = "transformers CLIPSegProcessor + CLIPSegForImageSegmentation, image repeated per prompt, fp32"


def _rss_kb() -> tuple[int, int]:
    """(current RSS, peak RSS since the last reset) [kB], from /proc/self/status."""
    cur = peak = 0
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                cur = int(line.split()[1])
            elif line.startswith("VmHWM:"):
                peak = int(line.split()[1])
    except OSError:
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return cur, peak


def _reset_peak() -> bool:
    """Reset the kernel's peak-RSS mark (Linux: write 5 to /proc/self/clear_refs)."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def peak_rss_delta_mb(fn: Callable[[], Any]) -> float:
    """Peak resident memory that one call of `fn` adds above the RSS before it [MB].

    torch allocates outside Python's allocator, so tracemalloc cannot see it; this reads the
    kernel's high-water mark. Where it cannot be reset, the value is an upper bound (peak so far).
    """
    _reset_peak()
    before, _ = _rss_kb()
    fn()
    _, peak = _rss_kb()
    return max(0.0, (peak - before) / 1024.0)


def synthetic_frame(h: int = 480, w: int = 640, seed: int = 0) -> np.ndarray:
    """(H, W, 3) uint8 test image: sky gradient, textured ground, a few boxes."""
    import cv2

    rng = np.random.default_rng(seed)
    img = np.zeros((h, w, 3), np.uint8)
    horizon = h // 2 - h // 12
    img[:horizon] = np.linspace([150, 185, 225], [200, 215, 235], horizon)[:, None, :].astype(np.uint8)
    ground = rng.normal(0, 12, (h - horizon, w, 3)) + np.array([84, 138, 56])
    img[horizon:] = np.clip(ground, 0, 255).astype(np.uint8)
    path = np.array([[w // 2 - 30, horizon], [w // 2 + 30, horizon], [w - 40, h], [40, h]], np.int32)
    cv2.fillPoly(img, [path], (176, 112, 92))
    for _ in range(3):
        x, y = int(rng.integers(0, w - 60)), int(rng.integers(horizon - 60, horizon + 40))
        cv2.rectangle(img, (x, y), (x + 40, y + 90), tuple(int(c) for c in rng.integers(40, 220, 3)), -1)
    return img


def _load(ctx: BenchContext, geometry: str) -> tuple[Any, Any, Any, str]:
    """(fp32 model, tokenizer, preprocessor, description): real weights when found, else random."""
    from semnav.perception.clipseg import Preprocessor, WeightsNotFoundError, resolve_model_dir
    from semnav.perception.random_clipseg import build_random_clipseg, tiny_config

    cc = ctx.cfg.segmentation.clipseg
    if geometry == "tiny":
        model, tok = build_random_clipseg(tiny_config(), seed=0)
        return model, tok, Preprocessor((64, 64)), "random weights, tiny test geometry"
    try:
        d = resolve_model_dir(cc.model, cc.cache_dir)
    except WeightsNotFoundError:
        model, tok = build_random_clipseg(seed=0)
        note = (
            f"random weights: {cc.model} not found locally (`semnav models fetch`), so the "
            "rd64-refined architecture (ViT-B/16) runs with seeded random weights: same compute "
            "cost; the agreement figures are those of the random model, not of the real one"
        )
        return model, tok, Preprocessor((cc.input_size_px, cc.input_size_px)), note
    from transformers import AutoTokenizer, CLIPSegForImageSegmentation

    model = CLIPSegForImageSegmentation.from_pretrained(str(d), local_files_only=True).eval()
    tok = AutoTokenizer.from_pretrained(str(d), local_files_only=True)
    return model, tok, Preprocessor.from_model_dir(d, cc.input_size_px), f"real weights ({d})"


def measure(ctx: BenchContext, geometry: str = "rd64-refined") -> dict[str, Any]:
    """The `clipseg` bench case; `geometry="tiny"` is for the smoke test only."""
    import cv2
    import torch
    from transformers import CLIPSegProcessor
    from transformers.models.vit.image_processing_pil_vit import ViTImageProcessorPil

    from semnav.perception.clipseg import ClipSegEngine, ClipSegSegmenter, fast_vs_standard
    from semnav.perception.clipseg_cache import PathCache
    from semnav.perception.clipseg_paths import candidate_paths, fastest, select_path
    from semnav.selection.costmap import cost_image

    cc = ctx.cfg.segmentation.clipseg
    template = ctx.cfg.segmentation.prompt_template
    torch.set_num_threads(ctx.threads)
    ref, tok, pre, weights_note = _load(ctx, geometry)
    ref.eval()
    label = weights_note.split(":")[0]
    prompts = [template.format(n) for n, _ in BENCH_CLASSES]
    base = ClipSegEngine(
        copy.deepcopy(ref),
        tok,
        device=ctx.device,
        precision="fp32",
        preprocessor=pre,
        channels_last=cc.channels_last,
        threads=ctx.threads,
    )
    ref.to(base.device)
    # Every path the config allows (beyond the start-up shortlist), each kept so that each is timed
    # on the whole frame below; the runtime's own choice is made among its candidates after that.
    # The ONNX export is read from / written to the runtime's path cache (the choice is not: here
    # every path is measured).
    cache = PathCache(cc.path_cache_dir) if cc.path_cache else None
    t0 = time.perf_counter()
    sel = select_path(
        base,
        candidate_paths(cc.backend, cc.precision, base.device.type, shortlist=False),
        prompts,
        calls=cc.select_calls,
        max_rel_logit_diff=cc.max_rel_logit_diff,
        keep_all=True,
        cache=cache,
    )
    select_s = time.perf_counter() - t0
    runtime_choice = _runtime_choice(ctx, cache, base, ref, sel.cpu)
    segs = {
        n: ClipSegSegmenter(e, BENCH_CLASSES, template, cc.output_size_px, label)
        for n, e in sel.engines.items()
    }
    frame = synthetic_frame()
    costs = np.array([c for _, c in BENCH_CLASSES], np.float32)

    size = pre.size_hw
    processor = CLIPSegProcessor(
        image_processor=ViTImageProcessorPil(
            size={"height": size[0], "width": size[1]},
            image_mean=list(pre.mean),
            image_std=list(pre.std),
            resample=2,
        ),
        tokenizer=tok,
    )

    def baseline() -> Any:
        inputs = processor(text=prompts, images=[frame] * len(prompts), padding=True, return_tensors="pt")
        with torch.inference_mode():
            logits = ref(**{k: v.to(base.device) for k, v in inputs.items()}).logits
        probs = torch.sigmoid(logits.float()).reshape(len(prompts), *logits.shape[-2:]).cpu().numpy()
        return cv2.resize(cost_image(probs, costs), frame.shape[1::-1], interpolation=cv2.INTER_NEAREST)

    reps = 3 if ctx.quick else ctx.repeats
    base_reps = 1 if ctx.quick else 3
    for s in segs.values():
        s.segment(frame)  # warm-up (first-call allocations, oneDNN primitive creation)
    # Every path on the whole frame, round-robin so that machine load hits all alike.
    path_ms: dict[str, list[float]] = {n: [] for n in segs}
    stages: dict[str, list[dict[str, float]]] = {n: [] for n in segs}
    for _ in range(reps):
        for n, s in segs.items():
            t0 = time.perf_counter()
            r = s.segment(frame)
            path_ms[n].append((time.perf_counter() - t0) * 1e3)
            stages[n].append(r.timings_ms)
    # The runtime's choice: the fastest on the whole frame among its start-up candidates, within
    # the tolerance (here timed on `reps` frames rather than `select_calls` model calls).
    runtime_names = set(candidate_paths(cc.backend, cc.precision, base.device.type))
    eligible = [t for t in sel.trials if t.reason is None and t.name in runtime_names]
    for t in eligible:
        t.ms = path_ms[t.name]
    chosen_name = fastest(eligible).name
    seg, stage = segs[chosen_name], stages[chosen_name]
    peak_fast = peak_rss_delta_mb(lambda: seg.segment(frame))
    if not ctx.quick:
        baseline()  # warm-up
    peak_base = peak_rss_delta_mb(baseline)
    base_ms = []
    for _ in range(base_reps):
        t0 = time.perf_counter()
        baseline()
        base_ms.append((time.perf_counter() - t0) * 1e3)
    baseline_ms = statistics.median(base_ms)

    # Accuracy guard: every path against the fp32 standard call, on the same preprocessed pixels.
    images = [frame] if ctx.quick else [frame, synthetic_frame(seed=1), synthetic_frame(seed=2)]
    refs: dict[int, Any] = {}  # the standard call's logits per image, computed once for all paths
    agree = {n: fast_vs_standard(e, ref, images, prompts, refs) for n, e in sel.engines.items()}
    paths: dict[str, str] = {}
    for n, ms in path_ms.items():
        med, a = statistics.median(ms), agree[n]
        paths[f"path {n}"] = (
            f"{med:.0f} ms/frame, {baseline_ms / med:.1f}x the standard call, max |dlogit| "
            f"{a.max_abs_logit_diff:.2e}, argmax {a.mean:.4f}" + (" (chosen)" if n == chosen_name else "")
        )
    for t in sel.trials:
        if t.name not in sel.engines:
            paths[f"path {t.name}"] = f"skipped: {t.reason}"
        elif t.reason:
            paths[f"path {t.name}"] += f"; not eligible: {t.reason}"
        elif t.name not in runtime_names:
            paths[f"path {t.name}"] += "; not a start-up candidate (set backend/precision)"
    chosen = agree[chosen_name]
    split = {k: round(statistics.median(s[k] for s in stage), 1) for k in stage[0]}
    n_params = sum(p.numel() for p in ref.parameters())
    return {
        "ms": statistics.median(path_ms[chosen_name]),
        "baseline_ms": baseline_ms,
        "baseline": BASELINE,
        "notes": f"{weights_note}; {len(prompts)} prompts, {size[0]}x{size[1]} input, 640x480 frame; "
        "random weights give tiny argmax margins, so the logit difference is the guard",
        "cpu": sel.cpu.describe(),
        "chosen_path": chosen_name,
        "startup_candidates": [n for n in sel.engines if n in runtime_names],
        "startup_select_s": round(select_s, 1),
        "path_cache": "off" if cache is None else str(cache.root),
        "onnx_export": {None: "not used", True: "from the path cache", False: "made now"}[
            sel.export_from_cache
        ],
        "runtime_choice": runtime_choice,
        "ms_by_path": {n: round(statistics.median(v), 1) for n, v in path_ms.items()},
        **paths,
        "argmax_agreement": round(chosen.mean, 4),
        "argmax_agreement_min": round(chosen.min, 4),
        "max_abs_logit_diff": float(f"{chosen.max_abs_logit_diff:.2e}"),
        "ref_logit_margin_p50": round(chosen.ref_margin_p50, 4),
        "max_abs_logit_diff_by_path": {n: float(f"{a.max_abs_logit_diff:.2e}") for n, a in agree.items()},
        "argmax_agreement_by_path": {n: round(a.mean, 4) for n, a in agree.items()},
        "peak_mem_mb": round(peak_fast, 1),
        "baseline_peak_mem_mb": round(peak_base, 1),
        "model_params_m": round(n_params / 1e6, 1),
        "split_ms": split,
    }


def _runtime_choice(ctx: BenchContext, cache: Any, base: Any, model: Any, cpu: Any) -> str:
    """What `semnav run` would start with here: the choice stored in the path cache for the
    runtime's own key (its classes, candidates, threads), or that it would be measured."""
    import types

    from semnav.perception.clipseg_paths import candidate_paths

    if cache is None:
        return "measured at every start (segmentation.clipseg.path_cache: false)"
    cc, seg = ctx.cfg.segmentation.clipseg, ctx.cfg.segmentation
    like = types.SimpleNamespace(
        model=model,
        preprocess=base.preprocess,
        channels_last=cc.channels_last,
        threads=cc.threads,
        device=base.device,
    )
    names = candidate_paths(cc.backend, cc.precision, base.device.type)
    prompts = [seg.prompt_template.format(c.name) for c in seg.classes]
    key = cache.selection_key(like, names, prompts, cc.select_calls, cc.max_rel_logit_diff, cpu)
    record = cache.peek_selection(key)
    if record is None:
        return "not in the path cache: the next start measures it"
    return f"{record.get('chosen')} (from the path cache, measured {record.get('measured_at')})"


CASES = [
    BenchCase(
        name="clipseg",
        baseline=BASELINE,
        custom=measure,
        notes="rd64-refined architecture; real weights when found locally, random otherwise",
    )
]
