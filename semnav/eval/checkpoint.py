"""`semnav eval --out DIR`'s checkpoint: what identifies the run, and every episode as it finishes.

    DIR/checkpoint.json                  the run's identity (`run_identity`), written at the start
    DIR/episodes/SYSTEM_routeR_repK_seedS.npz   one finished episode (`save_record`)

`semnav eval --out DIR --resume` reads both back: it refuses when the identity differs from the
run asked for (`differences`), keeps the episodes that load and match their job
(`load_finished`) and runs the rest. An episode is a function of its configuration and seed, so
the resumed run's records are the uninterrupted run's. Copies of an identical system's episodes
(`same_as`, semnav.eval.runner) are not saved: the runner makes them again from the original.

Each file is written to a temporary name in the same folder, synced and renamed over its final
name (`os.replace`), so a killed run leaves whole files or none. Episodes are npz (the arrays)
with the scalar fields as one JSON string, read with `allow_pickle=False`: no pickle (the
style guide's data formats), and a damaged file is an error to report, never code to run.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import secrets
import zipfile
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from semnav.eval.episodes import EpisodeRecord
from semnav.eval.routes import Route
from semnav.eval.runner import Job, _jsonable

CHECKPOINT = "checkpoint.json"
EPISODES = "episodes"
FORMAT = 1  # of checkpoint.json and the episode files
_CANDIDATES = "candidates_world_"  # npz key prefix, one (K, T, 2) array per kept generator step
_NOT_COMPARED = ("commit",)  # a different commit is a warning only: the code may differ, the run not


def run_identity(
    worker_config_json: str,
    routes: Sequence[Route],
    systems: Sequence[str],
    episodes: int,
    seed: int,
    timeout_s: float | None,
    stall_s: float | None,
    commit: str,
) -> dict[str, Any]:
    """What checkpoint.json holds: everything an episode's record depends on, and the commit.

    `worker_config_json` is `worker_config(cfg).model_dump_json()`, stored as its SHA-256."""
    ident = {
        "format": FORMAT,
        "config_sha256": hashlib.sha256(worker_config_json.encode()).hexdigest(),
        "routes": [r.to_json() for r in routes],
        "systems": list(systems),
        "episodes": episodes,
        "seed": seed,
        "timeout_s": timeout_s,
        "stall_s": stall_s,
        "commit": commit,
    }
    return json.loads(json.dumps(ident))  # as it reads back: lists, not tuples


def write_checkpoint(out: Path, ident: dict[str, Any]) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    return _write_atomic(out / CHECKPOINT, (json.dumps(ident, indent=2) + "\n").encode())


def read_checkpoint(out: Path) -> dict[str, Any] | None:
    """The saved identity; None when there is none. Raises ValueError when it cannot be read."""
    path = out / CHECKPOINT
    if not path.exists():
        return None
    try:
        doc = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path} cannot be read: {exc}") from exc
    if not isinstance(doc, dict):
        raise ValueError(f"{path} is not a JSON object")
    return doc


def differences(saved: dict[str, Any], now: dict[str, Any]) -> list[tuple[str, str, str]]:
    """(field, saved, now) for every field of the identity that differs, commit included, each
    shown short; the caller decides what a difference means (`_NOT_COMPARED`: a warning)."""
    out = []
    for key in now:
        a, b = saved.get(key), now[key]
        if a != b:
            out.append((key, *_show(key, a, b)))
    return out


def blocking(diffs: Iterable[tuple[str, str, str]]) -> list[tuple[str, str, str]]:
    """The differences that make a saved run another run (all but the commit)."""
    return [d for d in diffs if d[0] not in _NOT_COMPARED]


def _show(key: str, a: Any, b: Any) -> tuple[str, str]:
    if key == "config_sha256":
        return str(a)[:12], str(b)[:12]
    if key == "systems" and isinstance(a, list):
        return ",".join(map(str, a)), ",".join(b)
    if key == "routes" and isinstance(a, list):
        if len(a) != len(b):
            return f"{len(a)} routes", f"{len(b)} routes"
        i = next(i for i, (x, y) in enumerate(zip(a, b, strict=True)) if x != y)
        return f"route {i} {_route(a[i])}", f"route {i} {_route(b[i])}"
    return json.dumps(a), json.dumps(b)


def _route(r: Any) -> str:
    if not isinstance(r, dict):
        return json.dumps(r)
    return f"{r.get('start')} -> {r.get('goal_xy')}, {r.get('reference_length_m')} m, world {r.get('world_seed')}"


# ---- episodes -------------------------------------------------------------------------------------
def episode_path(out: Path, job: Job) -> Path:
    return out / EPISODES / f"{job.system}_route{job.route_index}_rep{job.repeat}_seed{job.seed}.npz"


def save_record(out: Path, rec: EpisodeRecord) -> Path:
    """Write one finished episode atomically (see the module docstring)."""
    meta = {
        "format": FORMAT,
        "system": rec.system,
        "route": rec.route,
        "route_index": rec.route_index,
        "repeat": rec.repeat,
        "seed": rec.seed,
        "metrics": rec.metrics,
        "reason": rec.reason,
        "wall_s": rec.wall_s,
        "candidate_stamps": rec.candidate_stamps,
        "error": rec.error,
        "same_as": rec.same_as,
    }
    arrays = {"meta": np.array(json.dumps(meta, default=_jsonable)), "path": np.asarray(rec.path)}
    arrays |= {f"{_CANDIDATES}{i:03d}": np.asarray(c) for i, c in enumerate(rec.candidates_world)}
    buf = io.BytesIO()
    np.savez(buf, **arrays)  # type: ignore[arg-type]
    path = episode_path(out, Job(rec.system, rec.route_index, rec.repeat, rec.seed))
    path.parent.mkdir(parents=True, exist_ok=True)
    _write_atomic(path, buf.getvalue())
    return path


def load_record(path: Path) -> EpisodeRecord:
    """One saved episode. Raises ValueError when the file is damaged (truncated, not an npz, ...)."""
    try:
        with path.open("rb") as f, np.load(f, allow_pickle=False) as z:  # f closed if np.load raises
            meta = json.loads(str(z["meta"][()]))
            keys = sorted(k for k in z.files if k.startswith(_CANDIDATES))
            path_txy = np.asarray(z["path"], np.float64)
            cands = [np.asarray(z[k]) for k in keys]
        if meta.get("format") != FORMAT:
            raise ValueError(f"format {meta.get('format')!r}, not {FORMAT}")
        return EpisodeRecord(
            system=str(meta["system"]),
            route=str(meta["route"]),
            route_index=int(meta["route_index"]),
            repeat=int(meta["repeat"]),
            seed=int(meta["seed"]),
            metrics=dict(meta["metrics"]),
            reason=str(meta["reason"]),
            wall_s=float(meta["wall_s"]),
            path=path_txy,
            candidates_world=cands,
            candidate_stamps=[float(t) for t in meta["candidate_stamps"]],
            error=meta["error"],
            same_as=meta["same_as"],
        )
    except (OSError, EOFError, KeyError, TypeError, ValueError, zipfile.BadZipFile) as exc:
        raise ValueError(f"{type(exc).__name__}: {exc}") from exc


def load_finished(
    out: Path, jobs: Iterable[Job], routes: Sequence[Route]
) -> tuple[dict[Job, EpisodeRecord], list[str]]:
    """The saved records of `jobs` that load and belong to their job, and one line per file that
    does not, or whose episode failed (those jobs are run again)."""
    found: dict[Job, EpisodeRecord] = {}
    notes: list[str] = []
    for job in jobs:
        path = episode_path(out, job)
        if not path.exists():
            continue
        try:
            rec = load_record(path)
        except ValueError as exc:
            notes.append(f"{path} is damaged ({exc}): running it again")
            continue
        got = (rec.system, rec.route_index, rec.repeat, rec.seed, rec.route)
        if got != (job.system, job.route_index, job.repeat, job.seed, routes[job.route_index].name):
            notes.append(f"{path} holds another episode ({', '.join(map(str, got))}): running it again")
        elif rec.error is not None:
            notes.append(f"{path}: the episode failed ({rec.error}): running it again")
        else:
            found[job] = rec
    return found, notes


def clear_episodes(out: Path) -> int:
    """Remove the saved episodes (and temporary files) of an earlier run; how many episodes."""
    d = out / EPISODES
    if not d.is_dir():
        return 0
    for tmp in d.glob(".*.tmp"):
        tmp.unlink()
    n = 0
    for f in d.glob("*.npz"):
        f.unlink()
        n += 1
    return n


def _write_atomic(path: Path, data: bytes) -> Path:
    """`data` at `path`, whole or not at all: a temporary file beside it, synced, renamed over it."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    try:
        with tmp.open("xb") as f:  # created new, with the umask's permissions like the other outputs
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)  # gone after the rename; left only when writing failed
    return path
