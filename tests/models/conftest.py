from __future__ import annotations

import sys
from pathlib import Path

import pytest
import torch

sys.path.insert(0, str(Path(__file__).parent))

from synthetic import write_dataset

from semnav.models.navae import NavaeConfig
from semnav.models.pointnet import PointNetConfig

TINY_PN = PointNetConfig(local_dims=(8, 16), global_dims=(32,), head_dim=16)
TINY = NavaeConfig(feature_dim=32, latent_dim=16, decoder_hidden=32, map_channels=(4, 8, 8), pointnet=TINY_PN)


@pytest.fixture(autouse=True)
def _one_thread() -> None:
    torch.set_num_threads(1)


@pytest.fixture(scope="session")
def synth_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_dataset(tmp_path_factory.mktemp("synth"), n_samples=24, n_worlds=4, seed=0)


@pytest.fixture
def tiny_cfg() -> NavaeConfig:
    return TINY
