"""`semnav eval`: closed-loop evaluation of the systems on held-out routes (the paper's tables),
and `semnav eval prompts`: the prompt-variation experiment (Fig. 5)."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from collections.abc import Sequence
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

from semnav.cli.common import add_backend_args, add_config_args, backend_from_args, config_from_args
from semnav.eval import STALL_S

if TYPE_CHECKING:
    from semnav.config.schema import RootConfig
    from semnav.eval.episodes import EpisodeRecord
    from semnav.eval.routes import Route
    from semnav.eval.runner import Job
    from semnav.eval.systems import System

REPO_ROOT = Path(__file__).resolve().parents[2]


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "eval",
        help="closed-loop evaluation: systems x routes x repeats, the paper's table (or: eval prompts)",
        description="Run every system on held-out routes under the simulated clock and print the "
        "paper's table (SR, FD, EPT, NTR, T_ratio, #RB, mean ± std; docs/METRICS.md). "
        "'eval prompts' runs the prompt-variation experiment (grass cost, the sand class) instead.",
    )
    add_config_args(p)
    p.add_argument("experiment", nargs="?", choices=["table", "prompts"], default="table")
    p.add_argument("--systems", default=None, help="comma-separated systems (default: all)")
    p.add_argument("--episodes", type=int, default=6, help="repeats per route (default 6)")
    p.add_argument("--routes", type=int, default=5, help="routes (default 5)")
    p.add_argument("--profile", default="unseen", help="world profile (default unseen)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", type=Path, default=None, metavar="PATH", help="write the summary JSON here")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="report, plots, per-episode JSONL; also DIR/checkpoint.json (what identifies the run) and "
        "every episode as it finishes (DIR/episodes/), for --resume. Without --resume, episodes of an "
        "earlier run in DIR are removed first: the run starts afresh",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="with --out DIR: continue the run saved there, running only the episodes it lacks (refused, "
        "exit 2, when its configuration, routes, systems, episodes, seed, --timeout or --stall-s differ; "
        "nothing saved: starts fresh). The report is the uninterrupted run's",
    )
    add_backend_args(p, "episodes")
    p.add_argument(
        "--route-length",
        type=float,
        nargs=2,
        default=(120.0, 240.0),
        metavar=("MIN", "MAX"),
        help="reference route length range [m] (default 120 240)",
    )
    p.add_argument(
        "--route-set",
        choices=["default", "walkway"],
        default="default",
        help="default: the protocol's routes; walkway: only routes whose reference path is at least 90 %% "
        "on preferred cells (EPT also reported relative to the reference's own)",
    )
    p.add_argument("--world-size", type=float, default=None, metavar="M", help="override the world side [m]")
    p.add_argument(
        "--timeout",
        type=float,
        default=None,
        metavar="S",
        help="episode time limit [sim s] (default: 4x the reference time, at least 60 s)",
    )
    p.add_argument(
        "--stall-s",
        type=float,
        default=STALL_S,
        metavar="S",
        help=f"end an episode ('stalled', scored like a timeout) once the robot has stayed within 2 m "
        f"of where it stood this long before [sim s] (default {STALL_S:g}; 0: never)",
    )
    p.add_argument("--no-plots", action="store_true", help="skip the pictures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--list", action="store_true", help="list the systems and exit")
    p.set_defaults(func=run)


def _commit() -> str:
    """The checked-out commit, "+dirty" when tracked files differ from it ("?" outside git).

    Taken when the run starts: the workers run the code of that moment, whatever is committed
    while they work.
    """

    def git(*a: str) -> str:
        return subprocess.run(
            ["git", *a], cwd=REPO_ROOT, capture_output=True, text=True, timeout=5
        ).stdout.strip()

    try:
        head = git("rev-parse", "--short", "HEAD")
        return (head + ("+dirty" if git("status", "--porcelain", "--untracked-files=no") else "")) or "?"
    except (OSError, subprocess.SubprocessError):
        return "?"


def _open_checkpoint(
    args: argparse.Namespace,
    cfg: RootConfig,
    systems: Sequence[System],
    routes: Sequence[Route],
    jobs: Sequence[Job],
    commit: str,
) -> tuple[dict[Job, EpisodeRecord], str] | None:
    """Set up --out DIR's checkpoint for this run (semnav.eval.checkpoint). With --resume and a
    matching DIR/checkpoint.json: the saved records of the jobs and the commit for the report; else
    DIR/episodes is cleared, checkpoint.json written, and there are no records. None (after a line
    per reason on stderr) when --resume must refuse."""
    from semnav.eval.checkpoint import (
        CHECKPOINT,
        EPISODES,
        blocking,
        clear_episodes,
        differences,
        load_finished,
        read_checkpoint,
        run_identity,
        write_checkpoint,
    )
    from semnav.eval.runner import job_sources, worker_config

    out: Path = args.out
    wcfg = worker_config(cfg)
    ident = run_identity(
        wcfg.model_dump_json(), routes, [s.name for s in systems], args.episodes, args.seed,
        args.timeout, args.stall_s, commit,
    )  # fmt: skip
    saved = None
    if args.resume:
        try:
            saved = read_checkpoint(out)
        except ValueError as exc:
            print(f"eval: --resume: {exc}", file=sys.stderr)
            return None
        if saved is None:
            print(
                f"eval: --resume: nothing to resume in {out} (no {CHECKPOINT}); starting fresh",
                file=sys.stderr,
            )
    if saved is None:
        removed = clear_episodes(out)
        if removed:
            print(
                f"eval: removed {removed} saved episodes of an earlier run from {out / EPISODES} "
                "(--resume would have continued it)",
                file=sys.stderr,
            )
        write_checkpoint(out, ident)
        return {}, commit
    diffs = differences(saved, ident)
    refuse = blocking(diffs)
    for d in diffs:
        print(
            f"eval: --resume: {'' if d in refuse else 'warning: '}{d[0]} differs (saved {d[1]}, now {d[2]})",
            file=sys.stderr,
        )
    if refuse:
        print(
            f"eval: --resume: {out} holds another evaluation; leave out --resume to start afresh there "
            "(its episodes are removed) or choose another --out",
            file=sys.stderr,
        )
        return None
    src = job_sources(wcfg, systems, jobs)  # copies of an identical system's episodes are not saved
    finished, notes = load_finished(out, [j for i, j in enumerate(jobs) if src[i] == i], routes)
    for note in notes:
        print(f"eval: --resume: {note}", file=sys.stderr)
    n = sum(jobs[k] in finished for k in src)
    print(f"eval: resumed {n} of {len(jobs)} episodes from {out}", file=sys.stderr)
    if saved.get("commit") != commit and finished:
        commit = f"{commit} (resumed episodes: {saved.get('commit')})"
    return finished, commit


def _save(out: Path, rec: EpisodeRecord) -> None:
    """Save a finished episode for --resume; a copy (`same_as`) is made again from its original."""
    from semnav.eval.checkpoint import save_record

    if rec.same_as is not None:
        return
    try:
        save_record(out, rec)
    except OSError as exc:  # the run goes on; only a --resume of it would run this episode again
        print(f"eval: could not save {rec.system} {rec.route}#{rec.repeat}: {exc}", file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    from semnav.eval.systems import SYSTEMS, missing_checkpoint, parse_systems

    if args.list:
        for s in SYSTEMS.values():
            print(f"{s.name:<18} {s.doc}  {' '.join(s.overrides)}")
        return 0
    if args.episodes < 1 or args.routes < 1:
        print("eval: --episodes and --routes must be >= 1", file=sys.stderr)
        return 2
    if args.resume and (args.out is None or args.experiment == "prompts"):
        print(
            "eval: --resume continues the table run saved in --out DIR: give --out"
            if args.out is None
            else "eval: --resume is for the table experiment, not 'eval prompts'",
            file=sys.stderr,
        )
        return 2
    backend = backend_from_args(args, "eval")
    if backend is None:
        return 2
    cfg = config_from_args(args)
    commit = _commit()
    if args.experiment == "prompts":
        from semnav.eval.prompts import run_prompts

        return run_prompts(cfg, args, commit, backend)
    try:
        systems = parse_systems(args.systems)
        cfg.sim.world_profile(args.profile)
    except ValueError as exc:
        print(f"eval: {exc}", file=sys.stderr)
        return 2
    missing = {s.name: m for s in systems if (m := missing_checkpoint(s, s.config(cfg), REPO_ROOT))}
    if missing:
        for name, path in missing.items():
            print(
                f"eval: system {name} needs the generator checkpoint {path}, which is missing "
                "(train it, or --set generator.kind=arcs)",
                file=sys.stderr,
            )
        return 2
    from semnav.eval.report import write_outputs
    from semnav.eval.routes import make_routes
    from semnav.eval.runner import aggregate, format_table, make_jobs, run_jobs, summary_json

    routes = make_routes(
        cfg, args.routes, args.profile, args.seed, tuple(args.route_length), args.world_size,
        route_set=args.route_set,
    )  # fmt: skip
    jobs = make_jobs([s.name for s in systems], len(routes), args.episodes, args.seed)
    print(
        f"eval: {len(systems)} systems x {len(routes)} routes x {args.episodes} repeats = {len(jobs)} "
        f"episodes on {backend.describe()}; routes "
        + ", ".join(
            f"{r.reference_length_m:.0f} m"
            + (f" ({r.reference_ept:.0%} preferred)" if args.route_set != "default" else "")
            for r in routes
        ),
        file=sys.stderr,
    )
    finished: dict[Job, EpisodeRecord] = {}
    if args.out is not None:
        opened = _open_checkpoint(args, cfg, systems, routes, jobs, commit)
        if opened is None:
            return 2
        finished, commit = opened
    records = run_jobs(
        cfg,
        systems,
        routes,
        jobs,
        timeout_s=args.timeout,
        progress=not args.no_progress,
        stall_s=args.stall_s,
        backend=backend,
        on_record=None if args.out is None else partial(_save, args.out),
        finished=finished,
    )
    agg = aggregate(records, [s.name for s in systems])
    summary = summary_json(agg, args.profile, args.seed)
    print(format_table(agg))
    for name, row in agg.items():  # how well plans hold (issue 25); not in the paper's table
        print(
            f"{name}: plan switches per 100 m {row['switches_per_100m']:.1f} "
            f"(re-evaluation {row['reeval_switches_per_100m']:.1f}); EPT / reference EPT {row['ept_rel']:.2f}",
            file=sys.stderr,
        )
    for r in records:
        if r.error:
            print(f"eval: {r.system} {r.route}#{r.repeat} failed: {r.error}", file=sys.stderr)
    walls = [r.wall_s / max(r.metrics["time_s"], 1e-9) for r in records if r.error is None and not r.same_as]
    for name, same in sorted({(r.system, r.same_as) for r in records if r.same_as and r.same_as != r.system}):
        print(f"eval: {name} is {same}'s configuration: its episodes were run once", file=sys.stderr)
    if walls:
        print(f"wall time per simulated second: {sum(walls) / len(walls):.2f} (per worker)", file=sys.stderr)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(summary, indent=2) + "\n")
    if args.out is not None:
        meta = {
            "profile": args.profile,
            "seed": args.seed,
            "episodes": args.episodes,
            "command": "semnav " + " ".join(sys.argv[1:]),
            "commit": commit,
        }
        files = write_outputs(cfg, routes, records, agg, summary, meta, args.out, plots=not args.no_plots)
        print(f"wrote {files['report']}", file=sys.stderr)
    return 1 if any(r.error for r in records) else 0
