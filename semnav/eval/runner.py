"""`semnav eval`'s engine: episodes x seeds in worker processes, aggregation, table, JSON, report.

Jobs are (system, route, repeat); the episode seed is `seed * 10_000 + route * 100 + repeat`, the
same for every system, so systems meet the same odometry noise, people and segmentation noise.
Workers are spawned (`multiprocessing` "spawn": no forked torch state), or Ray actors on a cluster
(semnav.backends), with one torch thread each; one local worker runs in this process. Systems that resolve to the same configuration and candidate
source (`dwa` is the default planner, so it is `sem-navae` under another name) run once: an episode
is a function of its configuration and seed, so the other name's records are copies, marked
`same_as`.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from semnav.backends import Backend, map_unordered
from semnav.config.loader import with_overrides
from semnav.config.schema import RootConfig
from semnav.eval import STALL_S
from semnav.eval.episodes import EpisodeRecord, run_job
from semnav.eval.routes import Route
from semnav.eval.systems import System

# Aggregated columns: (JSON key, per-episode metric, how to reduce, table header, table scale).
METRIC_COLUMNS = (
    ("SR", "success", "all", "SR", 1.0),
    ("FD", "fd_m", "all", "FD (m)", 1.0),
    ("EPT", "ept", "all", "EPT %", 100.0),
    ("NTR", "ntr", "all", "NTR %", 100.0),
    ("T_ratio", "t_ratio", "success", "T_ratio", 1.0),
    ("RB", "recoveries", "all", "#RB", 1.0),
    ("collisions", "collisions", "all", "coll.", 1.0),
)


@dataclass(frozen=True)
class Job:
    system: str
    route_index: int
    repeat: int
    seed: int


def episode_seed(seed: int, route_index: int, repeat: int) -> int:
    return seed * 10_000 + route_index * 100 + repeat


def system_identity(system: System, cfg: RootConfig) -> tuple[str, str | None]:
    """What an episode of `system` depends on besides its route and seed. Under measured latencies
    (`latency.mode: measured`, wall time) an episode does not repeat: every system is its own."""
    resolved = system.config(cfg)
    if resolved.latency.mode != "configured":
        return system.name, "measured latencies"
    return resolved.model_dump_json(), system.source


def make_jobs(systems: Sequence[str], n_routes: int, episodes: int, seed: int) -> list[Job]:
    return [
        Job(s, r, k, episode_seed(seed, r, k))
        for r in range(n_routes)
        for k in range(episodes)
        for s in systems
    ]


# ---- workers --------------------------------------------------------------------------------------
_W: dict[str, Any] = {}


def _init_worker(
    cfg_json: str,
    systems: dict[str, System],
    routes: list[Route],
    timeout_s: float | None,
    log_level: str,
    stall_s: float | None = STALL_S,
) -> None:
    import torch

    from semnav.config.schema import LoggingConfig
    from semnav.log import configure_logging

    torch.set_num_threads(1)
    configure_logging(LoggingConfig(level=log_level))  # type: ignore[arg-type]
    _W.update(
        cfg=RootConfig.model_validate_json(cfg_json),
        systems=systems,
        routes=routes,
        timeout_s=timeout_s,
        stall_s=stall_s,
    )


def _run(job: Job) -> EpisodeRecord:
    route = _W["routes"][job.route_index]
    try:
        system = _W["systems"][job.system]
        return run_job(
            _W["cfg"],
            system,
            route,
            job.route_index,
            job.repeat,
            job.seed,
            _W["timeout_s"],
            stall_s=_W["stall_s"],
        )
    except Exception as exc:  # one broken episode must not lose the others; it is reported
        return EpisodeRecord(
            job.system,
            route.name,
            job.route_index,
            job.repeat,
            job.seed,
            {},
            "error",
            0.0,
            np.zeros((0, 3)),
            error=f"{type(exc).__name__}: {exc}",
        )


def worker_config(cfg: RootConfig) -> RootConfig:
    """One thread per worker for every torch user (the generator and CLIPSeg)."""
    return with_overrides(cfg, ["generator.threads=1", "segmentation.clipseg.threads=1"])


def job_sources(cfg: RootConfig, systems: Sequence[System], jobs: Sequence[Job]) -> list[int]:
    """For each job, the index of the job whose episode it is: itself, or the same route, repeat and
    seed of an earlier system with the same configuration and source (which is then not run again)."""
    first: dict[tuple[str, str | None], str] = {}
    alias = {s.name: first.setdefault(system_identity(s, cfg), s.name) for s in systems}
    where: dict[tuple[str, int, int, int], int] = {}
    for i, j in enumerate(jobs):
        where.setdefault((j.system, j.route_index, j.repeat, j.seed), i)
    return [
        where.get((alias.get(j.system, j.system), j.route_index, j.repeat, j.seed), i)
        for i, j in enumerate(jobs)
    ]


def run_jobs(
    cfg: RootConfig,
    systems: Sequence[System],
    routes: list[Route],
    jobs: Sequence[Job],
    workers: int = 1,
    timeout_s: float | None = None,
    progress: bool = True,
    log_level: str = "warning",
    on_record: Callable[[EpisodeRecord], None] | None = None,
    stall_s: float | None = STALL_S,
    backend: Backend | None = None,
    finished: Mapping[Job, EpisodeRecord] | None = None,
) -> list[EpisodeRecord]:
    """Run every job; records come back in job order. `backend` says where (semnav.backends; default:
    `workers` local processes). `on_record` sees every record as it comes in, copies included.
    `finished` holds records of jobs run before (`semnav eval --resume`): those jobs are not run
    again, their records and their copies are returned as given and not passed to `on_record`."""
    from tqdm import tqdm

    wcfg = worker_config(cfg)
    args = (wcfg.model_dump_json(), {s.name: s for s in systems}, routes, timeout_s, log_level, stall_s)
    finished = finished or {}
    copies: dict[int, list[int]] = {}
    run: list[tuple[int, Job]] = []
    resumed: list[int] = []
    for i, src in enumerate(job_sources(wcfg, systems, jobs)):
        if src != i:
            copies.setdefault(src, []).append(i)
        elif jobs[i] in finished:
            resumed.append(i)
        else:
            run.append((i, jobs[i]))
    bar = tqdm(total=len(jobs), desc="episodes", unit="ep", disable=not progress, file=sys.stderr)
    out: dict[int, EpisodeRecord] = {}

    def done(i: int, rec: EpisodeRecord, new: bool = True) -> None:
        for k in (i, *copies.get(i, ())):
            r = rec if k == i else _copy_of(rec, jobs[k].system)
            out[k] = r
            ok = r.metrics.get("success")
            bar.set_postfix_str(f"{r.system} {r.route}#{r.repeat}: {r.reason}{' ok' if ok else ''}")
            bar.update(1)
            if new and on_record is not None:
                on_record(r)

    for i in resumed:
        done(i, finished[jobs[i]], new=False)
    where = backend or Backend("local", workers)
    try:
        for i, rec in map_unordered(where, _init_worker, args, _indexed, run) if run else ():
            done(i, rec)
    finally:
        bar.close()
    return [out[i] for i in range(len(jobs))]


def _copy_of(rec: EpisodeRecord, system: str) -> EpisodeRecord:
    """`rec` under another system's name, sharing no array or dict with it."""
    return replace(
        rec,
        system=system,
        same_as=rec.system,
        metrics=dict(rec.metrics),
        path=rec.path.copy(),
        candidates_world=[c.copy() for c in rec.candidates_world],
        candidate_stamps=list(rec.candidate_stamps),
    )


