"""CLIPSeg inference paths per CPU, and the start-up choice among them.

A *path* runs the same computation as `ClipSegEngine.logits` (vision tower up to the deepest
extract layer, then the decoder batched over the prompts) with one library and one precision:

==================  =========================================================================
torch-fp32          the engine as it is; the floor, and the reference of every other path
torch-bf16          bf16 weights; only on CPUs with native bf16 (AMX / AVX-512-BF16)
torch-int8          dynamic int8 quantisation of the vision tower's linear layers
                    (torch.ao.quantization.quantize_dynamic: deprecated since torch 2.10 in
                    favour of torchao, still present and working in 2.13; skipped where absent)
onnxruntime-fp32    the vision tower + decoder exported once to ONNX (torch.onnx.export, dynamo)
onnxruntime-int8    that graph with its MatMul/Gemm weights quantised to int8 and activations
                    quantised per call (onnxruntime.quantization.quantize_dynamic)
openvino-fp32       the exported graph compiled by OpenVINO for the CPU, fp32 inference
openvino-bf16       the same at bf16 inference precision; only on CPUs with native bf16
openvino-int8       OpenVINO running onnxruntime's dynamically quantised graph
==================  =========================================================================

Each optional library is an extra (`pip install semnav[onnx]`, `semnav[openvino]`); a path whose
library is missing is skipped with the reason. The text tower always runs in torch fp32 (prompts
are embedded once per prompt set), and so does preprocessing.

Start-up choice (`segmentation.clipseg.backend` / `precision` = "auto"): every available path is
built and timed on `select_calls` calls of one synthetic frame, round-robin so that machine load
hits all alike, and checked against the torch fp32 path on that frame (itself equal to
transformers' standard call, tested). The fastest path whose largest logit difference is within
`max_rel_logit_diff` of the reference's logit range wins, and the choice is logged with every
path's time. Measuring rather than ruling by CPU flags: which of torch, onnxruntime and OpenVINO is
fastest depends on the CPU, the library versions and the load, and no flag predicts it. The cost
(minutes on a 2-core CPU, mostly the ONNX export) is paid once: the export and the choice are kept
on disk (`clipseg_cache`, keyed by the weights, model config, input size, candidates, prompts, CPU
and package versions), and a later start builds only the stored path from the stored graph and
checks its logits against torch fp32 once.
"""

from __future__ import annotations

import contextlib
import copy
import logging
import os
import statistics
import tempfile
import threading
import time
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from semnav.log import get_logger

if TYPE_CHECKING:
    import torch

    from semnav.perception.clipseg import ClipSegEngine
    from semnav.perception.clipseg_cache import PathCache

#: Every path, fastest-first guess on no particular CPU (the order only breaks exact ties).
PATHS = (
    "onnxruntime-int8",
    "openvino-int8",
    "torch-int8",
    "openvino-bf16",
    "torch-bf16",
    "onnxruntime-fp32",
    "openvino-fp32",
    "torch-fp32",
)
BACKENDS = ("torch", "onnxruntime", "openvino")
#: What backend = precision = "auto" times at start-up. On the 2-core AVX2 EPYC every other path was
#: slower than onnxruntime-int8 in every round of `semnav bench` (torch-int8 and openvino-int8 by
#: ~2x, the fp32 exports by ~1.5-2x), and OpenVINO's compilation alone took longer than the rest of
#: the start-up; the bf16 paths are kept for CPUs with native bf16, where torch-bf16 was the fastest
#: measured (AMX). torch-fp32 is the floor and the reference. Any other path: set backend/precision.
AUTO_PATHS = ("onnxruntime-int8", "openvino-bf16", "torch-bf16", "torch-fp32")
EXTRA = {"onnxruntime": "onnx", "openvino": "openvino"}


def _log() -> Any:
    return get_logger("perception.clipseg")


# --------------------------------------------------------------------------------------------------
# The CPU
# --------------------------------------------------------------------------------------------------
CPU_FLAGS = ("avx2", "avx512f", "avx512_vnni", "avx_vnni", "avx512_bf16", "amx_bf16", "amx_int8")


