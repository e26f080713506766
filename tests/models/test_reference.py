"""Pinned outputs of the shipped checkpoints: a silent change of weights or code fails here.

Regenerate only deliberately: `.venv/bin/python tests/models/make_reference.py`.
"""

from pathlib import Path

import numpy as np
import pytest
import torch
from make_reference import ROOT, VARIANTS, reference_inputs, weights_digest

from semnav.config import load_config
from semnav.models.inference import GeneratorSettings, NavaeGenerator, load_generator

DATA = Path(__file__).parent / "data"


@pytest.mark.parametrize("variant", VARIANTS)
def test_shipped_checkpoint_matches_reference(variant: str) -> None:
    ck = ROOT / "semnav" / "assets" / "navae" / variant
    ref_path = DATA / f"{variant}_reference.npz"
    if not ck.exists() and not ref_path.exists():
        pytest.skip(f"variant {variant} is not shipped yet (neither {ck} nor its reference exists)")
    assert (ck / "weights.safetensors").exists(), f"shipped checkpoint {ck} is missing"
    assert ref_path.exists(), f"reference {ref_path} is missing (tests/models/make_reference.py)"
    ref = np.load(ref_path, allow_pickle=False)
    assert str(ref["weights_digest"]) == weights_digest(ck), (
        "weights changed; regenerate the reference deliberately"
    )
    torch.manual_seed(0)
    gen = NavaeGenerator.from_checkpoint(ck, settings=GeneratorSettings(samples=200))
    c = gen(*reference_inputs(), seed=0)
    np.testing.assert_allclose(c.iseg, ref["iseg"], atol=1e-4)
    np.testing.assert_allclose(c.trajectories_m, ref["trajectories_m"], atol=2e-3)
    assert (c.feasible == ref["feasible"]).mean() > 0.97  # flags of borderline candidates may flip


def test_default_config_loads_the_shipped_campus_checkpoint() -> None:
    cfg = load_config()
    gen = load_generator(cfg, device="cpu")
    assert gen.settings.samples == cfg.generator.samples
    assert Path(cfg.generator.checkpoint).name == "campus"
    # 25 MB budget per checkpoint
    size = (Path(cfg.generator.checkpoint) / "weights.safetensors").stat().st_size
    assert size < 25e6
