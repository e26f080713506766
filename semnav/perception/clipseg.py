"""CLIPSeg segmentation (Sec. III-B.2): weight loading, a fast inference path, and the segmenter.

Loading
-------
`resolve_model_dir` finds the weights: a local directory, or a Hugging Face hub id looked up in the
local cache only (the runtime never downloads; `semnav models fetch` does that on a connected
machine). `HF_HUB_OFFLINE` is honoured. When nothing is found the error says where it looked and how
to provide the weights. Nothing here touches the disk or the network at import time.

Fast path
---------
transformers' standard call takes one image per prompt, so it runs the ViT vision encoder once per
prompt. `ClipSegEngine` instead runs the vision encoder ONCE per frame, and only up to the deepest
extract layer (the standard call runs all 12 layers, but the decoder reads layers 3, 6 and 9). The
decoder then runs for all C prompts in one batch: the image activations are reduced once and
broadcast across prompts at the FiLM conditioning. Text embeddings are computed once per prompt set
and cached (`semnav.perception.prompts`). The transformers modules are reused as they are; only the
order of the calls differs, and in fp32 the result equals the standard call (tested).

Precision: on CPUs with AMX or AVX-512-BF16 the vision tower and decoder run in bf16 (their weights
are converted once: bf16 autocast re-casts every weight on every call, which measured ~1.5x slower on
this machine). fp16 (or bf16) on CUDA. fp32 elsewhere. "int8" quantises the vision tower's linear
layers dynamically. The text tower always runs in fp32.

Paths: the same computation can run through onnxruntime or OpenVINO (`semnav.perception.clipseg_paths`);
an engine then carries a *runner* for the vision + decoder part. With `segmentation.clipseg.backend`
or `precision` "auto", `load_clipseg_engine` times every available path at start-up and keeps the
fastest whose logits agree with the torch fp32 path (`select_path`).
"""

from __future__ import annotations

import copy
import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from semnav.log import get_logger
from semnav.perception.prompts import PromptBank, PromptError
from semnav.perception.segmenter import Segmenter, SegResult, check_rgb

if TYPE_CHECKING:
    import torch

    from semnav.config.schema import ClipSegConfig, SegmentationConfig
    from semnav.perception.clipseg_paths import Selection


def _log() -> Any:
    """The module's logger, bound at call time (a module-level bound logger would keep the
    logging config of import time)."""
    return get_logger("perception.clipseg")


DEFAULT_MODEL = "CIDAS/clipseg-rd64-refined"
# The rd64-refined preprocessor: ViTImageProcessor, 352 x 352, bilinear, ImageNet mean and std.
DEFAULT_MEAN = (0.485, 0.456, 0.406)
DEFAULT_STD = (0.229, 0.224, 0.225)
WEIGHT_FILES = ("model.safetensors", "pytorch_model.bin")
TOKENIZER_FILES = (("tokenizer.json",), ("vocab.json", "merges.txt"))
# Patterns `semnav models fetch` downloads: configs, tokenizer and the safetensors weights.
FETCH_PATTERNS = ("*.json", "*.txt", "*.safetensors")

Precision = Literal["auto", "fp32", "bf16", "fp16", "int8"]


# --------------------------------------------------------------------------------------------------
# Loading
# --------------------------------------------------------------------------------------------------
class WeightsNotFoundError(RuntimeError):
    """The CLIPSeg weights are not where the config says; the message says how to provide them."""


def hf_offline() -> bool:
    """huggingface_hub's own offline flag: HF_HUB_OFFLINE (or TRANSFORMERS_OFFLINE) as it read them.

    `huggingface_hub.constants` reads the environment once, when it is first imported; asking it
    (rather than the environment again) keeps this answer the one the hub's downloads act on.
    """
    from huggingface_hub import constants

    return bool(constants.HF_HUB_OFFLINE)


def hub_cache_dir(cache_dir: str | os.PathLike[str] | None = None) -> Path:
    """The Hugging Face hub cache that is searched: `cache_dir`, else huggingface_hub's HF_HUB_CACHE.

    `constants.HF_HUB_CACHE` already follows HF_HUB_CACHE, HUGGINGFACE_HUB_CACHE, HF_HOME and
    XDG_CACHE_HOME (read when huggingface_hub is first imported).
    """
    if cache_dir is not None:
        return Path(cache_dir).expanduser()
    from huggingface_hub import constants

    return Path(constants.HF_HUB_CACHE)


