"""Regenerate the pinned reference outputs of the shipped checkpoints (run deliberately only).

    .venv/bin/python tests/models/make_reference.py [VARIANT ...]   (default: every shipped one)

Writes tests/models/data/<variant>_reference.npz: the inputs (one synthetic sample, fixed seed),
the K = 200 candidates for seed 0, and a digest of the weights they came from.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
ROOT = HERE.parent.parent
sys.path.insert(0, str(HERE))

from synthetic import DIMS, make_sample  # noqa: E402

from semnav.data.format import SampleDims  # noqa: E402
from semnav.models.inference import GeneratorSettings, NavaeGenerator  # noqa: E402

VARIANTS = ("campus", "basel", "nocol")


def reference_inputs() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    dims = SampleDims(**{**DIMS.__dict__, "n_points": 2560})
    s = make_sample(np.random.default_rng(1234), 0, dims)
    states = s["states"].copy()
    return s["clouds"], states, s["goal_polar"]


def weights_digest(path: Path) -> str:
    return hashlib.sha256((path / "weights.safetensors").read_bytes()).hexdigest()[:16]


def main(argv: list[str]) -> None:
    bad = sorted(set(argv) - set(VARIANTS))
    if bad:
        raise SystemExit(f"unknown variants {bad}; known: {', '.join(VARIANTS)}")
    clouds, states, goal = reference_inputs()
    (HERE / "data").mkdir(exist_ok=True)
    for v in argv or VARIANTS:
        ck = ROOT / "semnav" / "assets" / "navae" / v
        if not (ck / "weights.safetensors").exists():
            print(f"skip {v}: no checkpoint")
            continue
        gen = NavaeGenerator.from_checkpoint(ck, settings=GeneratorSettings(samples=200))
        c = gen(clouds, states, goal, seed=0)
        out = HERE / "data" / f"{v}_reference.npz"
        np.savez_compressed(
            out,
            trajectories_m=c.trajectories_m,
            feasible=c.feasible,
            iseg=c.iseg.astype(np.float32),
            weights_digest=np.array(weights_digest(ck)),
        )
        print(f"wrote {out} ({out.stat().st_size} bytes), {c.n_feasible} feasible")


if __name__ == "__main__":
    main(sys.argv[1:])