def _indexed(item: tuple[int, Job]) -> tuple[int, EpisodeRecord]:
    return item[0], _run(item[1])


# ---- aggregation ----------------------------------------------------------------------------------
def _values(records: Iterable[EpisodeRecord], key: str, reduce: str) -> np.ndarray:
    rs = [r for r in records if r.error is None]
    if reduce == "success":
        rs = [r for r in rs if r.metrics["success"]]
    v = np.array([float(r.metrics[key]) for r in rs], dtype=np.float64)
    return v[np.isfinite(v)]


def aggregate(records: Sequence[EpisodeRecord], systems: Sequence[str]) -> dict[str, dict[str, Any]]:
    """Per system: mean and std of every column, plus episode, timeout and error counts."""
    out: dict[str, dict[str, Any]] = {}
    for s in systems:
        rs = [r for r in records if r.system == s]
        ok = [r for r in rs if r.error is None]
        row: dict[str, Any] = {"episodes": len(ok), "errors": len(rs) - len(ok)}
        for col, key, reduce, _, _ in METRIC_COLUMNS:
            v = _values(ok, key, reduce)
            row[col] = float(v.mean()) if v.size else math.nan
            row[col + "_std"] = float(v.std()) if v.size else math.nan
        row["timeouts"] = sum(bool(r.metrics["timeout"]) for r in ok)
        row["stalled"] = sum(bool(r.metrics.get("stalled", False)) for r in ok)
        # not in the paper's table: plan switches, EPT relative to the reference path's own
        for key in ("switches_per_100m", "reeval_switches_per_100m", "ept_rel"):
            v = np.array([float(r.metrics.get(key, math.nan)) for r in ok], dtype=np.float64)
            v = v[np.isfinite(v)]
            row[key] = float(v.mean()) if v.size else math.nan
        run = [r for r in ok if not r.same_as]  # a copy's wall time is its original's
        row["wall_s_mean"] = float(np.mean([r.wall_s for r in run])) if run else math.nan
        row["sim_s_mean"] = float(np.mean([r.metrics["time_s"] for r in ok])) if ok else math.nan
        out[s] = row
    return out