def looks_like_path(model: str) -> bool:
    """A local path rather than a hub id ("org/name")."""
    if model.startswith(("/", ".", "~")) or model.count("/") > 1 or (os.sep != "/" and os.sep in model):
        return True
    return Path(model).expanduser().exists()


def model_dir_problems(d: Path) -> list[str]:
    """What a model directory lacks to be loadable (empty when complete)."""
    if not d.is_dir():
        return [f"{d} is not a directory"]
    problems = []
    if not (d / "config.json").is_file():
        problems.append("config.json")
    if not any((d / f).is_file() for f in WEIGHT_FILES):
        problems.append(" or ".join(WEIGHT_FILES))
    if not any(all((d / f).is_file() for f in group) for group in TOKENIZER_FILES):
        problems.append("tokenizer.json (or vocab.json + merges.txt)")
    return problems


def _how_to_provide(model: str) -> str:
    hub = model if not looks_like_path(model) else DEFAULT_MODEL
    return (
        "To provide the weights:\n"
        f"  - on a machine with internet access run `semnav models fetch --model {hub}` (add "
        "`--cache-dir DIR` to choose the cache), then copy that cache here and point "
        "segmentation.clipseg.cache_dir (or HF_HUB_CACHE) at it; or\n"
        "  - copy a model directory (config.json, model.safetensors, tokenizer files, "
        "preprocessor_config.json) here and set segmentation.clipseg.model to its path; or\n"
        "  - in simulation, set segmentation.backend to oracle."
    )


def resolve_model_dir(
    model: str, cache_dir: str | os.PathLike[str] | None = None, *, allow_download: bool = False
) -> Path:
    """The local directory holding the CLIPSeg config, weights and tokenizer.

    Args:
        model: a local directory, or a hub id such as "CIDAS/clipseg-rd64-refined".
        cache_dir: the hub cache to search; None is the Hugging Face default.
        allow_download: fetch from the hub when not cached (never when HF_HUB_OFFLINE is set).
    Raises:
        WeightsNotFoundError: with where it looked and how to provide the weights.
    """
    if looks_like_path(model):
        d = Path(model).expanduser()
        if not d.exists():
            raise WeightsNotFoundError(
                f"CLIPSeg model directory {d} does not exist "
                f"(segmentation.clipseg.model = {model!r}, resolved to {d.resolve()}).\n"
                + _how_to_provide(model)
            )
        missing = model_dir_problems(d)
        if missing:
            raise WeightsNotFoundError(
                f"CLIPSeg model directory {d} is incomplete: missing {', '.join(missing)}.\n"
                + _how_to_provide(model)
            )
        return d

    from huggingface_hub import snapshot_download
    from huggingface_hub.errors import LocalEntryNotFoundError

    cache = hub_cache_dir(cache_dir)
    offline = hf_offline()
    try:
        snap = snapshot_download(model, cache_dir=str(cache), local_files_only=True)
        d = Path(snap)
        if not model_dir_problems(d):
            return d
        cached_note = f"the cached snapshot {d} is incomplete (missing {', '.join(model_dir_problems(d))})"
    except (LocalEntryNotFoundError, FileNotFoundError, OSError, ValueError):
        cached_note = f"no snapshot of {model} in the cache"
    if allow_download and not offline:
        _log().info("downloading CLIPSeg weights", model=model, cache_dir=str(cache))
        d = Path(snapshot_download(model, cache_dir=str(cache), allow_patterns=list(FETCH_PATTERNS)))
        if model_dir_problems(d):  # the repository has only .bin weights
            d = Path(snapshot_download(model, cache_dir=str(cache), allow_patterns=["*.bin"]))
        if not model_dir_problems(d):
            return d
        cached_note = (
            f"the downloaded snapshot {d} is incomplete (missing {', '.join(model_dir_problems(d))})"
        )
    repo_folder = cache / ("models--" + model.replace("/", "--"))
    env = "HF_HUB_OFFLINE is set, so no download was tried" if offline else "the runtime does not download"
    raise WeightsNotFoundError(
        f"CLIPSeg weights for {model!r} not found: {cached_note}.\n"
        f"  looked in the Hugging Face cache {cache} (folder {repo_folder.name}: "
        f"{'present' if repo_folder.exists() else 'absent'}); {env}.\n" + _how_to_provide(model)
    )


