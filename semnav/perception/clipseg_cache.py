"""The on-disk cache of the CLIPSeg path choice: the ONNX export and the start-up selection.

Choosing a CLIPSeg path at start-up (`clipseg_paths.select_path`) exports the vision tower and
decoder to ONNX (331 s of a loaded 2-core EPYC for the real model), quantises it, and times every
candidate. Both results depend only on what is written in their keys, so they are kept on disk and
a later start with the same keys builds the chosen path from the cached file, checks its logits
against the stored torch fp32 logits of the selection frame, and starts in seconds.

Layout under the cache folder (`segmentation.clipseg.path_cache_dir`; default
`$XDG_CACHE_HOME/semnav/clipseg`, else `~/.cache/semnav/clipseg`):

    export-<key>/fp32/   clipseg.onnx, clipseg.onnx.data, manifest.json   (torch.onnx.export)
    export-<key>/int8/   clipseg_int8.onnx, manifest.json                 (onnxruntime quantiser)
    selection-<key>.json                                                  (the choice and its trials)
    selection-<key>.npy                         (torch fp32's logits on the selection frame, (P, S, S))

==============  ================================================================================
export key      the weights (sha256 over every tensor's name, dtype, shape and bytes), the model
                config, the input size, channels_last, `FORMAT`, and torch, onnx and onnxscript
                versions; the int8 artifact also records onnxruntime's (requantised when it changes)
selection key   the export key, the candidate paths, the prompts, `select_calls`, the tolerance,
                the CPU (model, usable cores, torch capability, ISA flags), the thread count, the
                device and torch, transformers, onnxruntime and openvino versions
==============  ================================================================================

An entry is valid only when its manifest parses, names the same key, and every file has the
recorded size and sha256; anything else (a truncated file, a flipped byte, unparsable JSON) is
logged, removed and rebuilt, never raised. Entries are written in a private folder and renamed into
place, so a crash or a second process never leaves a half-written entry that looks complete. A
cache folder that cannot be written is logged once and the start-up goes on without it. Only the
newest `KEEP_EXPORTS` export entries are kept (each is ~750 MB for the real model).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from semnav.log import get_logger

if TYPE_CHECKING:
    from semnav.perception.clipseg import ClipSegEngine
    from semnav.perception.clipseg_paths import CpuInfo

#: Bump when the exported graph (`clipseg_paths._Core`) or the entry layout changes.
FORMAT = 1
#: Export entries kept (newest used first); older ones are removed when a new one is stored.
KEEP_EXPORTS = 2
EXPORT_PACKAGES = ("torch", "onnx", "onnxscript")
QUANTISER_PACKAGES = ("onnxruntime",)
SELECTION_PACKAGES = ("torch", "transformers", "onnxruntime", "openvino")
MANIFEST = "manifest.json"


def _log() -> Any:
    return get_logger("perception.clipseg")


def default_cache_dir() -> Path:
    """`$XDG_CACHE_HOME/semnav/clipseg`, else `~/.cache/semnav/clipseg`."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "semnav" / "clipseg"


