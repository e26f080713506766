"""The CLIPSeg path cache (`semnav.perception.clipseg_cache`): a second start-up reuses the ONNX
export and the choice, a changed key misses, a corrupt entry is logged and rebuilt (tiny model)."""

from __future__ import annotations

import copy
import json
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import torch
from structlog.testing import capture_logs

import semnav.perception.clipseg_cache as cache_mod
import semnav.perception.clipseg_paths as paths_mod
from semnav.config.schema import ClipSegConfig
from semnav.perception.clipseg import ClipSegEngine, Preprocessor, engine_for_config
from semnav.perception.clipseg_cache import PathCache, default_cache_dir
from semnav.perception.clipseg_paths import CpuInfo, Selection, select_path, unavailable_reason

from .conftest import CLASSES

PRE64 = Preprocessor((64, 64))
PROMPTS = [f"a photo of a {n}" for n, _ in CLASSES]
AVX2 = CpuInfo("test AVX2 CPU", 2, "AVX2", ("avx2",))
OTHER_CPU = CpuInfo("another AVX2 CPU", 4, "AVX2", ("avx2",))
TORCH = ["torch-int8", "torch-fp32"] if unavailable_reason("torch-int8") is None else ["torch-fp32"]
EXPORTED = ["onnxruntime-int8", "onnxruntime-fp32"]  # either winner needs the export


def _base(pair: tuple[Any, Any], threads: int = 1) -> ClipSegEngine:
    model, tok = pair
    return ClipSegEngine(copy.deepcopy(model), tok, precision="fp32", preprocessor=PRE64, threads=threads)


def _select(pair: tuple[Any, Any], cache: PathCache, names: list[str], **kw: Any) -> Selection:
    return select_path(
        _base(pair, kw.pop("threads", 1)),
        names,
        kw.pop("prompts", PROMPTS),
        calls=1,
        cpu=kw.pop("cpu", AVX2),
        cache=cache,
        **kw,
    )


@pytest.fixture
def no_export(monkeypatch: pytest.MonkeyPatch) -> None:
    """Exporting or quantising fails the test: what must come from the cache."""

    def fail(*a: Any, **k: Any) -> None:
        raise AssertionError("exported although the cache holds the graph")

    monkeypatch.setattr(paths_mod, "_export_onnx", fail)
    monkeypatch.setattr(paths_mod, "_quantise_onnx", fail)


def _built(monkeypatch: pytest.MonkeyPatch) -> list[str]:
    """The paths built from here on."""
    seen: list[str] = []
    real = paths_mod.build_path

    def spy(name: str, *a: Any, **k: Any) -> ClipSegEngine:
        seen.append(name)
        return real(name, *a, **k)

    monkeypatch.setattr(paths_mod, "build_path", spy)
    return seen


