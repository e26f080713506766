"""Fixtures: a tiny CLIPSeg with random weights and a locally built tokenizer (no downloads)."""

from __future__ import annotations

import copy
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from semnav.perception.random_clipseg import build_random_clipseg, save_random_clipseg, tiny_config  # noqa: E402

CLASSES = [("pavement", 0.0), ("grass", 2.0), ("tree", 3.0), ("sky", 4.0)]


@pytest.fixture(autouse=True)
def _one_thread() -> Iterator[None]:
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(autouse=True)
def _private_path_cache(tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The CLIPSeg path cache's default folder in a private temporary place, never the user's."""
    xdg = tmp_path_factory.mktemp("xdg-cache")
    monkeypatch.setenv("XDG_CACHE_HOME", str(xdg))
    return xdg / "semnav" / "clipseg"


@pytest.fixture(scope="session")
def tiny_pair() -> tuple[Any, Any]:
    """(fp32 tiny CLIPSeg, tokenizer); copy the model before converting it."""
    return build_random_clipseg(tiny_config(), seed=0)


@pytest.fixture
def tiny_model(tiny_pair: tuple[Any, Any]) -> tuple[Any, Any]:
    model, tok = tiny_pair
    return copy.deepcopy(model), tok


@pytest.fixture(scope="session")
def tiny_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A complete local model directory: config, safetensors, tokenizer, preprocessor config."""
    return save_random_clipseg(tmp_path_factory.mktemp("clipseg") / "tiny", tiny_config(), seed=0)


@pytest.fixture
def frame() -> np.ndarray:
    """(48, 80, 3) uint8 test image: sky above, textured ground below, a box."""
    rng = np.random.default_rng(7)
    img = np.empty((48, 80, 3), np.uint8)
    img[:20] = (150, 185, 225)
    img[20:] = np.clip(rng.normal((84, 138, 56), 15, (28, 80, 3)), 0, 255).astype(np.uint8)
    img[25:40, 30:45] = (176, 112, 92)
    return img
