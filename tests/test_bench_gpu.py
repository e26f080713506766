"""The `gpu_pipeline` bench case: measured where a CUDA device is, skipped with its reason elsewhere."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from semnav.bench import BenchContext, all_cases, format_table, run_case
from semnav.cli import main
from semnav.config import load_config


def _case():  # type: ignore[no-untyped-def]
    return next(c for c in all_cases() if c.name == "gpu_pipeline")


@pytest.mark.skipif(torch.cuda.is_available(), reason="this host has a CUDA device: the case runs")
def test_without_a_gpu_the_case_is_skipped_with_its_reason(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    r = run_case(_case(), BenchContext(cfg=load_config(None, []), quick=True))
    assert r.skipped is not None and r.skipped.startswith("no CUDA device")
    assert r.to_json() == {"skipped": r.skipped, "baseline": r.baseline}
    line = next(x for x in format_table([r]).splitlines() if x.startswith("gpu_pipeline"))
    assert "skipped: no CUDA device" in line
    # The CLI prints that line and exits 0; the JSON holds the reason.
    out = tmp_path / "bench.json"
    assert main(["bench", "--only", "gpu_pipeline", "--quick", "--json", str(out)]) == 0
    assert "skipped: no CUDA device" in capsys.readouterr().out
    assert json.loads(out.read_text())["modules"]["gpu_pipeline"]["skipped"] == r.skipped


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")
def test_on_a_gpu_the_case_times_clipseg_and_navae() -> None:
    r = run_case(_case(), BenchContext(cfg=load_config(None, []), device="cuda", quick=True))
    assert r.skipped is None and r.ms > 0 and r.baseline_ms > 0
    assert r.extra["clipseg_ms"] > 0 and r.extra["navae_ms"] > 0 and r.extra["gpu"]
    assert r.extra["clipseg_path"] in ("torch-bf16", "torch-fp16")