def package_versions(names: Iterable[str]) -> dict[str, str | None]:
    """Installed distribution versions (None: not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    out: dict[str, str | None] = {}
    for n in names:
        try:
            out[n] = version(n)
        except PackageNotFoundError:
            out[n] = None
    return out


def weights_digest(model: Any) -> str:
    """sha256 over every state_dict tensor's name, dtype, shape and bytes (the weights' identity)."""
    import torch

    h = hashlib.sha256()
    for name, t in sorted(model.state_dict().items()):
        t = t.detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy())  # the buffer, not a copy
    return h.hexdigest()


def digest(key: Mapping[str, Any]) -> str:
    """A short, stable name for a key (sha256 of its canonical JSON)."""
    return hashlib.sha256(json.dumps(key, sort_keys=True, default=str).encode()).hexdigest()[:20]


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        while chunk := f.read(1 << 22):
            h.update(chunk)
    return h.hexdigest()


class CorruptEntry(ValueError):
    """A cache entry that fails its check (the message says which part)."""


@dataclass
class CacheStats:
    """What the cache did, for the log, the tests and `semnav models info --select`."""

    export_hits: int = 0  # artifacts (fp32 graph, int8 graph) read from the cache
    exports: int = 0  # torch.onnx.export runs
    quantisations: int = 0  # onnxruntime quantize_dynamic runs
    selection_hits: int = 0
    selection_misses: int = 0
    reference_hits: int = 0  # torch fp32 reference logits read from the cache (not computed)
    corrupt: int = 0  # entries found corrupt, removed and rebuilt
    stored: int = 0  # entries written
    store_failures: int = 0  # entries that could not be written (the start-up went on)


class PathCache:
    """The cache folder; one instance per start-up (it memoises the weights' digest)."""

    def __init__(self, root: str | os.PathLike[str] | None = None):
        self.root = Path(root).expanduser() if root is not None else default_cache_dir()
        self.stats = CacheStats()
        self._digests: dict[int, tuple[Any, str]] = {}  # id(model) -> (model, digest)
        self._warned_write = False

    # ---- keys ------------------------------------------------------------------------------------
    def export_key(self, engine: ClipSegEngine) -> dict[str, Any]:
        """What makes an ONNX export of `engine` (a torch-fp32 engine) valid."""
        model = engine.model
        memo = self._digests.get(id(model))
        if memo is None or memo[0] is not model:
            t0 = time.perf_counter()
            memo = (model, weights_digest(model))
            self._digests[id(model)] = memo
            _log().debug("clipseg weights hashed", seconds=round(time.perf_counter() - t0, 2))
        return {
            "format": FORMAT,
            "weights_sha256": memo[1],
            "model_config_sha256": hashlib.sha256(model.config.to_json_string().encode()).hexdigest(),
            "input_hw": list(engine.preprocess.size_hw),
            "channels_last": bool(engine.channels_last),
            "packages": package_versions(EXPORT_PACKAGES),
        }

    def selection_key(
        self,
        engine: ClipSegEngine,
        candidates: Iterable[str],
        prompts: Iterable[str],
        calls: int,
        max_rel_logit_diff: float,
        cpu: CpuInfo,
    ) -> dict[str, Any]:
        """What makes a start-up choice valid: the export's key, what was compared, and the machine."""
        return {
            "export": digest(self.export_key(engine)),
            "candidates": list(candidates),
            "prompts": list(prompts),
            "calls": int(calls),
            "max_rel_logit_diff": float(max_rel_logit_diff),
            "cpu": {
                "model": cpu.model,
                "cores": cpu.cores,
                "torch_capability": cpu.torch_capability,
                "flags": list(cpu.flags),
            },
            "threads": engine.threads,
            "device": str(engine.device),
            "packages": package_versions(SELECTION_PACKAGES),
        }

    # ---- export artifacts ------------------------------------------------------------------------
    def _artifact_dir(self, export_key: Mapping[str, Any], artifact: str) -> Path:
        return self.root / f"export-{digest(export_key)}" / artifact

    def artifact(self, export_key: Mapping[str, Any], artifact: str, main: str) -> Path | None:
        """The cached file `main` of `artifact` ("fp32", "int8") when its entry checks out, else None
        (a corrupt entry is logged and removed)."""
        d = self._artifact_dir(export_key, artifact)
        if not d.exists():
            return None
        want = dict(export_key)
        if artifact == "int8":
            want["quantiser"] = package_versions(QUANTISER_PACKAGES)
        try:
            manifest = _read_manifest(d)
            if manifest.get("key") != json.loads(json.dumps(want, default=str)):
                # same export, another quantiser version: not corrupt, just stale
                _log().info("clipseg path cache: stale entry, rebuilding", entry=str(d))
                _remove(d)
                return None
            _check_files(d, manifest)
            if main not in manifest["files"]:
                raise CorruptEntry(f"{main} missing from the manifest")
        except CorruptEntry as exc:
            self._corrupt(d, exc)
            return None
        self.stats.export_hits += 1
        with contextlib.suppress(OSError):
            os.utime(d.parent)  # most recently used: kept by _prune
        return d / main

    def store_artifact(
        self, export_key: Mapping[str, Any], artifact: str, files: Iterable[Path], main: str
    ) -> Path | None:
        """Move `files` (one folder) into the cache as `artifact`; the cached `main`, or None when the
        cache cannot be written (the files are left where they are)."""
        files = list(files)
        key = dict(export_key)
        if artifact == "int8":
            key["quantiser"] = package_versions(QUANTISER_PACKAGES)
        dest = self._artifact_dir(export_key, artifact)

        def fill(tmp: Path) -> None:
            for f in files:
                shutil.copyfile(f, tmp / f.name)
            _write_manifest(tmp, key, [tmp / f.name for f in files])

        if not self._place(dest, fill):
            return None
        self._prune()
        return dest / main

    # ---- selections ------------------------------------------------------------------------------
    def _selection_file(self, key: Mapping[str, Any]) -> Path:
        return self.root / f"selection-{digest(key)}.json"

    def load_selection(self, key: Mapping[str, Any]) -> dict[str, Any] | None:
        """The stored choice for `key`, or None (missing; a corrupt or foreign file is logged and
        removed)."""
        path = self._selection_file(key)
        if not path.exists():
            self.stats.selection_misses += 1
            return None
        try:
            try:
                record = json.loads(path.read_text())
            except (OSError, UnicodeDecodeError, ValueError) as exc:
                raise CorruptEntry(f"unreadable: {type(exc).__name__}: {exc}") from exc
            if not isinstance(record, dict) or record.get("key") != json.loads(json.dumps(key, default=str)):
                raise CorruptEntry("its key differs from the file name's")
            if not isinstance(record.get("chosen"), str) or not isinstance(record.get("trials"), list):
                raise CorruptEntry("no chosen path or trials")
        except CorruptEntry as exc:
            self._corrupt(path, exc)
            self.stats.selection_misses += 1
            return None
        self.stats.selection_hits += 1
        record["file"] = str(path)
        return record

    def peek_selection(self, key: Mapping[str, Any]) -> dict[str, Any] | None:
        """The stored choice for `key` as it is on disk, without checks, counts or removal."""
        try:
            record = json.loads(self._selection_file(key).read_text())
        except (OSError, UnicodeDecodeError, ValueError):
            return None
        return record if isinstance(record, dict) else None

    def store_selection(
        self, key: Mapping[str, Any], record: Mapping[str, Any], reference: Any = None
    ) -> Path | None:
        """Write the choice (and the torch fp32 reference logits it was checked against, so that a
        later start checks the stored path without running torch fp32 once more)."""
        import numpy as np

        path = self._selection_file(key)
        body = {**record, "key": key}
        try:
            self.root.mkdir(parents=True, exist_ok=True)
            if reference is not None:
                ref = np.ascontiguousarray(reference, dtype=np.float32)
                npy = path.with_suffix(".npy")
                with tempfile.NamedTemporaryFile(
                    dir=self.root, prefix=".tmp-", suffix=".npy", delete=False
                ) as fb:
                    np.save(fb, ref, allow_pickle=False)
                os.replace(fb.name, npy)
                body["reference"] = {"file": npy.name, "sha256": _file_sha256(npy), "shape": list(ref.shape)}
            with tempfile.NamedTemporaryFile("w", dir=self.root, prefix=".tmp-", delete=False) as f:
                f.write(json.dumps(body, indent=2, default=str) + "\n")
            os.replace(f.name, path)
        except OSError as exc:
            self._write_failed(exc)
            return None
        self.stats.stored += 1
        return path

    def load_reference(self, record: Mapping[str, Any]) -> Any:
        """The stored torch fp32 reference logits (P, S, S) of a choice, or None (none stored; a
        corrupt file is logged and removed, and the reference is computed again)."""
        import numpy as np

        ref = record.get("reference")
        if not isinstance(ref, dict) or not isinstance(ref.get("file"), str):
            return None
        npy = self.root / Path(ref["file"]).name
        try:
            if not npy.exists() or _file_sha256(npy) != ref.get("sha256"):
                raise CorruptEntry("missing, or its sha256 differs from the record")
            arr = np.load(npy, allow_pickle=False)
            if list(arr.shape) != ref.get("shape"):
                raise CorruptEntry(f"shape {list(arr.shape)}, the record says {ref.get('shape')}")
        except (CorruptEntry, OSError, ValueError) as exc:
            self._corrupt(npy, exc if isinstance(exc, CorruptEntry) else CorruptEntry(str(exc)))
            return None
        self.stats.reference_hits += 1
        return arr

    def forget_selection(self, key: Mapping[str, Any], reason: str) -> None:
        """Drop a stored choice that did not hold up (its path no longer builds or agrees)."""
        path = self._selection_file(key)
        _log().warning(
            "clipseg path cache: cached choice rejected, measuring again", file=str(path), reason=reason
        )
        self.stats.corrupt += 1
        _remove(path)
        _remove(path.with_suffix(".npy"))

    def entries(self) -> list[dict[str, Any]]:
        """The stored choices (for `semnav models info`): file, chosen path, model, when, CPU."""
        out = []
        for p in sorted(self.root.glob("selection-*.json")) if self.root.is_dir() else []:
            try:
                r = json.loads(p.read_text())
                out.append(
                    {"file": str(p), **{k: r.get(k) for k in ("chosen", "model", "measured_at", "cpu")}}
                )
            except (OSError, ValueError):
                out.append({"file": str(p), "chosen": None})
        return out

    # ---- internals -------------------------------------------------------------------------------
    def _place(self, dest: Path, fill: Callable[[Path], None]) -> bool:
        try:
            dest.parent.mkdir(parents=True, exist_ok=True)
            tmp = Path(tempfile.mkdtemp(dir=dest.parent, prefix=".tmp-"))
            try:
                fill(tmp)
                if dest.exists():
                    _remove(dest)
                os.rename(tmp, dest)
            except BaseException:
                _remove(tmp)
                raise
        except OSError as exc:
            self._write_failed(exc)
            return False
        self.stats.stored += 1
        return True

    def _prune(self) -> None:
        entries = sorted(
            (p for p in self.root.glob("export-*") if p.is_dir()),
            key=lambda p: p.stat().st_mtime,
            reverse=True,
        )
        for old in entries[KEEP_EXPORTS:]:
            _log().info("clipseg path cache: removing an old export", entry=str(old))
            _remove(old)

    def _corrupt(self, path: Path, exc: Exception) -> None:
        self.stats.corrupt += 1
        _log().warning("clipseg path cache: corrupt entry, rebuilding", entry=str(path), reason=str(exc))
        _remove(path)

    def _write_failed(self, exc: OSError) -> None:
        self.stats.store_failures += 1
        if not self._warned_write:
            self._warned_write = True
            _log().warning(
                "clipseg path cache: cannot write, going on without it (segmentation.clipseg.path_cache_dir)",
                dir=str(self.root),
                error=f"{type(exc).__name__}: {exc}",
            )


def _write_manifest(d: Path, key: Mapping[str, Any], files: Iterable[Path]) -> None:
    manifest = {
        "key": key,
        "files": {f.name: {"size": f.stat().st_size, "sha256": _file_sha256(f)} for f in files},
        "written_at": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    (d / MANIFEST).write_text(json.dumps(manifest, indent=2, default=str) + "\n")


def _read_manifest(d: Path) -> dict[str, Any]:
    try:
        manifest = json.loads((d / MANIFEST).read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise CorruptEntry(f"manifest unreadable: {type(exc).__name__}: {exc}") from exc
    if not isinstance(manifest, dict) or not isinstance(manifest.get("files"), dict):
        raise CorruptEntry("manifest without a file list")
    return manifest


def _check_files(d: Path, manifest: Mapping[str, Any]) -> None:
    for name, want in manifest["files"].items():
        f = d / name
        try:
            size = f.stat().st_size
        except OSError as exc:
            raise CorruptEntry(f"{name}: {type(exc).__name__}") from exc
        if size != want.get("size"):
            raise CorruptEntry(f"{name}: {size} bytes, the manifest says {want.get('size')}")
        if _file_sha256(f) != want.get("sha256"):
            raise CorruptEntry(f"{name}: sha256 differs from the manifest")


def _remove(path: Path) -> None:
    with contextlib.suppress(OSError):
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            path.unlink()
