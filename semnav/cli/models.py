"""`semnav models fetch [--model ID] [--cache-dir DIR]` and `semnav models info`.

`fetch` is the only place that downloads CLIPSeg weights; run it on a connected machine, then copy
the cache (or the snapshot directory) to the robot. The runtime itself only reads local files.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

from semnav.cli.common import add_config_args, config_from_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("models", help="fetch or inspect the CLIPSeg weights")
    msub = p.add_subparsers(dest="models_command", metavar="ACTION", required=True)
    fetch = msub.add_parser("fetch", help="download the CLIPSeg weights into the Hugging Face cache")
    info = msub.add_parser("info", help="say where the weights are looked for and whether they are found")
    for q in (fetch, info):
        q.add_argument(
            "--model", default=None, help="hub id or local directory (default: segmentation.clipseg.model)"
        )
        q.add_argument(
            "--cache-dir", default=None, help="hub cache (default: segmentation.clipseg.cache_dir or HF's)"
        )
        add_config_args(q)
    fetch.add_argument("--revision", default=None, help="branch, tag or commit (default: main)")
    info.add_argument(
        "--select",
        action="store_true",
        help="load the weights and run the start-up choice of the inference path (times every path)",
    )
    fetch.set_defaults(func=_fetch)
    info.set_defaults(func=_info)


def _target(args: argparse.Namespace) -> tuple[str, str | None]:
    cfg = config_from_args(args).segmentation.clipseg
    return args.model or cfg.model, args.cache_dir if args.cache_dir is not None else cfg.cache_dir


def _fetch(args: argparse.Namespace) -> int:
    from semnav.perception.clipseg import (
        FETCH_PATTERNS,
        WeightsNotFoundError,
        hf_offline,
        hub_cache_dir,
        looks_like_path,
        model_dir_problems,
        resolve_model_dir,
    )

    model, cache_dir = _target(args)
    if looks_like_path(model):
        try:
            d = resolve_model_dir(model, cache_dir)
        except WeightsNotFoundError as exc:
            print(f"models fetch: {exc}", file=sys.stderr)
            return 1
        print(f"{model} is a local directory and is complete; nothing to fetch ({d})")
        return 0
    if hf_offline():
        print(
            "models fetch: HF_HUB_OFFLINE is set, so nothing can be downloaded; unset it on a machine "
            "with internet access",
            file=sys.stderr,
        )
        return 2
    from huggingface_hub import snapshot_download

    cache = hub_cache_dir(cache_dir)
    print(f"fetching {model} into {cache} ...", flush=True)
    try:
        d = Path(
            snapshot_download(
                model, cache_dir=str(cache), revision=args.revision, allow_patterns=list(FETCH_PATTERNS)
            )
        )
        if model_dir_problems(d):  # repositories with only pytorch_model.bin
            d = Path(
                snapshot_download(
                    model, cache_dir=str(cache), revision=args.revision, allow_patterns=["*.bin"]
                )
            )
    except Exception as exc:  # network, auth, unknown repo: one clear line, no traceback
        print(f"models fetch: could not download {model}: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    missing = model_dir_problems(d)
    if missing:
        print(f"models fetch: {model} downloaded to {d} but lacks {', '.join(missing)}", file=sys.stderr)
        return 1
    print(f"ok: {d}")
    if cache_dir is not None:
        print(f"set segmentation.clipseg.cache_dir: {cache} (or HF_HUB_CACHE) where the runtime runs")
    return 0


def _info(args: argparse.Namespace) -> int:
    from semnav.perception.clipseg import (
        WeightsNotFoundError,
        cpu_bf16_supported,
        hf_offline,
        hub_cache_dir,
        looks_like_path,
        resolve_model_dir,
    )

    model, cache_dir = _target(args)
    print(f"model: {model}")
    if looks_like_path(model):
        print(f"  looked for: local directory {Path(model).expanduser()}")
    else:
        print(f"  looked for: Hugging Face cache {hub_cache_dir(cache_dir)}")
    print(f"  HF_HUB_OFFLINE: {'set' if hf_offline() else 'not set'}")
    print(f"  CPU bf16 (AMX / AVX-512-BF16): {'yes' if cpu_bf16_supported() else 'no'}")
    _print_paths(config_from_args(args).segmentation.clipseg)
    try:
        d = resolve_model_dir(model, cache_dir)
    except WeightsNotFoundError as exc:
        print(f"  not found:\n{exc}")
        return 1
    print(f"  found: {d}")
    for f in sorted(d.iterdir()):
        if f.is_file():
            print(f"    {f.name:28s} {f.stat().st_size / 1e6:9.1f} MB")
    try:
        cfg = json.loads((d / "config.json").read_text())
        v = cfg.get("vision_config", {})
        print(
            f"  geometry: vision patch {v.get('patch_size', 32)}, layers {v.get('num_hidden_layers', 12)}, "
            f"extract layers {cfg.get('extract_layers')}, reduce_dim {cfg.get('reduce_dim')}, "
            f"complex transposed conv {cfg.get('use_complex_transposed_convolution', False)}"
        )
    except (OSError, ValueError) as exc:
        print(f"  config.json unreadable: {exc}")
        return 1
    if args.select:
        return _select(args, model, cache_dir)
    return 0


def _print_paths(cc: Any) -> None:
    """The CPU, and each inference path the config allows: available, or why not."""
    from semnav.perception.clipseg_paths import PATHS, candidate_paths, cpu_info, unavailable_reason

    cpu = cpu_info()
    allowed = set(candidate_paths(cc.backend, cc.precision, "cpu"))
    print(f"  cpu: {cpu.describe()}")
    print(f"  inference paths (backend {cc.backend}, precision {cc.precision}):")
    for name in PATHS:
        reason = unavailable_reason(name, cpu)
        state = "available" if reason is None else f"unavailable: {reason}"
        print(f"    {name:18s} {state}{'' if name in allowed else ' (not allowed by the config)'}")
    if cc.backend == "auto" or cc.precision == "auto":
        print("  choice: the fastest allowed path within tolerance, timed at start-up (--select runs it)")
    _print_cache(cc)


def _print_cache(cc: Any) -> None:
    """The path cache's folder and the choices stored there (which one applies: --select)."""
    from semnav.perception.clipseg_cache import PathCache

    if not cc.path_cache:
        print("  path cache: off (segmentation.clipseg.path_cache: false): every start exports and measures")
        return
    cache = PathCache(cc.path_cache_dir)
    entries = cache.entries()
    print(f"  path cache: {cache.root} ({len(entries)} stored choice{'' if len(entries) == 1 else 's'})")
    for e in entries:
        if e.get("chosen") is None:
            print(f"    {Path(e['file']).name}: unreadable (rebuilt when its key is next used)")
        else:
            print(f"    {e['chosen']} for {e.get('model')}, measured {e.get('measured_at')}")


def _select(args: argparse.Namespace, model: str, cache_dir: str | None) -> int:
    """Load the weights and run the start-up choice as the runtime would; print every trial."""
    from semnav.perception.clipseg import load_clipseg_engine

    seg_cfg = config_from_args(args).segmentation
    cc = seg_cfg.clipseg.model_copy(update={"model": model, "cache_dir": cache_dir})
    prompts = [seg_cfg.prompt_template.format(c.name) for c in seg_cfg.classes]
    t0 = time.perf_counter()
    _, _, sel = load_clipseg_engine(cc, prompts)
    print("  " + sel.describe().replace("\n", "\n  "))
    print(f"  weights loaded and path chosen in {time.perf_counter() - t0:.1f} s")
    return 0