def test_the_default_folder_follows_xdg(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert default_cache_dir() == tmp_path / "semnav" / "clipseg"
    monkeypatch.delenv("XDG_CACHE_HOME")
    assert default_cache_dir() == Path.home() / ".cache" / "semnav" / "clipseg"


# ---- the choice (torch paths: no export, quick) ----------------------------------------------------
def test_a_second_selection_reuses_the_stored_choice(
    tiny_pair: tuple[Any, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    first_cache = PathCache(tmp_path)
    first = _select(tiny_pair, first_cache, TORCH)
    assert first.source == "measured" and first.cache_file is not None and Path(first.cache_file).is_file()
    assert first_cache.stats.selection_misses == 1 and first_cache.stats.stored == 1
    built = _built(monkeypatch)
    again = PathCache(tmp_path)  # a new start: nothing in memory
    second = _select(tiny_pair, again, TORCH)
    assert second.source == "cache" and second.from_cache and second.chosen == first.chosen
    assert again.stats.selection_hits == 1 and again.stats.selection_misses == 0
    assert built == [first.chosen]  # only the chosen path is built, nothing is timed again
    assert [t.name for t in second.trials] == [t.name for t in first.trials]
    assert [t.ms for t in second.trials] == [[round(v, 3) for v in t.ms] for t in first.trials]
    assert "from the cache" in second.describe() and second.measured_at == first.measured_at
    assert again.stats.reference_hits == 1  # torch fp32's logits read, not computed again


def test_the_stored_reference_spares_the_torch_fp32_call(
    tiny_pair: tuple[Any, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    names = [n for n in TORCH if n != "torch-fp32"] or pytest.skip("torch-int8 is not in this torch")
    monkeypatch.setattr(
        paths_mod, "fastest", lambda trials: next(t for t in trials if t.name != "torch-fp32")
    )
    first = _select(tiny_pair, PathCache(tmp_path / "int8"), [*names, "torch-fp32"])  # torch-int8 wins
    assert first.chosen == names[0]
    calls: list[str] = []
    real = ClipSegEngine.logits
    monkeypatch.setattr(
        ClipSegEngine, "logits", lambda self, *a: calls.append(self.path_name) or real(self, *a)
    )
    assert _select(tiny_pair, PathCache(tmp_path / "int8"), [*names, "torch-fp32"]).source == "cache"
    assert calls == [names[0]]  # the stored path's one check; no torch fp32 reference call


def test_a_corrupt_reference_is_computed_again(tiny_pair: tuple[Any, Any], tmp_path: Path) -> None:
    _select(tiny_pair, PathCache(tmp_path), TORCH)
    (npy,) = tmp_path.glob("selection-*.npy")
    npy.write_bytes(npy.read_bytes()[:-8])
    cache = PathCache(tmp_path)
    with capture_logs() as logs:
        sel = _select(tiny_pair, cache, TORCH)
    assert sel.source == "cache" and cache.stats.reference_hits == 0 and cache.stats.corrupt == 1
    assert [e["event"] for e in logs if e["log_level"] == "warning"] == [
        "clipseg path cache: corrupt entry, rebuilding"
    ]
    again = PathCache(tmp_path)
    assert _select(tiny_pair, again, TORCH).source == "cache" and again.stats.reference_hits == 1  # rewritten


@pytest.mark.parametrize(
    "change",
    ["cpu", "prompts", "threads", "calls", "candidates", "weights", "input size", "packages"],
)
def test_a_changed_key_misses(
    tiny_pair: tuple[Any, Any], tmp_path: Path, monkeypatch: pytest.MonkeyPatch, change: str
) -> None:
    _select(tiny_pair, PathCache(tmp_path), TORCH)
    pair, kw, names = tiny_pair, {}, TORCH
    if change == "cpu":
        kw["cpu"] = OTHER_CPU
    elif change == "prompts":
        kw["prompts"] = [*PROMPTS, "a photo of a sand"]
    elif change == "threads":
        kw["threads"] = 2
    elif change == "calls":
        kw["calls"] = 2
    elif change == "candidates":
        names = ["torch-bf16", *TORCH]
    elif change == "weights":
        model = copy.deepcopy(tiny_pair[0])
        with torch.no_grad():
            next(model.decoder.parameters()).add_(1e-3)
        pair = (model, tiny_pair[1])
    elif change == "packages":
        real = cache_mod.package_versions
        monkeypatch.setattr(cache_mod, "package_versions", lambda n: {**real(n), "torch": "0.0.0-other"})
    cache = PathCache(tmp_path)
    if change == "input size":
        base = ClipSegEngine(
            copy.deepcopy(pair[0]), pair[1], precision="fp32", preprocessor=Preprocessor((32, 32)), threads=1
        )
        sel = select_path(base, names, PROMPTS, calls=1, cpu=AVX2, cache=cache)
    else:
        calls = kw.pop("calls", 1)
        sel = select_path(
            _base(pair, kw.pop("threads", 1)),
            names,
            kw.pop("prompts", PROMPTS),
            calls=calls,
            cpu=kw.pop("cpu", AVX2),
            cache=cache,
        )
    assert sel.source == "measured" and cache.stats.selection_misses == 1 and cache.stats.selection_hits == 0
    assert len(list(tmp_path.glob("selection-*.json"))) == 2  # the old key's entry is left alone


@pytest.mark.parametrize("damage", ["garbage", "truncated", "empty", "other key"])
def test_a_corrupt_choice_is_logged_and_measured_again(
    tiny_pair: tuple[Any, Any], tmp_path: Path, damage: str
) -> None:
    first = _select(tiny_pair, PathCache(tmp_path), TORCH)
    f = Path(str(first.cache_file))
    text = f.read_text()
    f.write_text(
        {
            "garbage": "\x00\xff not json",
            "truncated": text[: len(text) // 2],
            "empty": "",
            "other key": json.dumps({**json.loads(text), "key": {"cpu": "elsewhere"}}),
        }[damage]
    )
    cache = PathCache(tmp_path)
    with capture_logs() as logs:
        sel = _select(tiny_pair, cache, TORCH)
    assert sel.source == "measured" and cache.stats.corrupt == 1
    warn = [e for e in logs if e["event"] == "clipseg path cache: corrupt entry, rebuilding"]
    assert len(warn) == 1 and warn[0]["log_level"] == "warning" and warn[0]["entry"] == str(f)
    assert json.loads(f.read_text())["chosen"] == sel.chosen  # rebuilt in place
    assert _select(tiny_pair, PathCache(tmp_path), TORCH).source == "cache"


def test_a_stored_choice_that_cannot_run_here_is_measured_again(
    tiny_pair: tuple[Any, Any], tmp_path: Path
) -> None:
    first = _select(tiny_pair, PathCache(tmp_path), TORCH)
    f = Path(str(first.cache_file))
    f.write_text(json.dumps({**json.loads(f.read_text()), "chosen": "torch-bf16"}))  # no bf16 on AVX2
    cache = PathCache(tmp_path)
    with capture_logs() as logs:
        sel = _select(tiny_pair, cache, TORCH)
    assert sel.source == "measured" and sel.chosen in TORCH
    assert [e["event"] for e in logs if e["log_level"] == "warning"] == [
        "clipseg path cache: cached choice rejected, measuring again"
    ]


def test_an_unwritable_cache_is_one_warning_not_a_failure(tiny_pair: tuple[Any, Any], tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    cache = PathCache(blocker / "cache")
    with capture_logs() as logs:
        sel = _select(tiny_pair, cache, TORCH)
    assert sel.source == "measured" and sel.cache_file is None and cache.stats.store_failures == 1
    assert [e["event"] for e in logs if e["log_level"] == "warning"] == [
        "clipseg path cache: cannot write, going on without it (segmentation.clipseg.path_cache_dir)"
    ]


def test_the_config_switches_the_cache_and_names_its_folder(
    tiny_pair: tuple[Any, Any], tmp_path: Path
) -> None:
    model, tok = tiny_pair
    on = ClipSegConfig(
        backend="torch", precision="auto", device="cpu", threads=1, path_cache_dir=str(tmp_path / "c")
    )
    assert engine_for_config(copy.deepcopy(model), tok, on, PRE64, PROMPTS).source == "measured"
    assert engine_for_config(copy.deepcopy(model), tok, on, PRE64, PROMPTS).source == "cache"
    assert len(list((tmp_path / "c").glob("selection-*.json"))) == 1
    off = on.model_copy(update={"path_cache": False, "path_cache_dir": str(tmp_path / "off")})
    assert engine_for_config(copy.deepcopy(model), tok, off, PRE64, PROMPTS).source == "measured"
    assert not (tmp_path / "off").exists()


# ---- the export (one ONNX export of the tiny model for the module) --------------------------------
needs_ort = pytest.mark.skipif(
    unavailable_reason("onnxruntime-int8") is not None, reason=str(unavailable_reason("onnxruntime-int8"))
)


@pytest.fixture(scope="module")
def exported_cache(
    tiny_pair: tuple[Any, Any], tmp_path_factory: pytest.TempPathFactory
) -> Iterator[tuple[Path, Selection, PathCache]]:
    """A cache folder after one start-up over two exported paths (the slow part: tens of seconds)."""
    if unavailable_reason("onnxruntime-int8") is not None:
        pytest.skip(str(unavailable_reason("onnxruntime-int8")))
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("path-cache")
    cache = PathCache(root)
    try:
        yield root, _select(tiny_pair, cache, EXPORTED), cache
    finally:
        torch.set_num_threads(n)


@pytest.fixture
def cache_copy(exported_cache: tuple[Path, Selection, PathCache], tmp_path: Path) -> Path:
    """A private copy of the populated cache folder (tests that damage it)."""
    return Path(shutil.copytree(exported_cache[0], tmp_path / "cache"))


@needs_ort
def test_the_first_start_exports_once_and_stores_both_graphs(
    exported_cache: tuple[Path, Selection, PathCache],
) -> None:
    root, sel, cache = exported_cache
    assert cache.stats.exports == 1 and cache.stats.quantisations == 1 and cache.stats.export_hits == 0
    assert sel.source == "measured" and sel.export_from_cache is False and sel.chosen in EXPORTED
    (entry,) = root.glob("export-*")
    assert {p.name for p in (entry / "fp32").iterdir()} >= {"clipseg.onnx", "manifest.json"}
    assert {p.name for p in (entry / "int8").iterdir()} == {"clipseg_int8.onnx", "manifest.json"}


@needs_ort
def test_a_second_start_exports_nothing(
    tiny_pair: tuple[Any, Any],
    cache_copy: Path,
    exported_cache: tuple[Path, Selection, PathCache],
    no_export: None,
) -> None:
    cache = PathCache(cache_copy)
    sel = _select(tiny_pair, cache, EXPORTED)
    assert sel.source == "cache" and sel.chosen == exported_cache[1].chosen and sel.export_from_cache is True
    assert cache.stats.exports == cache.stats.quantisations == 0 and cache.stats.export_hits == 1
    assert cache.stats.selection_hits == 1


@needs_ort
def test_another_cpu_measures_again_on_the_cached_export(
    tiny_pair: tuple[Any, Any], cache_copy: Path, no_export: None
) -> None:
    cache = PathCache(cache_copy)
    sel = _select(tiny_pair, cache, EXPORTED, cpu=OTHER_CPU)
    assert sel.source == "measured" and cache.stats.selection_misses == 1
    assert cache.stats.export_hits == 2 and sel.export_from_cache is True  # fp32 and int8, both read


@needs_ort
def test_a_corrupt_int8_graph_is_requantised_from_the_cached_export(
    tiny_pair: tuple[Any, Any], cache_copy: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(paths_mod, "_export_onnx", lambda *a: pytest.fail("the fp32 graph was intact"))
    (entry,) = cache_copy.glob("export-*")
    graph = entry / "int8" / "clipseg_int8.onnx"
    data = bytearray(graph.read_bytes())
    data[len(data) // 2] ^= 0xFF  # one flipped byte: same size, other hash
    graph.write_bytes(bytes(data))
    cache = PathCache(cache_copy)
    with capture_logs() as logs:
        sel = _select(tiny_pair, cache, ["onnxruntime-int8", "torch-fp32"], cpu=OTHER_CPU)
    warn = [e for e in logs if e["event"] == "clipseg path cache: corrupt entry, rebuilding"]
    assert len(warn) == 1 and "sha256" in warn[0]["reason"]
    assert cache.stats.corrupt == 1 and cache.stats.quantisations == 1 and cache.stats.exports == 0
    assert "onnxruntime-int8" in {t.name for t in sel.trials if t.reason is None}
    assert PathCache(cache_copy).artifact(cache.export_key(_base(tiny_pair)), "int8", "clipseg_int8.onnx")


@needs_ort
def test_a_truncated_fp32_graph_is_exported_again(
    tiny_pair: tuple[Any, Any], cache_copy: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    (entry,) = cache_copy.glob("export-*")
    shutil.rmtree(entry / "int8")  # the int8 graph is made from the fp32 one: both are needed
    data = next(
        p for p in (entry / "fp32").iterdir() if p.name != "manifest.json" and p.stat().st_size > 1000
    )
    data.write_bytes(data.read_bytes()[:100])
    cache = PathCache(cache_copy)
    with capture_logs() as logs:
        sel = _select(tiny_pair, cache, ["onnxruntime-int8", "torch-fp32"], cpu=OTHER_CPU)
    assert [e["event"] for e in logs if e["log_level"] == "warning"] == [
        "clipseg path cache: corrupt entry, rebuilding"
    ]
    assert cache.stats.exports == 1 and cache.stats.quantisations == 1 and cache.stats.corrupt == 1
    assert "onnxruntime-int8" in {t.name for t in sel.trials if t.reason is None}