@dataclass(frozen=True)
class Preprocessor:
    """Resize + rescale + normalise, equivalent to the model's ViTImageProcessor (PIL bilinear).

    PIL's bilinear resize is a triangle filter widened by the scale factor when shrinking
    (antialiased) and rounds to uint8. torch's `interpolate(..., antialias=True)` on a uint8
    channels-last tensor implements the same filter with the same rounding (about 2% of pixels
    differ from PIL by one grey level) and runs in well under a millisecond at 640 x 480.
    """

    size_hw: tuple[int, int] = (352, 352)
    mean: tuple[float, float, float] = DEFAULT_MEAN
    std: tuple[float, float, float] = DEFAULT_STD
    rescale: float = 1.0 / 255.0

    @classmethod
    def from_model_dir(cls, d: Path, size_px: int) -> Preprocessor:
        p = d / "preprocessor_config.json"
        cfg: dict[str, Any] = json.loads(p.read_text()) if p.is_file() else {}
        mean = tuple(float(x) for x in cfg.get("image_mean", DEFAULT_MEAN))
        std = tuple(float(x) for x in cfg.get("image_std", DEFAULT_STD))
        if len(mean) != 3 or len(std) != 3:
            raise ValueError(f"{p}: image_mean/image_std need 3 values, got {mean} / {std}")
        return cls((size_px, size_px), mean, std, float(cfg.get("rescale_factor", 1.0 / 255.0)))  # type: ignore[arg-type]

    def __call__(self, rgb: NDArray[np.uint8]) -> torch.Tensor:
        """(H, W, 3) uint8 -> (1, 3, h, w) float32 normalised pixel values."""
        import torch
        import torch.nn.functional as F

        # (1, 3, H, W) uint8 in channels-last memory, the layout of the fast uint8 resize kernel
        x = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)[None]
        if tuple(x.shape[-2:]) != self.size_hw:
            x = F.interpolate(x, size=self.size_hw, mode="bilinear", align_corners=False, antialias=True)
        scale = torch.tensor([self.rescale / s for s in self.std]).view(1, 3, 1, 1)
        offset = torch.tensor([-m / s for m, s in zip(self.mean, self.std, strict=True)]).view(1, 3, 1, 1)
        return (x.float() * scale + offset).contiguous()  # (x * rescale - mean) / std


def cpu_bf16_supported() -> bool:
    """True when the CPU has native bf16 matmul (AMX-BF16 or AVX-512-BF16): `CpuInfo.bf16_native`
    of this machine."""
    from semnav.perception.clipseg_paths import cpu_info

    return cpu_info().bf16_native


def select_dtype(precision: Precision, device: str) -> torch.dtype:
    """The compute dtype for `precision` on `device`; falls back to fp32 where it would be slow."""
    import torch

    if precision == "fp32":
        return torch.float32
    if precision == "int8":
        if device.startswith("cuda"):
            raise ValueError("segmentation.clipseg.precision: int8 is a CPU path (dynamic quantisation)")
        return torch.float32  # int8 weights in the linear layers; activations stay fp32 between them
    if device.startswith("cuda"):
        if precision == "fp16":
            return torch.float16
        if precision == "bf16" or torch.cuda.is_bf16_supported():
            return torch.bfloat16
        return torch.float16
    # CPU: fp16 has no fast kernels; bf16 only with AMX / AVX-512-BF16.
    if precision == "fp16":
        _log().warning("fp16 is slow on CPU; using fp32", requested=precision)
        return torch.float32
    if cpu_bf16_supported():
        return torch.bfloat16
    if precision == "bf16":
        _log().warning("this CPU has no native bf16 (AMX / AVX-512-BF16); using fp32", requested=precision)
    return torch.float32


def resolve_device(device: str) -> str:
    import torch

    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"segmentation.clipseg.device: {device!r} requested but CUDA is not available")
    return device


