"""DDP through torchrun on the CPU: 2 processes, gloo backend."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from semnav.models.checkpoint import load_checkpoint


@pytest.mark.slow
def test_torchrun_two_process_gloo(synth_dir: Path, tmp_path: Path) -> None:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    base = [
        sys.executable,
        "-m",
        "torch.distributed.run",
        "--standalone",
        "--nproc-per-node",
        "2",
        "-m",
        "semnav",
        "train",
    ]
    common = [
        "--data",
        str(synth_dir),
        "--epochs",
        "2",
        "--batch-size",
        "4",
        "--max-steps",
        "2",
        "--device",
        "cpu",
        "--threads",
        "1",
    ]
    pn = tmp_path / "pn"
    r = subprocess.run(
        [*base, "pointnet", "--out", str(pn), *common], env=env, capture_output=True, text=True, timeout=240
    )
    assert r.returncode == 0, r.stderr[-2000:]
    nv = tmp_path / "nv"
    tiny = [
        "--set",
        "model.feature_dim=32",
        "--set",
        "model.latent_dim=16",
        "--set",
        "model.decoder_hidden=32",
    ]
    r = subprocess.run(
        [*base, "navae", "--out", str(nv), "--pointnet", str(pn / "best"), *common, *tiny],
        env=env,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    for run in (pn, nv):
        meta = json.loads((run / "last" / "meta.json").read_text())
        assert meta["world_size"] == 2
        log = (run / "log.jsonl").read_text().splitlines()
        assert len(log) == 2  # one line per epoch: only rank 0 writes
    assert load_checkpoint(nv / "best").navae is not None
