import json
from pathlib import Path

import numpy as np
import pytest
import torch

from semnav.models.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from semnav.models.inference import GeneratorSettings, NavaeGenerator
from semnav.models.navae import NaVAE, NavaeConfig
from semnav.models.pointnet import PointNet


def _inputs() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(1)
    clouds = rng.uniform(-5, 10, (3, 200, 4)).astype(np.float32)
    states = np.zeros((10, 4), np.float32)
    states[:, 2] = 1.0
    return clouds, states, np.array([12.0, 0.2], np.float32)


def _save(tmp_path: Path, cfg: NavaeConfig) -> Path:
    torch.manual_seed(3)
    return save_checkpoint(tmp_path / "ck", PointNet(cfg.pointnet), NaVAE(cfg), {"note": "test"})


def test_round_trip_identical_outputs_for_a_seed(tmp_path: Path, tiny_cfg: NavaeConfig) -> None:
    torch.manual_seed(3)
    pn, nv = PointNet(tiny_cfg.pointnet), NaVAE(tiny_cfg)
    save_checkpoint(tmp_path / "ck", pn, nv, {"note": "test"})
    settings = GeneratorSettings(samples=16)
    a = NavaeGenerator(pn, nv, settings)(*_inputs(), seed=7)
    ck = load_checkpoint(tmp_path / "ck", expected=tiny_cfg)
    assert ck.meta["note"] == "test" and ck.kind == "navae"
    b = NavaeGenerator.from_checkpoint(tmp_path / "ck", tiny_cfg, settings)(*_inputs(), seed=7)
    np.testing.assert_array_equal(a.trajectories_m, b.trajectories_m)
    np.testing.assert_array_equal(a.feasible, b.feasible)
    c = NavaeGenerator.from_checkpoint(tmp_path / "ck", tiny_cfg, settings)(*_inputs(), seed=8)
    assert not np.array_equal(a.trajectories_m, c.trajectories_m)


def test_config_mismatch_is_an_error(tmp_path: Path, tiny_cfg: NavaeConfig) -> None:
    d = _save(tmp_path, tiny_cfg)
    import dataclasses

    other = dataclasses.replace(tiny_cfg, latent_dim=tiny_cfg.latent_dim * 2, heatmap_sigma_px=3.0)
    with pytest.raises(CheckpointError) as e:
        load_checkpoint(d, expected=other)
    assert "latent_dim: checkpoint 16, config 32" in str(e.value)
    assert "heatmap_sigma_px" in str(e.value)


def test_tampered_weights_are_an_error(tmp_path: Path, tiny_cfg: NavaeConfig) -> None:
    d = _save(tmp_path, tiny_cfg)
    cfg = json.loads((d / "config.json").read_text())
    cfg["navae"]["decoder_hidden"] = 48  # config no longer fits the stored tensors
    (d / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(CheckpointError, match="do not fit the architecture"):
        load_checkpoint(d)


def test_missing_or_foreign_checkpoint(tmp_path: Path) -> None:
    with pytest.raises(CheckpointError, match="cannot read"):
        load_checkpoint(tmp_path / "nope")
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "config.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(CheckpointError, match="expected format"):
        load_checkpoint(tmp_path / "x")
