"""Tiny end-to-end trainings on the synthetic set: losses go down, the CLI trains, resumes,
checkpoints and evaluates."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from semnav.cli import main
from semnav.models.checkpoint import load_checkpoint
from semnav.models.heatmap import MapGeometry
from semnav.models.losses import LossWeights
from semnav.models.navae import NaVAE, NavaeConfig
from semnav.models.pointnet import PointNet
from semnav.sim.classes import SimClass
from semnav.train.data import build_navae_tensors, load_arrays, precompute_lidar
from semnav.train.navae import NavaeLoss
from semnav.train.pointnet import PointNetLoss

TINY_SETS = [
    "--set",
    "model.feature_dim=32",
    "--set",
    "model.latent_dim=16",
    "--set",
    "model.decoder_hidden=32",
]


def _class_flags() -> tuple[np.ndarray, np.ndarray]:
    strict = np.zeros(len(SimClass), bool)
    strict[SimClass.WALL] = True
    preferred = np.zeros(len(SimClass), bool)
    preferred[SimClass.PAVEMENT] = True
    return strict, preferred


def test_pointnet_loss_decreases(synth_dir: Path, tiny_cfg: NavaeConfig) -> None:
    torch.manual_seed(0)
    a = load_arrays(synth_dir, ("clouds", "cloud_labels", "cloud_label_mask"), 8)
    pts = torch.from_numpy(a["clouds"][:, -1])
    labels = torch.from_numpy(1 - a["cloud_labels"][:, -1].astype(np.int64))
    mask = torch.from_numpy(a["cloud_label_mask"][:, -1])
    module = PointNetLoss(PointNet(tiny_cfg.pointnet), (1.0, 3.0))
    opt = torch.optim.AdamW(module.parameters(), lr=1e-2)
    losses = []
    for _ in range(30):
        loss = module(pts, labels, mask)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.5 * losses[0]


def test_navae_loss_decreases(synth_dir: Path, tiny_cfg: NavaeConfig) -> None:
    torch.manual_seed(0)
    pn = PointNet(tiny_cfg.pointnet)
    feats, iseg = precompute_lidar(synth_dir, pn, tiny_cfg.geometry, 5.0, None, 8)
    a = load_arrays(synth_dir, ("states", "goal_polar", "futures", "future_mask", "semmap_classes"), 8)
    strict, preferred = _class_flags()
    data = build_navae_tensors(a, feats, iseg, strict, preferred, 0.25, 2.0)
    module = NavaeLoss(NaVAE(tiny_cfg), LossWeights(beta=0.1), MapGeometry(18.0, 0.2, -1.0, -9.0))
    opt = torch.optim.AdamW(module.parameters(), lr=3e-3)
    batch = data.batch(np.arange(8))
    losses = []
    for _ in range(40):
        total, _ = module(batch)
        opt.zero_grad()
        total.backward()
        opt.step()
        losses.append(float(total.detach()))
    assert np.isfinite(losses).all()
    assert np.mean(losses[-5:]) < 0.8 * np.mean(losses[:5])


def test_cli_train_resume_evaluate(synth_dir: Path, tmp_path: Path) -> None:
    pn_run = tmp_path / "pn"
    common = ["--data", str(synth_dir), "--batch-size", "4", "--max-steps", "2", "--device", "cpu"]
    assert main(["train", "pointnet", "--out", str(pn_run), "--epochs", "1", *common]) == 0
    assert main(["train", "pointnet", "--out", str(pn_run), "--epochs", "2", "--resume", *common]) == 0
    log = [json.loads(x) for x in (pn_run / "log.jsonl").read_text().splitlines()]
    assert [r["epoch"] for r in log] == [1, 2]  # resumed at epoch 2, not restarted
    assert "val_miou" in log[-1]
    assert load_checkpoint(pn_run / "best").kind == "pointnet"

    nv_run = tmp_path / "nv"
    args = [
        "train",
        "navae",
        "--out",
        str(nv_run),
        "--pointnet",
        str(pn_run / "best"),
        "--epochs",
        "2",
        *common,
    ]
    assert main([*args, *TINY_SETS, "--set", "training.loss=musevae"]) == 0
    meta = json.loads((nv_run / "best" / "meta.json").read_text())
    assert meta["loss"] == "musevae" and meta["kind"] == "navae"
    log = [json.loads(x) for x in (nv_run / "log.jsonl").read_text().splitlines()]
    assert len(log) == 2 and {"val_minade", "val_ntr", "train_kl", "train_col"} <= set(log[-1])

    out = tmp_path / "eval.json"
    rc = main(
        [
            "evaluate",
            "generator",
            "--checkpoint",
            str(nv_run / "best"),
            "--data",
            str(synth_dir),
            "--json",
            str(out),
            "--samples",
            "16",
            "--max-samples",
            "4",
            *TINY_SETS,
        ]
    )
    assert rc == 0
    res = json.loads(out.read_text())
    for k in ("ntr_pct", "min_ade_m", "min_fde_m", "coverage", "diversity_m", "feasible_frac"):
        assert np.isfinite(res[k]), k
    assert res["n_samples"] == 4 and res["k"] == 16
    assert 0.0 <= res["coverage"] <= 1.0 and 0.0 <= res["feasible_frac"] <= 1.0


def test_cli_navae_rejects_mismatched_pointnet(synth_dir: Path, tmp_path: Path) -> None:
    (tmp_path / "nope").mkdir()
    with pytest.raises(Exception, match="cannot read the checkpoint config"):
        main(
            [
                "train",
                "navae",
                "--data",
                str(synth_dir),
                "--out",
                str(tmp_path / "x"),
                "--pointnet",
                str(tmp_path / "nope"),
            ]
        )


def test_cli_evaluate_arc_baseline_and_png(synth_dir: Path, tmp_path: Path) -> None:
    out, png = tmp_path / "arcs.json", tmp_path / "arcs.png"
    args = ["evaluate", "generator", "--data", str(synth_dir), "--max-samples", "3"]
    assert main([*args, "--baseline", "arcs", "--json", str(out), "--png", str(png), "--samples", "30"]) == 0
    res = json.loads(out.read_text())
    assert res["baseline"] == "arcs" and res["checkpoint"] is None and res["k"] == 30
    assert res["feasible_frac"] == 1.0 and np.isfinite(res["min_ade_m"]) and res["min_ade_m"] > 0
    assert png.stat().st_size > 1000
    # exactly one candidate source
    assert main(args) == 2
    assert main([*args, "--baseline", "arcs", "--checkpoint", str(tmp_path)]) == 2