@dataclass(frozen=True)
class CpuInfo:
    """What decides which CPU path is fast: torch's kernel level, the ISA flags, the core count."""

    model: str
    cores: int
    torch_capability: str
    flags: tuple[str, ...]  # the CPU_FLAGS present

    @property
    def bf16_native(self) -> bool:
        """Native bf16 matmul (AMX-BF16 or AVX-512-BF16): the one rule, `cpu_bf16_supported` too."""
        cap = self.torch_capability.upper()
        return "amx_bf16" in self.flags or "avx512_bf16" in self.flags or "AMX" in cap or "BF16" in cap

    def describe(self) -> str:
        marks = ", ".join(f"{f} {'yes' if f in self.flags else 'no'}" for f in CPU_FLAGS)
        return f"{self.model}, {self.cores} cores, torch capability {self.torch_capability}; {marks}"


def cpu_info() -> CpuInfo:
    """The CPU's model, core count (usable by this process), torch capability and ISA flags."""
    import torch

    model, flags = "unknown CPU", set[str]()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and model == "unknown CPU":
                model = value.strip()
            elif key.strip() == "flags" and not flags:
                flags = set(value.split())
    except OSError:
        pass
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    cap = str(torch.backends.cpu.get_cpu_capability())
    return CpuInfo(model, cores, cap, tuple(f for f in CPU_FLAGS if f in flags))


# --------------------------------------------------------------------------------------------------
# Paths
# --------------------------------------------------------------------------------------------------
class PathUnavailable(RuntimeError):
    """This path cannot run here (a library missing, no native bf16); the message says why."""


def split_path(name: str) -> tuple[str, str]:
    backend, _, precision = name.partition("-")
    if name not in PATHS:
        raise ValueError(f"unknown CLIPSeg path {name!r}; known: {', '.join(PATHS)}")
    return backend, precision


def _missing(module: str) -> str | None:
    import importlib.util

    if importlib.util.find_spec(module) is None:
        extra = EXTRA.get(module, module)
        return f"{module} is not installed (pip install 'semnav[{extra}]')"
    return None


def unavailable_reason(name: str, cpu: CpuInfo | None = None) -> str | None:
    """Why path `name` cannot run on this machine, or None when it can (cheap: imports nothing heavy)."""
    backend, precision = split_path(name)
    cpu = cpu or cpu_info()
    if precision == "bf16" and not cpu.bf16_native:
        return "this CPU has no native bf16 (AMX / AVX-512-BF16)"
    if backend == "torch" and precision == "int8":
        import torch

        if not hasattr(getattr(torch, "ao", None), "quantization") or not hasattr(
            torch.ao.quantization, "quantize_dynamic"
        ):
            return "torch.ao.quantization.quantize_dynamic is not in this torch"
        if not {"x86", "fbgemm", "onednn"} & set(torch.backends.quantized.supported_engines):
            return "this torch has no x86 quantized engine"
    needs_ort = backend == "onnxruntime" or (backend == "openvino" and precision == "int8")
    if needs_ort and (reason := _missing("onnxruntime")):
        return reason if backend == "onnxruntime" else f"needs onnxruntime's quantiser: {reason}"
    if backend == "openvino" and (reason := _missing("openvino")):
        return reason
    if backend != "torch" and (reason := _missing("onnxscript") or _missing("onnx")):
        return f"the ONNX export needs it: {reason}"
    return None


