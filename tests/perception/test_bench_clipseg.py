"""The `clipseg` bench case runs end to end (tiny geometry; the real one is `semnav bench`)."""

from __future__ import annotations

from semnav.bench import BenchContext, all_cases
from semnav.bench.cases_clipseg import measure, peak_rss_delta_mb, synthetic_frame
from semnav.config import RootConfig


def test_registered() -> None:
    assert "clipseg" in {c.name for c in all_cases()}


def test_measure_reports_speed_memory_and_agreement() -> None:
    out = measure(BenchContext(cfg=RootConfig(), threads=1, quick=True), geometry="tiny")
    assert out["ms"] > 0 and out["baseline_ms"] > 0 and "fp32" in out["baseline"]
    assert "random weights" in out["notes"]
    assert out["argmax_agreement_fp32_fast"] == 1.0 and out["max_abs_logit_diff_fp32_fast"] < 1e-4
    assert 0.0 <= out["argmax_agreement"] <= 1.0
    assert out["peak_mem_mb"] >= 0 and out["baseline_peak_mem_mb"] >= 0
    assert set(out["split_ms"]) == {"preprocess_ms", "vision_ms", "decoder_ms", "costmap_ms"}
    by_precision = out["vision_decoder_ms_by_precision"]
    assert "fp32" in by_precision and all(v > 0 for v in by_precision.values())
    assert ("bf16 autocast over fp32 weights" in by_precision) == out["cpu_bf16_native"]


def test_peak_memory_sees_a_numpy_allocation() -> None:
    import numpy as np

    mb = peak_rss_delta_mb(lambda: np.ones(64 * 1024 * 1024 // 8).sum())
    assert 48 < mb < 200
    assert synthetic_frame().shape == (480, 640, 3)