def summary_json(agg: dict[str, dict[str, Any]], profile: str, seed: int) -> dict[str, Any]:
    """The `--json` document: exactly the keys of issue 10 (NaN -> null)."""

    def num(x: float) -> float | None:
        return None if not math.isfinite(x) else round(float(x), 6)

    keys = ("SR", "FD", "EPT", "NTR", "T_ratio", "RB", "collisions")
    return {
        "systems": {
            name: {**{k: num(row[k]) for k in keys}, "episodes": int(row["episodes"])}
            for name, row in agg.items()
        },
        "profile": profile,
        "seed": int(seed),
    }


def format_table(agg: dict[str, dict[str, Any]], markdown: bool = False) -> str:
    """The paper's table, mean ± std per system (SR as a fraction, EPT and NTR in %)."""
    head = ["model", *[h for _, _, _, h, _ in METRIC_COLUMNS], "timeouts", "stalled", "episodes"]
    rows = []
    for name, r in agg.items():
        cells = [name]
        for col, _, _, _, scale in METRIC_COLUMNS:
            m, s = r[col], r[col + "_std"]
            cells.append("-" if not math.isfinite(m) else f"{m * scale:.2f} ± {s * scale:.2f}")
        cells += [
            str(r["timeouts"]),
            str(r.get("stalled", 0)),
            f"{r['episodes']}" + (f" (+{r['errors']} err)" if r["errors"] else ""),
        ]
        rows.append(cells)
    if markdown:
        lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        lines += ["| " + " | ".join(c) + " |" for c in rows]
        return "\n".join(lines)
    widths = [max(len(str(x[i])) for x in [head, *rows]) for i in range(len(head))]
    fmt = "  ".join(f"{{:<{w}}}" if i == 0 else f"{{:>{w}}}" for i, w in enumerate(widths))
    sep = "-" * (sum(widths) + 2 * (len(widths) - 1))
    return "\n".join([fmt.format(*head), sep, *[fmt.format(*c) for c in rows]])


def write_episodes(records: Sequence[EpisodeRecord], path: Path) -> Path:
    with path.open("w") as f:
        for r in records:
            f.write(json.dumps(r.row(), default=_jsonable) + "\n")
    return path


def _jsonable(x: Any) -> Any:
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")