class _Core:
    """The engine's vision + decoder computation as one torch module (the graph that is exported)."""

    def __init__(self, engine: ClipSegEngine):
        from torch import nn

        class Core(nn.Module):
            def __init__(self) -> None:
                super().__init__()
                self.model = engine.model

            def forward(self, pixel_values: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
                return engine.decode(engine.encode_image(pixel_values), cond)

        self.module = Core().eval()


def _export_onnx(engine: ClipSegEngine, path: Path) -> None:
    """torch.onnx.export of the engine's vision + decoder graph to `path` (with its .data file)."""
    import torch

    h, w = engine.preprocess.size_hw
    px = torch.zeros(1, 3, h, w)
    cond = torch.zeros(2, int(engine.model.config.projection_dim))
    n_prompts = torch.export.Dim("n_prompts", min=1, max=1024)
    with warnings.catch_warnings(), _quiet("torch.onnx"), torch.no_grad():
        # the exporter's own deprecation notices (pytree internals) are not ours to fix
        warnings.simplefilter("ignore", FutureWarning)
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(
            _Core(engine).module,
            (px, cond),
            str(path),
            input_names=["pixel_values", "cond"],
            output_names=["logits"],
            dynamic_shapes=({}, {0: n_prompts}),
            dynamo=True,
            verbose=False,
        )


def _quantise_onnx(src: Path, dst: Path) -> None:
    """The fp32 graph with int8 MatMul/Gemm weights and per-call activation quantisation."""
    from onnxruntime.quantization import QuantType, quantize_dynamic

    with _quiet("root"):  # its advice to run its pre-processing: measured no faster here
        quantize_dynamic(
            str(src), str(dst), weight_type=QuantType.QInt8, op_types_to_quantize=["MatMul", "Gemm"]
        )


class Exported:
    """One ONNX export of an fp32 engine, and its int8 quantisation.

    With a `cache` (`clipseg_cache.PathCache`) both are read from it when its entry checks out, and
    written to it when made here; without one (or when it cannot be written) they live in a private
    temporary folder. A context manager: onnxruntime and OpenVINO read the files when a path is
    built, so the temporary folder is removed once the paths are built (`close`)."""

    def __init__(self, engine: ClipSegEngine, cache: PathCache | None = None):
        if engine.path_name != "torch-fp32":
            raise ValueError(f"the ONNX export starts from the torch-fp32 engine, got {engine.path_name}")
        self.engine = engine
        self.cache = cache
        self._dir = tempfile.TemporaryDirectory(prefix="semnav-clipseg-")
        self._fp32: Path | None = None
        self._int8: Path | None = None
        self._key: dict[str, Any] | None = None
        self.from_cache: dict[str, bool] = {}  # artifact ("fp32", "int8") -> read from the cache
        self._lock = threading.Lock()

    def close(self) -> None:
        self._dir.cleanup()

    def __enter__(self) -> Exported:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _cache_key(self) -> dict[str, Any] | None:
        if self.cache is not None and self._key is None:
            self._key = self.cache.export_key(self.engine)
        return self._key

    def _made(self, artifact: str, made: list[Path], main: str) -> Path:
        """Hand what was just made to the cache; the cached file, or the temporary one."""
        key = self._cache_key()
        self.from_cache[artifact] = False
        if self.cache is None or key is None:
            return made[0].parent / main
        return self.cache.store_artifact(key, artifact, made, main) or made[0].parent / main

    def fp32(self) -> Path:
        """The fp32 graph: inputs pixel_values (1, 3, S, S), cond (P, D); output logits (P, S, S)."""
        with self._lock:
            if self._fp32 is None:
                key = self._cache_key()
                cached = self.cache.artifact(key, "fp32", "clipseg.onnx") if self.cache and key else None
                if cached is not None:
                    self.from_cache["fp32"] = True
                    self._fp32 = cached
                else:
                    out = Path(self._dir.name) / "fp32"
                    out.mkdir()
                    t0 = time.perf_counter()
                    _export_onnx(self.engine, out / "clipseg.onnx")
                    if self.cache is not None:
                        self.cache.stats.exports += 1
                    _log().info("clipseg exported to ONNX", seconds=round(time.perf_counter() - t0, 1))
                    self._fp32 = self._made("fp32", sorted(out.iterdir()), "clipseg.onnx")
            return self._fp32

    def int8(self) -> Path:
        """The fp32 graph with int8 MatMul/Gemm weights and per-call activation quantisation."""
        with self._lock:
            key = self._cache_key()
            if self._int8 is None and self.cache is not None and key is not None:
                self._int8 = self.cache.artifact(key, "int8", "clipseg_int8.onnx")
                if self._int8 is not None:
                    self.from_cache["int8"] = True
            if self._int8 is not None:
                return self._int8
        src = self.fp32()  # outside the lock: fp32() takes it
        with self._lock:
            if self._int8 is None:
                out = Path(self._dir.name) / "int8"
                out.mkdir()
                _quantise_onnx(src, out / "clipseg_int8.onnx")
                if self.cache is not None:
                    self.cache.stats.quantisations += 1
                self._int8 = self._made("int8", sorted(out.iterdir()), "clipseg_int8.onnx")
            return self._int8


@contextlib.contextmanager
def _quiet(logger: str) -> Iterator[None]:
    """Raise a library logger to ERROR for the block (the exporters' notices on every start-up)."""
    log = logging.getLogger(None if logger == "root" else logger)
    level = log.level
    log.setLevel(logging.ERROR)
    try:
        yield
    finally:
        log.setLevel(level)


class OnnxRuntimeRunner:
    """An onnxruntime CPU session over the exported graph; `(pixel_values, cond) -> logits`."""

    def __init__(self, onnx_path: Path, precision: str, threads: int | None):
        import onnxruntime as ort

        so = ort.SessionOptions()
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        so.inter_op_num_threads = 1
        if threads is not None:
            so.intra_op_num_threads = threads
        # No busy-waiting between calls: the segmenter shares the CPU with the 50 Hz planner.
        so.add_session_config_entry("session.intra_op.allow_spinning", "0")
        self.session = ort.InferenceSession(str(onnx_path), so, providers=["CPUExecutionProvider"])
        self.name = f"onnxruntime-{precision}"

    def __call__(self, pixel_values: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        import torch

        feed = {
            "pixel_values": np.ascontiguousarray(pixel_values.float().cpu().numpy()),
            "cond": np.ascontiguousarray(cond.float().cpu().numpy()),
        }
        return torch.from_numpy(self.session.run(None, feed)[0])  # (P, S, S)


class OpenVinoRunner:
    """The exported graph compiled by OpenVINO for the CPU; `(pixel_values, cond) -> logits`."""

    def __init__(self, onnx_path: Path, precision: str, threads: int | None):
        import openvino as ov

        config: dict[str, Any] = {
            "PERFORMANCE_HINT": "LATENCY",
            "INFERENCE_PRECISION_HINT": "bf16" if precision == "bf16" else "f32",
        }
        if threads is not None:
            config["INFERENCE_NUM_THREADS"] = threads
        self.compiled = ov.Core().compile_model(ov.convert_model(str(onnx_path)), "CPU", config)
        self._request = self.compiled.create_infer_request()
        self._lock = threading.Lock()  # one infer request: one call at a time
        self.name = f"openvino-{precision}"

    def __call__(self, pixel_values: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        import torch

        with self._lock:
            out = self._request.infer(
                [
                    np.ascontiguousarray(pixel_values.float().cpu().numpy()),
                    np.ascontiguousarray(cond.float().cpu().numpy()),
                ]
            )
            return torch.from_numpy(np.array(out[self.compiled.output(0)]))  # (P, S, S), copied


def build_path(
    name: str,
    base: ClipSegEngine,
    exported: Exported | None = None,
    cpu: CpuInfo | None = None,
    cache: PathCache | None = None,
) -> ClipSegEngine:
    """An engine that runs path `name`, from `base`, a torch-fp32 engine (left unchanged).

    torch paths get their own copy of the model; exported paths share `base`'s model for the text
    tower and preprocessing and run the vision + decoder graph through their library (the export
    read from / written to `cache` when `exported` is not given).

    Raises:
        PathUnavailable: the path cannot run on this machine (with the reason).
    """
    from semnav.perception.clipseg import ClipSegEngine

    backend, precision = split_path(name)
    if reason := unavailable_reason(name, cpu):
        raise PathUnavailable(f"{name}: {reason}")
    if backend == "torch":
        if precision == "fp32":
            return base
        return ClipSegEngine(
            copy.deepcopy(base.model),
            base.tokenizer,
            device=str(base.device),
            precision=precision,  # type: ignore[arg-type]
            preprocessor=base.preprocess,
            channels_last=base.channels_last,
            threads=base.threads,
        )
    if exported is None:
        with Exported(base, cache) as own:
            return build_path(name, base, own, cpu)
    onnx_path = exported.int8() if precision == "int8" else exported.fp32()
    runner: Callable[..., Any]
    if backend == "onnxruntime":
        runner = OnnxRuntimeRunner(onnx_path, precision, base.threads)
    else:
        runner = OpenVinoRunner(onnx_path, precision, base.threads)
    return base.with_runner(runner)


def candidate_paths(backend: str, precision: str, device_type: str, *, shortlist: bool = True) -> list[str]:
    """The paths `backend` x `precision` allow ("auto" allows any); on CUDA only torch paths.

    With both "auto" (and `shortlist`), only `AUTO_PATHS`: the paths that won a round somewhere,
    so that start-up pays for one export and no OpenVINO compilation (see `AUTO_PATHS`)."""
    out = []
    for name in PATHS:
        if shortlist and backend == precision == "auto" and name not in AUTO_PATHS:
            continue
        b, p = split_path(name)
        if backend not in ("auto", b) or precision not in ("auto", p):
            continue
        if device_type != "cpu" and b != "torch":
            continue
        out.append(name)
    return out


# --------------------------------------------------------------------------------------------------
# Agreement and the choice
# --------------------------------------------------------------------------------------------------
def selection_frame(h: int = 480, w: int = 640, seed: int = 0) -> np.ndarray:
    """(H, W, 3) uint8: a sky-to-ground gradient with texture, enough to exercise every prompt."""
    rng = np.random.default_rng(seed)
    rows = np.linspace(0.0, 1.0, h)[:, None, None]
    sky, ground = np.array([200.0, 215.0, 235.0]), np.array([84.0, 138.0, 56.0])
    img = (1.0 - rows) * sky + rows * ground + rng.normal(0.0, 20.0, (h, w, 3))
    return np.clip(img, 0, 255).astype(np.uint8)


@dataclass(frozen=True)
class LogitAgreement:
    """One path's logits against the torch fp32 path's on the same input."""

    max_abs_diff: float  # largest |logit difference|
    ref_range: float  # max - min of the reference logits
    argmax: float  # fraction of pixels whose argmax prompt agrees

    @property
    def rel(self) -> float:
        """max |difference| / reference logit range: the guard (argmax margins of random weights are
        tiny, so argmax agreement says little there; the logit difference holds either way)."""
        return self.max_abs_diff / max(self.ref_range, 1e-12)


def logit_agreement(got: torch.Tensor, ref: torch.Tensor) -> LogitAgreement:
    from semnav.perception.clipseg import argmax_agreement

    g, r = got.float().cpu(), ref.float().cpu()
    if g.shape != r.shape:
        raise ValueError(f"logits: expected {tuple(r.shape)}, got {tuple(g.shape)}")
    return LogitAgreement(
        float((g - r).abs().max()),
        float(r.max() - r.min()),
        argmax_agreement(g, r) if r.shape[0] > 1 else 1.0,
    )


@dataclass
class Trial:
    """One path at start-up: built or skipped (reason), its time and its agreement."""

    name: str
    reason: str | None = None  # why it was skipped or rejected; None when it was a valid choice
    build_s: float = float("nan")
    ms: list[float] = field(default_factory=list)  # vision + decoder time per timed call [ms]
    agreement: LogitAgreement | None = None

    @property
    def median_ms(self) -> float:
        return statistics.median(self.ms) if self.ms else float("nan")

    def describe(self) -> str:
        if self.agreement is None:
            return f"{self.name}: skipped ({self.reason})"
        a = self.agreement
        tail = f"; rejected: {self.reason}" if self.reason else ""
        return (
            f"{self.name}: {self.median_ms:.0f} ms, max |dlogit| {a.max_abs_diff:.2e} "
            f"({a.rel:.1%} of the range), argmax {a.argmax:.4f}{tail}"
        )


@dataclass
class Selection:
    """The start-up choice: the engine of the chosen path and every path's trial."""

    engine: ClipSegEngine
    trials: list[Trial]
    measured: bool  # False when the config named exactly one path
    cpu: CpuInfo
    engines: dict[str, ClipSegEngine] = field(default_factory=dict)  # every built path (bench only)
    #: Where the choice came from: "measured" (now), "cache" (a stored choice, checked against torch
    #: fp32 once), "only" (one allowed path runs here), "configured" (one path named) or "fallback"
    #: (no allowed path ran).
    source: str = "measured"
    cache_file: str | None = None  # the cache entry read or written; None: no cache
    measured_at: str | None = None  # when the choice was measured (UTC, ISO 8601)
    export_from_cache: bool | None = None  # the ONNX graph came from the cache; None: no export used
    seconds: float | None = None  # what the choice took at this start-up [s] (weights already loaded)

    @property
    def chosen(self) -> str:
        return self.engine.path_name

    @property
    def from_cache(self) -> bool:
        return self.source == "cache"

    def describe(self) -> str:
        how = {
            "measured": "fastest within tolerance, measured at start-up",
            "cache": f"fastest within tolerance, measured {self.measured_at}, from the cache",
            "configured": "configured",
            "only": "the only allowed path that runs here",
            "fallback": "no allowed path runs here: the torch fp32 floor",
        }.get(self.source, self.source)
        took = "" if self.seconds is None else f"; {self.seconds:.1f} s at this start-up"
        lines = [f"path: {self.chosen} ({how}{took})", f"cpu: {self.cpu.describe()}"]
        if self.cache_file is not None:
            stored = "read from" if self.from_cache else "stored in"
            lines.append(f"cache: choice {stored} {self.cache_file}")
        if self.export_from_cache is not None:
            lines.append(f"onnx export: {'from the cache' if self.export_from_cache else 'made now'}")
        lines += [f"  {t.describe()}" for t in self.trials]
        return "\n".join(lines)

    def record(self, model: str | None = None) -> dict[str, Any]:
        """The JSON the cache stores: the choice and every trial's figures."""
        return {
            "chosen": self.chosen,
            "model": model,
            "measured_at": self.measured_at,
            "cpu": self.cpu.describe(),
            "trials": [
                {
                    "name": t.name,
                    "reason": t.reason,
                    "build_s": None if t.build_s != t.build_s else round(t.build_s, 3),
                    "ms": [round(v, 3) for v in t.ms],
                    "agreement": None
                    if t.agreement is None
                    else [t.agreement.max_abs_diff, t.agreement.ref_range, t.agreement.argmax],
                }
                for t in self.trials
            ],
        }


def _trials_from_record(record: dict[str, Any]) -> list[Trial]:
    out = []
    for r in record["trials"]:
        a = r.get("agreement")
        out.append(
            Trial(
                str(r["name"]),
                reason=r.get("reason"),
                build_s=float("nan") if r.get("build_s") is None else float(r["build_s"]),
                ms=[float(v) for v in r.get("ms", [])],
                agreement=None if a is None else LogitAgreement(float(a[0]), float(a[1]), float(a[2])),
            )
        )
    return out


def select_path(
    base: ClipSegEngine,
    candidates: Sequence[str],
    prompts: Sequence[str],
    *,
    calls: int = 2,
    max_rel_logit_diff: float = 0.05,
    keep_all: bool = False,
    cpu: CpuInfo | None = None,
    cache: PathCache | None = None,
    model_label: str | None = None,
) -> Selection:
    """Build every candidate path, time each on `calls` calls (round-robin), keep the fastest whose
    logits are within `max_rel_logit_diff` of the torch fp32 path's range.

    With a `cache` (`clipseg_cache.PathCache`), a choice stored under the same key (weights, model
    config, input size, candidates, prompts, CPU, threads, package versions) is reused: only its
    path is built (from the cached ONNX file) and its logits checked against torch fp32 once; a
    choice that no longer builds or agrees is dropped and measured again. The ONNX export is
    cached on its own key, so a new choice (another CPU, say) reuses the export.

    Args:
        base: the torch-fp32 engine (the reference; also the fallback, always valid).
        candidates: path names (see `candidate_paths`); unavailable ones are skipped with the reason.
        prompts: the prompt strings to condition on (the configured classes).
        keep_all: keep every built engine in `Selection.engines` (the bench times each; the stored
            choice is then neither read nor written, the export cache still is).
        model_label: the model's name, written beside a stored choice (for `semnav models info`).
    Raises:
        RuntimeError: no candidate could run within tolerance (the message lists every trial).
    """
    if base.path_name != "torch-fp32":
        raise ValueError(f"select_path: base must be the torch-fp32 engine, got {base.path_name}")
    if not candidates:
        raise ValueError("select_path: no candidate paths")
    cpu = cpu or cpu_info()
    px = base.preprocess(selection_frame())  # (1, 3, S, S)
    cond = base.embed_prompts(tuple(prompts))  # (P, D)
    ref: torch.Tensor | None = None  # torch fp32's logits (P, S, S): the reference of every path
    key = None
    if cache is not None and not keep_all:
        key = cache.selection_key(base, candidates, prompts, calls, max_rel_logit_diff, cpu)
        if (record := cache.load_selection(key)) is not None:
            import torch

            stored_ref = cache.load_reference(record)
            ref = torch.from_numpy(stored_ref) if stored_ref is not None else base.logits(px, cond)
            sel = _cached_choice(record, base, cpu, cache, px, cond, ref, max_rel_logit_diff)
            if sel is not None:
                if stored_ref is None:  # an entry without its reference (removed as corrupt): write it
                    body = {k: v for k, v in record.items() if k not in ("file", "key", "reference")}
                    cache.store_selection(key, body, reference=ref.float().cpu().numpy())
                return sel
            cache.forget_selection(key, "its path no longer builds or agrees with torch fp32")
            ref = None  # measured again against a reference computed now
    if ref is None:
        ref = base.logits(px, cond)
    trials: list[Trial] = []
    engines: dict[str, ClipSegEngine] = {}
    with Exported(base, cache) as exported:  # exported (or read) on the first path needing it
        for name in candidates:
            trial = Trial(name, reason=unavailable_reason(name, cpu))
            trials.append(trial)
            if trial.reason is None and (eng := _try_build(trial, base, exported, cpu, px, cond, ref)):
                engines[name] = eng
                if trial.agreement is not None and not trial.agreement.rel <= max_rel_logit_diff:
                    trial.reason = f"logits differ by {trial.agreement.rel:.1%} of the range (> {max_rel_logit_diff:.1%})"
        export_from_cache = all(exported.from_cache.values()) if exported.from_cache else None
    by_name = {t.name: t for t in trials}
    timed = engines if len(engines) > 1 else {}  # one path: nothing to choose, nothing to time
    for _ in range(calls if timed else 0):
        for name, eng in timed.items():
            t0 = time.perf_counter()
            eng.logits(px, cond)
            by_name[name].ms.append((time.perf_counter() - t0) * 1e3)
    valid = [t for t in trials if t.agreement is not None and t.reason is None]
    if not valid:
        raise RuntimeError("no CLIPSeg path could run: " + "; ".join(t.describe() for t in trials))
    sel = Selection(
        engines[fastest(valid).name],
        trials,
        measured=bool(timed),
        cpu=cpu,
        source="measured" if timed else "only",
        measured_at=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        export_from_cache=export_from_cache,
    )
    if keep_all:
        sel.engines = engines
    if cache is not None and key is not None:
        stored = cache.store_selection(key, sel.record(model_label), reference=ref.float().cpu().numpy())
        sel.cache_file = None if stored is None else str(stored)
    return sel


def _cached_choice(
    record: dict[str, Any],
    base: ClipSegEngine,
    cpu: CpuInfo,
    cache: PathCache,
    px: torch.Tensor,
    cond: torch.Tensor,
    ref: torch.Tensor,
    max_rel_logit_diff: float,
) -> Selection | None:
    """The stored choice's engine, built and checked against torch fp32 on the selection frame;
    None when it does not build or agree (a corrupt file the manifest did not catch, say)."""
    name = record["chosen"]
    trial = Trial(name, reason=unavailable_reason(name, cpu) if name in PATHS else "unknown path")
    if trial.reason is not None:
        return None
    with Exported(base, cache) as exported:
        eng = _try_build(trial, base, exported, cpu, px, cond, ref)
        export_from_cache = all(exported.from_cache.values()) if exported.from_cache else None
    if eng is None or trial.agreement is None or not trial.agreement.rel <= max_rel_logit_diff:
        return None
    try:
        trials = _trials_from_record(record)
    except (KeyError, TypeError, ValueError):
        trials = [trial]
    return Selection(
        eng,
        trials,
        measured=True,
        cpu=cpu,
        source="cache",
        cache_file=record.get("file"),
        measured_at=record.get("measured_at"),
        export_from_cache=export_from_cache,
    )


def fastest(trials: Sequence[Trial]) -> Trial:
    """The trial of least median time (untimed: a single path); ties go to the earlier in PATHS."""
    return min(trials, key=lambda t: (t.median_ms if t.ms else 0.0, PATHS.index(t.name)))


def _try_build(
    trial: Trial,
    base: ClipSegEngine,
    exported: Exported,
    cpu: CpuInfo,
    px: torch.Tensor,
    cond: torch.Tensor,
    ref: torch.Tensor,
) -> ClipSegEngine | None:
    """Build `trial`'s path and check its logits against `ref`; None (and the reason) when it fails."""
    t0 = time.perf_counter()
    try:
        eng = build_path(trial.name, base, exported, cpu)
        out = eng.logits(px, cond)  # also the warm-up (oneDNN primitives, first-call allocations)
    except Exception as exc:  # a library failing here must not stop the start-up: the next path
        first = str(exc).splitlines()[0] if str(exc) else ""
        trial.reason = f"failed: {type(exc).__name__}: {first}"
        _log().warning("clipseg path failed", path=trial.name, error=trial.reason)
        return None
    trial.build_s = time.perf_counter() - t0
    trial.agreement = logit_agreement(out, ref)
    return eng