# --------------------------------------------------------------------------------------------------
# Inference
# --------------------------------------------------------------------------------------------------
class ClipSegEngine:
    """CLIPSeg with one vision pass per frame and one batched decoder pass over all prompts.

    Args:
        model: a `CLIPSegForImageSegmentation` (converted in place to the compute dtype).
        tokenizer: its tokenizer.
        device: "cpu", "cuda", "cuda:N" or "auto".
        precision: "auto", "fp32", "bf16", "fp16" or "int8" (see `select_dtype`); "int8" quantises
            the vision tower's linear layers (torch.ao dynamic quantisation, CPU only).
        preprocessor: image preprocessing; default 352 x 352, ImageNet mean/std.
        channels_last: memory format of the convolutions (patch embedding, decoder up-sampling).
        threads: torch intra-op threads for inference, applied in whichever thread runs it (an
            OpenMP thread count is per calling thread); None leaves torch's setting alone.
    """

    def __init__(
        self,
        model: Any,
        tokenizer: Any,
        *,
        device: str = "cpu",
        precision: Precision = "auto",
        preprocessor: Preprocessor | None = None,
        channels_last: bool = True,
        threads: int | None = None,
    ):
        import torch
        from torch import nn

        self.device = torch.device(resolve_device(device))
        self.dtype = select_dtype(precision, self.device.type)
        self.int8 = precision == "int8"
        self.runner: Any = None  # (pixel_values, cond) -> logits through another library; None: torch
        self._keep_alive: Any = None  # what the runner needs kept (its exported files)
        self.model = model.eval().to(self.device)
        self.tokenizer = tokenizer
        self.preprocess = preprocessor or Preprocessor()
        cfg = model.config
        self.extract_layers = tuple(int(i) for i in cfg.extract_layers)
        self.patch_px = int(cfg.vision_config.patch_size)
        h, w = self.preprocess.size_hw
        if h % self.patch_px or w % self.patch_px or h != w:
            raise ValueError(
                f"segmentation.clipseg.input_size_px: expected a multiple of the patch size {self.patch_px}, got {h}"
            )
        n_layers = len(model.clip.vision_model.encoder.layers)
        if max(self.extract_layers) >= n_layers:
            raise ValueError(f"extract_layers {self.extract_layers} exceed the {n_layers} vision layers")
        model.clip.vision_model.to(self.dtype)
        if self.int8:
            _quantize_linear_int8(model.clip.vision_model.encoder)
        # Only the layers up to the deepest extract layer feed the decoder.
        self._vision_layers = list(model.clip.vision_model.encoder.layers[: max(self.extract_layers) + 1])
        model.decoder.to(self.dtype)
        if channels_last:
            model.clip.vision_model.embeddings.patch_embedding.to(memory_format=torch.channels_last)
            model.decoder.transposed_convolution.to(memory_format=torch.channels_last)
        self.channels_last = channels_last
        self.threads = threads
        # The decoder MLP's ReLU runs on a (P, 1+N, 2048) tensor: in place it needs no new buffer
        # (measured ~1/3 of the decoder time on CPU). Inference only, so nothing reads the input.
        for layer in model.decoder.layers:
            if type(layer.mlp.activation_fn) is nn.ReLU:
                layer.mlp.activation_fn = nn.ReLU(inplace=True)

    def apply_threads(self) -> None:
        """Set torch's thread count for the calling thread (cheap when already set)."""
        import torch

        if self.threads is not None and torch.get_num_threads() != self.threads:
            torch.set_num_threads(self.threads)

    @property
    def precision_name(self) -> str:
        if self.runner is not None:
            return str(self.runner.name).rpartition("-")[2]
        if self.int8:
            return "int8"
        return {"torch.float32": "fp32", "torch.bfloat16": "bf16", "torch.float16": "fp16"}[str(self.dtype)]

    @property
    def path_name(self) -> str:
        """The inference path, e.g. "torch-fp32" or "onnxruntime-int8" (`clipseg_paths.PATHS`)."""
        return str(self.runner.name) if self.runner is not None else f"torch-{self.precision_name}"

    def with_runner(self, runner: Any, keep_alive: Any = None) -> ClipSegEngine:
        """A copy of this (torch fp32) engine whose vision + decoder run through `runner`; the text
        tower, tokenizer and preprocessing are shared."""
        if self.path_name != "torch-fp32":
            raise ValueError(f"with_runner: expected the torch-fp32 engine, got {self.path_name}")
        other = copy.copy(self)
        other.runner = runner
        other._keep_alive = keep_alive
        return other

    def embed_prompts(self, prompts: tuple[str, ...]) -> torch.Tensor:
        """(C, projection_dim) fp32 text embeddings, exactly as the standard call conditions on them."""
        import torch

        enc = self.tokenizer(list(prompts), padding=True, return_tensors="pt")
        n_max = int(self.model.config.text_config.max_position_embeddings)
        if enc["input_ids"].shape[1] > n_max:
            lengths = enc["attention_mask"].sum(1).tolist()
            long = [p for p, n in zip(prompts, lengths, strict=True) if n > n_max]
            raise PromptError([f"prompt longer than {n_max} tokens: {p!r}" for p in long])
        with torch.inference_mode():
            out = self.model.clip.get_text_features(
                input_ids=enc["input_ids"].to(self.device),
                attention_mask=enc["attention_mask"].to(self.device),
            ).pooler_output
        return out.float().clone()  # (C, D)

    def encode_image(self, pixel_values: torch.Tensor) -> list[torch.Tensor]:
        """Hidden states of the vision encoder at the extract layers, each (1, 1 + N_patches, D_v).

        One pass, stopping at the deepest extract layer; `hidden_states[i + 1]` of the standard call.
        """
        import torch

        vm = self.model.clip.vision_model
        x = pixel_values.to(self.device, self.dtype)
        if self.channels_last:
            x = x.contiguous(memory_format=torch.channels_last)
        h = vm.pre_layrnorm(vm.embeddings(x, interpolate_pos_encoding=True))  # (1, 1+N, D_v)
        wanted = set(self.extract_layers)
        found: dict[int, torch.Tensor] = {}
        for i, layer in enumerate(self._vision_layers):
            h = layer(h, None)
            if i in wanted:
                found[i] = h
        return [found[i] for i in self.extract_layers]

    def decode(self, activations: Sequence[torch.Tensor], cond: torch.Tensor) -> torch.Tensor:
        """Decoder logits (P, S, S) for P prompts, the image's activations broadcast across prompts.

        Same module calls as `CLIPSegDecoder.forward`; the reductions before the FiLM layer run once
        for the image (batch 1), and FiLM turns batch 1 into batch P.
        """
        dec = self.model.decoder
        cond = cond.to(self.device, self.dtype)  # (P, D)
        n_prompts = cond.shape[0]
        out = None
        for i, (act, layer, reduce) in enumerate(
            zip(activations[::-1], dec.layers, dec.reduces, strict=False)
        ):
            r = reduce(act)  # (1, 1+N, R)
            out = r if out is None else out + r  # (1 or P, 1+N, R)
            if i == dec.conditional_layer:
                out = dec.film_mul(cond)[:, None, :] * out + dec.film_add(cond)[:, None, :]  # (P, 1+N, R)
            out = layer(out, attention_mask=None)
        assert out is not None
        if out.shape[0] != n_prompts:  # conditional_layer beyond the decoder depth: never conditioned
            raise ValueError(f"decoder conditional_layer {dec.conditional_layer} >= depth {len(dec.layers)}")
        tokens = out[:, 1:, :].transpose(1, 2)  # (P, R, N)
        side = self.preprocess.size_hw[0] // self.patch_px  # a constant, so the path exports as a graph
        grid = tokens.reshape(n_prompts, tokens.shape[1], side, side)  # (P, R, s, s)
        if self.channels_last:
            import torch

            grid = grid.contiguous(memory_format=torch.channels_last)
        return dec.transposed_convolution(grid)[:, 0]  # (P, S, S)

    def logits(self, pixel_values: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        """(P, S, S) float32 logits for one preprocessed image (1, 3, S, S) and P prompt embeddings."""
        import torch

        if pixel_values.ndim != 4 or pixel_values.shape[0] != 1:
            raise ValueError(f"pixel_values: expected (1, 3, S, S), got {tuple(pixel_values.shape)}")
        self.apply_threads()
        with torch.inference_mode():
            if self.runner is not None:
                return self.runner(pixel_values, cond.to(self.device)).float()
            return self.decode(self.encode_image(pixel_values), cond).float()


def _quantize_linear_int8(module: Any) -> None:
    """Replace `module`'s nn.Linear layers, in place, by dynamically quantised int8 ones (weights
    int8 per tensor; activations quantised per call). torch.ao.quantization is deprecated in favour
    of torchao (whose int8 CPU kernels want torch.compile); in torch 2.13 it still works, and its
    deprecation notices are silenced here, once, on purpose."""
    import warnings

    import torch
    from torch import nn

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        warnings.simplefilter("ignore", UserWarning)
        torch.ao.quantization.quantize_dynamic(module, {nn.Linear}, dtype=torch.qint8, inplace=True)


def standard_logits(
    model: Any, tokenizer: Any, pixel_values: torch.Tensor, prompts: Sequence[str]
) -> torch.Tensor:
    """(P, S, S) logits from transformers' standard call: the image repeated once per prompt."""
    import torch

    enc = tokenizer(list(prompts), padding=True, return_tensors="pt")
    dev = next(model.parameters()).device
    with torch.inference_mode():
        out = model(
            input_ids=enc["input_ids"].to(dev),
            attention_mask=enc["attention_mask"].to(dev),
            pixel_values=pixel_values.to(dev).expand(len(prompts), -1, -1, -1),
        )
    return out.logits.float().reshape(len(prompts), *out.logits.shape[-2:])


def argmax_agreement(a: Any, b: Any) -> float:
    """Fraction of pixels whose argmax class agrees between two (C, H, W) score maps (torch or numpy)."""
    a_np = a.detach().float().cpu().numpy() if hasattr(a, "detach") else np.asarray(a)
    b_np = b.detach().float().cpu().numpy() if hasattr(b, "detach") else np.asarray(b)
    if a_np.shape != b_np.shape or a_np.ndim != 3:
        raise ValueError(f"expected two (C, H, W) maps of equal shape, got {a_np.shape} and {b_np.shape}")
    return float(np.mean(np.argmax(a_np, axis=0) == np.argmax(b_np, axis=0)))


@dataclass(frozen=True)
class Agreement:
    """Fast path vs the fp32 standard path, over a set of images."""

    per_image: tuple[float, ...]  # argmax agreement per image
    max_abs_logit_diff: float
    precision: str
    # Median gap between the reference's best and second-best logit per pixel: how decisive the
    # model is. Where it is comparable to max_abs_logit_diff, rounding can flip the argmax.
    ref_margin_p50: float = float("nan")

    @property
    def mean(self) -> float:
        return float(np.mean(self.per_image))

    @property
    def min(self) -> float:
        return float(np.min(self.per_image))


def fast_vs_standard(
    engine: ClipSegEngine,
    reference_model: Any,
    images: Sequence[NDArray[np.uint8]],
    prompts: Sequence[str],
    reference_logits: dict[int, torch.Tensor] | None = None,
) -> Agreement:
    """The accuracy guard: argmax agreement of the fast path against an fp32 standard-path model.

    Args:
        engine: the fast path (any precision).
        reference_model: an fp32 CLIPSegForImageSegmentation with the same weights.
        images: (H, W, 3) uint8 test images; both paths get the same preprocessed pixels.
        prompts: the prompt strings.
        reference_logits: a cache of the standard call's logits by image index, filled and reused
            (several paths compared on the same images and prompts pay for the standard call once).
    """
    cond = engine.embed_prompts(tuple(prompts))
    fr, diff, margins = [], 0.0, []
    cache = reference_logits if reference_logits is not None else {}
    for i, img in enumerate(images):
        px = engine.preprocess(check_rgb(img))
        fast = engine.logits(px, cond)
        if i not in cache:
            cache[i] = standard_logits(reference_model, engine.tokenizer, px, prompts)
        ref = cache[i].to(fast.device)
        fr.append(argmax_agreement(fast, ref))
        diff = max(diff, float((fast - ref).abs().max()))
        if ref.shape[0] > 1:
            top2 = ref.topk(2, dim=0).values  # (2, S, S)
            margins.append(float((top2[0] - top2[1]).median()))
    margin = float(np.median(margins)) if margins else float("nan")
    return Agreement(tuple(fr), diff, engine.precision_name, margin)


# --------------------------------------------------------------------------------------------------
# The segmenter
# --------------------------------------------------------------------------------------------------
class ClipSegSegmenter(Segmenter):
    """CLIPSeg backend: S_i = sigmoid(logits_i), I_c = C[argmax_i S_i] (Eq. vlm_costmap).

    Args:
        engine: the fast inference path.
        classes: initial classes with costs (ClassCost models or (name, cost) pairs).
        template: prompt template, e.g. "a photo of a {}".
        output_size_px: side of the per-class maps S_i (the decoder's output is resized to it).
        label: model description for `backend_name`, e.g. the model id or "random weights".
    """

    def __init__(
        self,
        engine: ClipSegEngine,
        classes: Any,
        template: str = "a photo of a {}",
        output_size_px: int = 352,
        label: str = DEFAULT_MODEL,
    ):
        super().__init__(PromptBank(classes, template, embed=engine.embed_prompts))
        if output_size_px < 1:
            raise ValueError(f"output_size_px: expected >= 1, got {output_size_px}")
        self.engine = engine
        self.output_size_px = int(output_size_px)
        self.backend_name = f"clipseg ({label}, {engine.path_name}, {engine.device.type})"

    def segment(self, rgb: NDArray[np.uint8], gt_classes: NDArray[np.integer] | None = None) -> SegResult:
        """Per-class sigmoid maps (C, s, s) and the cost image (H, W) for one camera frame."""
        import cv2
        import torch
        import torch.nn.functional as F

        from semnav.selection.costmap import cost_image

        rgb = check_rgb(rgb)
        ps = self._bank.current  # one snapshot for the whole frame
        self.engine.apply_threads()
        t0 = time.perf_counter()
        px = self.engine.preprocess(rgb)  # (1, 3, S, S)
        t1 = time.perf_counter()
        with torch.inference_mode():
            if self.engine.runner is None:
                acts = self.engine.encode_image(px)
                t2 = time.perf_counter()
                logits = self.engine.decode(acts, ps.embeddings)  # (C, S, S)
            else:  # one exported graph: no vision / decoder split
                logits = self.engine.logits(px, ps.embeddings)  # (C, S, S)
                t2 = float("nan")
            s = self.output_size_px
            if tuple(logits.shape[-2:]) != (s, s):
                logits = F.interpolate(logits[None], size=(s, s), mode="bilinear", align_corners=False)[0]
            probs = torch.sigmoid(logits.float()).cpu().numpy()  # (C, s, s)
        t3 = time.perf_counter()
        small = cost_image(probs, ps.cost_array)  # (s, s)
        h, w = rgb.shape[:2]
        cost = cv2.resize(small, (w, h), interpolation=cv2.INTER_NEAREST)  # (H, W), discrete costs
        t4 = time.perf_counter()
        timings = {
            "preprocess_ms": (t1 - t0) * 1e3,
            "model_ms": (t3 - t1) * 1e3,  # vision + decoder
            "costmap_ms": (t4 - t3) * 1e3,
        }
        if self.engine.runner is None:
            timings["vision_ms"] = (t2 - t1) * 1e3
            timings["decoder_ms"] = (t3 - t2) * 1e3
        return SegResult(probs, cost, ps.names, self.backend_name, ps.costs, ps.version, timings)


def engine_for_config(
    model: Any,
    tokenizer: Any,
    cfg: ClipSegConfig,
    preprocessor: Preprocessor,
    prompts: Sequence[str],
    *,
    keep_all: bool = False,
    model_label: str | None = None,
) -> Selection:
    """The engine of the path `cfg.backend` x `cfg.precision` names, chosen at start-up when either
    is "auto" (`clipseg_paths.select_path`: timed on `cfg.select_calls` calls, logits guarded by
    `cfg.max_rel_logit_diff`). `model` is an fp32 CLIPSegForImageSegmentation, used by the engine.

    With `cfg.path_cache` the ONNX export and the choice are kept in `cfg.path_cache_dir`
    (`clipseg_cache`): a later start with the same weights, config, CPU and packages reuses them.

    On CUDA, and for fp16, only torch runs (the precision rule of `select_dtype`). A path named
    exactly that cannot run here (its library missing) is an error, not a silent fallback.
    """
    from semnav.perception.clipseg_cache import PathCache
    from semnav.perception.clipseg_paths import (
        PathUnavailable,
        Selection,
        Trial,
        build_path,
        candidate_paths,
        cpu_info,
        select_path,
    )

    device = resolve_device(cfg.device)
    kw: dict[str, Any] = {
        "device": device,
        "preprocessor": preprocessor,
        "channels_last": cfg.channels_last,
        "threads": cfg.threads,
    }
    cpu = cpu_info()
    torch_only = not device.startswith("cpu") or cfg.precision == "fp16"
    if torch_only or (cfg.backend == "torch" and cfg.precision != "auto"):
        if cfg.backend not in ("auto", "torch"):
            raise ValueError(
                f"segmentation.clipseg.backend: {cfg.backend} runs on the CPU in fp32/bf16/int8; "
                f"got device {device}, precision {cfg.precision}"
            )
        engine = ClipSegEngine(model, tokenizer, precision=cfg.precision, **kw)
        return Selection(engine, [Trial(engine.path_name)], measured=False, cpu=cpu, source="configured")
    base = ClipSegEngine(model, tokenizer, precision="fp32", **kw)
    names = candidate_paths(cfg.backend, cfg.precision, "cpu")
    if not names:
        raise ValueError(
            f"segmentation.clipseg: no path is backend {cfg.backend} with precision {cfg.precision}"
        )
    cache = PathCache(cfg.path_cache_dir) if cfg.path_cache else None
    t0 = time.perf_counter()
    if len(names) == 1:
        try:
            engine = build_path(names[0], base, cpu=cpu, cache=cache)
        except PathUnavailable as exc:
            raise ValueError(
                f"segmentation.clipseg (backend {cfg.backend}, precision {cfg.precision}): {exc}"
            ) from exc
        sel = Selection(engine, [Trial(engine.path_name)], measured=False, cpu=cpu, source="configured")
        if cache is not None and not names[0].startswith("torch"):
            sel.export_from_cache = cache.stats.exports == 0 and cache.stats.quantisations == 0
        sel.seconds = time.perf_counter() - t0
        return sel
    try:
        sel = select_path(
            base,
            names,
            prompts,
            calls=cfg.select_calls,
            max_rel_logit_diff=cfg.max_rel_logit_diff,
            keep_all=keep_all,
            cpu=cpu,
            cache=cache,
            model_label=model_label,
        )
    except RuntimeError as exc:  # none of the allowed paths runs here (bf16 on an AVX2 CPU, say)
        _log().warning("no allowed CLIPSeg path runs here; using torch-fp32", reason=str(exc))
        sel = Selection(base, [Trial(base.path_name)], measured=False, cpu=cpu, source="fallback")
    sel.seconds = time.perf_counter() - t0
    return sel


#: Prompts of the start-up timing when the caller has none (the paper's classes).
SELECTION_PROMPTS = tuple(
    f"a photo of a {c}" for c in ("pavement", "grass", "tree", "wall", "stairs", "person", "hole", "sky")
)


def load_clipseg_engine(
    cfg: ClipSegConfig, prompts: Sequence[str] = SELECTION_PROMPTS
) -> tuple[ClipSegEngine, Path, Selection]:
    """Find and load the weights named by `cfg`, and wrap them in the engine of the chosen path.

    The weights are looked for before torch and transformers are imported, so that a missing model
    fails in well under a second with `WeightsNotFoundError`.
    """
    d = resolve_model_dir(cfg.model, cfg.cache_dir, allow_download=cfg.allow_download)
    import torch
    from transformers import AutoTokenizer, CLIPSegForImageSegmentation

    torch.set_num_threads(cfg.threads)  # the text encoder runs here, at start-up
    model = CLIPSegForImageSegmentation.from_pretrained(str(d), local_files_only=True)
    tokenizer = AutoTokenizer.from_pretrained(str(d), local_files_only=True)
    pre = Preprocessor.from_model_dir(d, cfg.input_size_px)
    label = cfg.model if Path(cfg.model).expanduser().resolve() == d.resolve() else f"{cfg.model} ({d})"
    sel = engine_for_config(model, tokenizer, cfg, pre, prompts, model_label=label)
    return sel.engine, d, sel


def load_clipseg_segmenter(cfg: SegmentationConfig) -> ClipSegSegmenter:
    """The `clipseg` backend from the `segmentation` config block."""
    prompts = [cfg.prompt_template.format(c.name) for c in cfg.classes]
    engine, d, sel = load_clipseg_engine(cfg.clipseg, prompts)
    seg = ClipSegSegmenter(
        engine, cfg.classes, cfg.prompt_template, cfg.clipseg.output_size_px, cfg.clipseg.model
    )
    _log().info(
        "clipseg loaded",
        model=cfg.clipseg.model,
        path=str(d),
        inference_path=engine.path_name,
        chosen=sel.source,
        choice_s=None if sel.seconds is None else round(sel.seconds, 1),
        cache=sel.cache_file,
        onnx_export_from_cache=sel.export_from_cache,
        trials=[t.describe() for t in sel.trials],
        cpu=sel.cpu.describe(),
        device=str(engine.device),
        classes=list(seg.class_names),
    )
    return seg
