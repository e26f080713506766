"""`semnav models fetch / info` without any network: offline refusal, local dirs, a faked hub."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import huggingface_hub
import pytest

from semnav.cli import main


def test_info_finds_a_local_directory(tiny_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["models", "info", "--model", str(tiny_dir)]) == 0
    out = capsys.readouterr().out
    assert f"found: {tiny_dir}" in out and "model.safetensors" in out
    assert "geometry: vision patch 16" in out and "complex transposed conv True" in out
    assert "cpu: " in out and "torch capability" in out and "avx2 " in out
    assert "torch-fp32         available" in out  # the floor runs everywhere
    assert "choice: the fastest allowed path within tolerance, timed at start-up" in out


def test_info_select_runs_the_start_up_choice(tiny_dir: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = [
        "models",
        "info",
        "--model",
        str(tiny_dir),
        "--select",
        "--set",
        "segmentation.clipseg.backend=torch",
    ]
    args += ["--set", "segmentation.clipseg.input_size_px=64", "--set", "segmentation.clipseg.threads=1"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "(not allowed by the config)" in out  # onnxruntime / openvino paths with backend torch
    assert "fastest within tolerance, measured at start-up" in out
    chosen = out.split("path: ", 1)[1].split()[0]
    assert chosen.startswith("torch-") and f"  {chosen}: " in out


def test_info_reports_missing_weights(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr("huggingface_hub.constants.HF_HUB_OFFLINE", True)
    assert main(["models", "info", "--cache-dir", str(tmp_path)]) == 1
    out = capsys.readouterr().out
    assert f"Hugging Face cache {tmp_path}" in out and "not found" in out and "semnav models fetch" in out


def test_fetch_refuses_when_offline(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr("huggingface_hub.constants.HF_HUB_OFFLINE", True)

    def boom(*a: Any, **k: Any) -> str:
        raise AssertionError("must not be called")

    monkeypatch.setattr(huggingface_hub, "snapshot_download", boom)
    assert main(["models", "fetch"]) == 2
    assert "HF_HUB_OFFLINE is set" in capsys.readouterr().err


def test_fetch_of_a_local_directory_has_nothing_to_do(
    tiny_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["models", "fetch", "--model", str(tiny_dir)]) == 0
    assert "nothing to fetch" in capsys.readouterr().out


def test_fetch_downloads_into_the_cache(
    tiny_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The hub is faked: snapshot_download copies the tiny model where the hub cache would put it."""
    monkeypatch.setattr("huggingface_hub.constants.HF_HUB_OFFLINE", False)
    calls: list[dict[str, Any]] = []

    def fake(repo_id: str, **kw: Any) -> str:
        calls.append(kw)
        dest = Path(kw["cache_dir"]) / "snap"
        if not dest.exists():
            shutil.copytree(tiny_dir, dest)
        return str(dest)

    monkeypatch.setattr(huggingface_hub, "snapshot_download", fake)
    assert main(["models", "fetch", "--model", "org/tiny", "--cache-dir", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert f"ok: {tmp_path / 'snap'}" in out and "segmentation.clipseg.cache_dir" in out
    assert calls[0]["allow_patterns"] == ["*.json", "*.txt", "*.safetensors"]


def test_fetch_reports_a_failed_download(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr("huggingface_hub.constants.HF_HUB_OFFLINE", False)

    def unreachable(*a: Any, **k: Any) -> str:
        raise OSError("network is unreachable")

    monkeypatch.setattr(huggingface_hub, "snapshot_download", unreachable)
    assert main(["models", "fetch", "--cache-dir", str(tmp_path)]) == 1
    assert (
        "could not download CIDAS/clipseg-rd64-refined: OSError: network is unreachable"
        in capsys.readouterr().err
    )


def test_info_select_says_whether_the_choice_came_from_the_path_cache(
    tiny_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["models", "info", "--model", str(tiny_dir), "--select"]
    for s in ("backend=torch", "input_size_px=64", "threads=1", f"path_cache_dir={tmp_path}"):
        args += ["--set", f"segmentation.clipseg.{s}"]
    assert main(args) == 0
    first = capsys.readouterr().out
    assert f"path cache: {tmp_path} (0 stored choices)" in first
    assert "measured at start-up" in first and f"cache: choice stored in {tmp_path}/selection-" in first
    assert main(args) == 0
    second = capsys.readouterr().out
    chosen = first.split("path: ", 1)[1].split()[0]
    assert f"path cache: {tmp_path} (1 stored choice)" in second and f"    {chosen} for {tiny_dir}" in second
    assert (
        f"path: {chosen} (fastest within tolerance, measured 20" in second
        and "from the cache; " in second
        and " s at this start-up)" in second
    )
    assert f"cache: choice read from {tmp_path}/selection-" in second
    assert "cpu: " in second and "avx2 " in second
