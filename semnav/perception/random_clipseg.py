"""CLIPSeg models with random weights and a locally built tokenizer: nothing is downloaded.

Two geometries:
* `rd64_refined_config()`: the architecture of CIDAS/clipseg-rd64-refined (ViT-B/16 vision tower,
  extract layers [3, 6, 9], reduce_dim 64, complex transposed convolution). Random weights cost the
  same compute as the real ones, so the bench uses this when the real weights are absent.
* `tiny_config()`: a few-thousand-parameter CLIPSeg for fast unit tests.

The tokenizer is transformers' own `CLIPTokenizer` (byte-level BPE) over a vocabulary of the 256
byte symbols with and without the end-of-word suffix and no merges, so any text tokenises (one token
per character). Real weights come with their real tokenizer; this one only has to produce valid ids.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from transformers import CLIPSegConfig, CLIPSegForImageSegmentation, CLIPTokenizer

BOS = "<|startoftext|>"
EOS = "<|endoftext|>"


def build_local_tokenizer() -> CLIPTokenizer:
    """A CLIP byte-level BPE tokenizer built in memory: 512 symbols, then BOS and EOS (= pad)."""
    from tokenizers.pre_tokenizers import ByteLevel
    from transformers import CLIPTokenizer

    alphabet = sorted(ByteLevel.alphabet())  # the 256 byte symbols of byte-level BPE
    vocab: dict[str, int] = {}
    for sym in alphabet:
        vocab[sym] = len(vocab)
    for sym in alphabet:
        vocab[sym + "</w>"] = len(vocab)
    vocab[BOS] = len(vocab)
    vocab[EOS] = len(vocab)
    return CLIPTokenizer(vocab=vocab, merges=[], model_max_length=77)


def _text_ids(tokenizer: Any) -> dict[str, int]:
    return {
        "bos_token_id": int(tokenizer.bos_token_id),
        "eos_token_id": int(tokenizer.eos_token_id),
        "pad_token_id": int(tokenizer.pad_token_id),
    }


def rd64_refined_config(tokenizer: Any | None = None) -> CLIPSegConfig:
    """The CIDAS/clipseg-rd64-refined geometry. CLIPSegConfig's default vision patch is 32; the real
    model uses 16 (4x the tokens), so it is set explicitly."""
    from transformers import CLIPSegConfig

    text: dict[str, Any] = {"vocab_size": 49408, "max_position_embeddings": 77}
    if tokenizer is not None:
        text.update(_text_ids(tokenizer))
    return CLIPSegConfig(
        text_config=text,
        vision_config={"patch_size": 16, "image_size": 224},
        projection_dim=512,
        extract_layers=[3, 6, 9],
        reduce_dim=64,
        decoder_num_attention_heads=4,
        decoder_intermediate_size=2048,
        conditional_layer=0,
        use_complex_transposed_convolution=True,
    )


def tiny_config(tokenizer: Any | None = None, patch_size: int = 16) -> CLIPSegConfig:
    """A CLIPSeg small enough for unit tests (well under a second to build and run)."""
    from transformers import CLIPSegConfig

    tok = tokenizer if tokenizer is not None else build_local_tokenizer()
    text = {
        "vocab_size": len(tok),
        "hidden_size": 32,
        "intermediate_size": 64,
        "num_hidden_layers": 2,
        "num_attention_heads": 2,
        "max_position_embeddings": 77,
        **_text_ids(tok),
    }
    vision = {
        "hidden_size": 32,
        "intermediate_size": 64,
        "num_hidden_layers": 4,
        "num_attention_heads": 2,
        "image_size": 64,
        "patch_size": patch_size,
    }
    return CLIPSegConfig(
        text_config=text,
        vision_config=vision,
        projection_dim=16,
        extract_layers=[1, 2],
        reduce_dim=16,
        decoder_num_attention_heads=2,
        decoder_intermediate_size=32,
        conditional_layer=0,
        use_complex_transposed_convolution=True,
    )


def build_random_clipseg(
    config: CLIPSegConfig | None = None, seed: int = 0
) -> tuple[CLIPSegForImageSegmentation, CLIPTokenizer]:
    """(model in eval mode, tokenizer) with seeded random weights; default geometry rd64-refined."""
    import torch
    from transformers import CLIPSegForImageSegmentation

    tok = build_local_tokenizer()
    cfg = config if config is not None else rd64_refined_config(tok)
    torch.manual_seed(seed)
    model = CLIPSegForImageSegmentation(cfg).eval()
    _unit_scale_decoder_init(model)
    return model, tok


def _unit_scale_decoder_init(model: CLIPSegForImageSegmentation) -> None:
    """Re-draw the decoder's FiLM, reduce and up-sampling weights with std 1/sqrt(fan_in).

    transformers' default init draws these with std 1, so each one multiplies the activation scale
    by about sqrt(fan_in) and random-weight logits reach ~10^3 with prompt-to-prompt differences
    of ~10^-1: a regime no trained model is in, where any rounding decides the argmax. Unit-scale
    weights keep activations O(1), like a trained network. Compute cost is unchanged.
    """
    import math

    import torch
    from torch import nn

    dec = model.decoder
    mods: list[nn.Module] = [dec.film_mul, dec.film_add, *dec.reduces, *dec.transposed_convolution.modules()]
    with torch.no_grad():
        for m in mods:
            if isinstance(m, nn.Linear | nn.Conv2d):
                fan_in = m.weight[0].numel()
            elif isinstance(m, nn.ConvTranspose2d):  # weight (in, out, k, k); stride = kernel here
                fan_in = m.weight.shape[0]
            else:
                continue
            m.weight.normal_(0.0, 1.0 / math.sqrt(fan_in))
            if m.bias is not None:
                m.bias.zero_()


def save_random_clipseg(directory: str | Path, config: CLIPSegConfig | None = None, seed: int = 0) -> Path:
    """Write a random CLIPSeg, its tokenizer and a preprocessor config as a loadable model directory."""
    import json

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    model, tok = build_random_clipseg(config, seed)
    model.save_pretrained(d)
    tok.save_pretrained(d)
    size = 352 if config is None else int(config.vision_config.image_size)
    (d / "preprocessor_config.json").write_text(
        json.dumps(
            {
                "image_processor_type": "ViTImageProcessor",
                "processor_class": "CLIPSegProcessor",
                "do_resize": True,
                "size": {"height": size, "width": size},
                "resample": 2,
                "do_rescale": True,
                "rescale_factor": 1 / 255,
                "do_normalize": True,
                "image_mean": [0.485, 0.456, 0.406],
                "image_std": [0.229, 0.224, 0.225],
            },
            indent=2,
        )
    )
    return d
