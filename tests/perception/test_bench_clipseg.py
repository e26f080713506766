"""The `clipseg` bench case runs end to end (tiny geometry; the real one is `semnav bench`)."""

from __future__ import annotations

from semnav.bench import BenchContext, all_cases
from semnav.bench.cases_clipseg import measure, peak_rss_delta_mb, synthetic_frame
from semnav.config import load_config
from semnav.perception.clipseg import Preprocessor, engine_for_config
from semnav.perception.random_clipseg import build_random_clipseg, tiny_config


def test_registered() -> None:
    assert "clipseg" in {c.name for c in all_cases()}


def test_measure_reports_speed_memory_and_agreement() -> None:
    # torch paths only, to keep it short: the exported paths are tested in test_clipseg_paths.py
    cfg = load_config(None, ["segmentation.clipseg.backend=torch"])
    # what `semnav run` would have stored: its choice for this config (the tiny model, 64 px)
    seg = cfg.segmentation
    model, tok = build_random_clipseg(tiny_config(), seed=0)
    prompts = [seg.prompt_template.format(c.name) for c in seg.classes]
    stored = engine_for_config(model, tok, seg.clipseg, Preprocessor((64, 64)), prompts)
    out = measure(BenchContext(cfg=cfg, threads=1, quick=True), geometry="tiny")
    assert out["ms"] > 0 and out["baseline_ms"] > 0 and "fp32" in out["baseline"]
    assert "random weights" in out["notes"]
    assert "torch capability" in out["cpu"] and "avx2" in out["cpu"]
    by_path = out["ms_by_path"]
    assert out["chosen_path"] in by_path and abs(out["ms"] - by_path[out["chosen_path"]]) <= 0.05
    assert "torch-fp32" in by_path and all(v > 0 for v in by_path.values())
    # The torch fp32 path is the standard call reordered: equal to it; every path within the guard.
    assert out["argmax_agreement_by_path"]["torch-fp32"] == 1.0
    assert out["max_abs_logit_diff_by_path"]["torch-fp32"] < 1e-4
    # The reported agreement is the chosen path's, and far from chance (1 / the number of classes).
    assert out["argmax_agreement"] == out["argmax_agreement_by_path"][out["chosen_path"]] > 0.5
    assert "(chosen)" in out[f"path {out['chosen_path']}"] and "x the standard call" in out["path torch-fp32"]
    skipped = [k for k in out if k.startswith("path ") and out[k].startswith("skipped: ")]
    assert all(k.removeprefix("path ") not in by_path for k in skipped)
    assert out["peak_mem_mb"] >= 0 and out["baseline_peak_mem_mb"] >= 0
    assert {"preprocess_ms", "model_ms", "costmap_ms"} <= set(out["split_ms"])
    # where the path came from: torch paths need no export; nothing stored for the runtime's key yet
    assert out["onnx_export"] == "not used" and out["path_cache"].endswith("semnav/clipseg")
    assert out["runtime_choice"] == f"{stored.chosen} (from the path cache, measured {stored.measured_at})"


def test_peak_memory_sees_a_numpy_allocation() -> None:
    import numpy as np

    mb = peak_rss_delta_mb(lambda: np.ones(64 * 1024 * 1024 // 8).sum())
    assert 48 < mb < 200
    assert synthetic_frame().shape == (480, 640, 3)
