"""Candidate sources for the generator task: NaVAE (the paper) or a fixed arc fan (tests, `frame`)."""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from runtime.state import Observation
from semnav.config.schema import RootConfig


class CandidateSource(Protocol):
    name: str

    def __call__(self, obs: Observation, seed: int) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """(K, T, 2) trajectories in the base frame of `obs.pose`, and (K,) generator-side flags."""
        ...


class ArcSource:
    name = "arcs"

    def __init__(self, cfg: RootConfig):
        from semnav.selection.pipeline import default_candidates

        self.trajs = default_candidates(cfg)

    def __call__(self, obs: Observation, seed: int) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        return self.trajs, np.ones(len(self.trajs), dtype=bool)


class NavaeSource:
    """PointNet + NaVAE + the acceleration and I_seg filters (Sec. III-A.3)."""

    name = "navae"

    def __init__(self, cfg: RootConfig, device: str | None = None, generator: Any = None):
        from semnav.models.inference import load_generator

        # `generator`: an already built NavaeGenerator (benchmarks with random weights).
        self.gen = generator if generator is not None else load_generator(cfg, device)

    def __call__(self, obs: Observation, seed: int) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        assert obs.goal_polar is not None
        c = self.gen(obs.clouds, obs.states, np.asarray(obs.goal_polar, np.float32), seed=seed)
        return c.trajectories_m.astype(np.float64), c.feasible


def make_source(cfg: RootConfig, device: str | None = None) -> CandidateSource:
    if cfg.generator.kind == "arcs":
        return ArcSource(cfg)
    return NavaeSource(cfg, device)
