"""Writing an evaluation out: the JSON summary, per-episode lines, the Markdown report, the plots."""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from semnav.config.schema import RootConfig
from semnav.eval.episodes import EpisodeRecord
from semnav.eval.plots import first_person, hstack, topdown_trajectories
from semnav.eval.routes import Route, load_world
from semnav.eval.runner import format_table, write_episodes
from semnav.eval.systems import SYSTEMS, System
from semnav.png import save_png
from semnav.sim.classes import ClassTable


def collision_causes(records: Sequence[EpisodeRecord]) -> dict[str, dict[str, int]]:
    """Per system, how many episodes ended in a collision with each thing, most frequent first."""
    out: dict[str, Counter[str]] = {}
    for e in records:
        if e.reason == "collision":
            out.setdefault(e.system, Counter())[str(e.metrics.get("collision_with") or "unknown")] += 1
    return {k: dict(c.most_common()) for k, c in out.items()}


def stop_reason(e: EpisodeRecord) -> str:
    """The stop reason, with what a collision was with when the simulator said."""
    what = e.metrics.get("collision_with")
    return f"{e.reason} ({what})" if e.reason == "collision" and what else e.reason


def route_plots(
    cfg: RootConfig, routes: Sequence[Route], records: Sequence[EpisodeRecord], out: Path
) -> list[Path]:
    """One top-down picture per route with every system's paths (Fig. 1)."""
    table = ClassTable(cfg.sim)
    files = []
    for ri, route in enumerate(routes):
        world = load_world(cfg, route)
        paths: dict[str, list[np.ndarray]] = {}
        for r in records:
            if r.route_index == ri and r.error is None:
                paths.setdefault(r.system, []).append(r.path)
        img = topdown_trajectories(
            world,
            table,
            route.reference,
            paths,
            route.start,
            route.goal_xy,
            title=f"{route.name}  ({route.reference_length_m:.0f} m)",
        )
        files.append(save_png(img, out / f"route{ri}_topdown.png"))
    return files


def first_person_plots(
    cfg: RootConfig,
    routes: Sequence[Route],
    records: Sequence[EpisodeRecord],
    out: Path,
    systems: Mapping[str, System] = SYSTEMS,
    n: int = 3,
) -> list[Path]:
    """Per system, its first episode on route 0: camera views at `n` generator steps, with the
    generated candidates (green) and the path the robot then drove (red)."""
    files = []
    done: set[str] = set()
    for r in records:
        if r.error is not None or r.system in done or not r.candidate_stamps:
            continue
        done.add(r.system)
        route = routes[r.route_index]
        scfg = systems[r.system].config(cfg)
        world = load_world(scfg, route)
        idx = np.linspace(0, len(r.candidate_stamps) - 1, min(n, len(r.candidate_stamps))).round().astype(int)
        views = []
        for i in np.unique(idx):
            k = int(np.clip(np.searchsorted(r.path[:, 0], r.candidate_stamps[i]), 0, len(r.path) - 1))
            views.append(first_person(scfg, world, r.path, k, r.candidates_world[i]))
        files.append(save_png(hstack(views), out / f"fpv_{r.system}_route{r.route_index}.png"))
    return files


def markdown_report(
    agg: dict[str, dict[str, Any]],
    routes: Sequence[Route],
    records: Sequence[EpisodeRecord],
    meta: dict[str, Any],
    pictures: Sequence[Path],
    out: Path,
) -> Path:
    lines = [
        "# semnav eval",
        "",
        f"profile `{meta['profile']}`, seed {meta['seed']}, {len(routes)} routes x {meta['episodes']} repeats, "
        f"command `{meta['command']}`, commit `{meta.get('commit', '?')}`.",
        "Metrics as defined in docs/METRICS.md (SR fraction; EPT, NTR in %; T_ratio over successes).",
        "",
        format_table(agg, markdown=True),
        "",
        "## Routes",
        "",
        "| route | reference (m) | start | goal |",
        "|---|---|---|---|",
    ]
    for r in routes:
        lines.append(
            f"| {r.name} | {r.reference_length_m:.1f} | ({r.start[0]:.1f}, {r.start[1]:.1f}) | "
            f"({r.goal_xy[0]:.1f}, {r.goal_xy[1]:.1f}) |"
        )
    lines += [
        "",
        "## Episodes",
        "",
        "| system | route | repeat | reason | success | FD | EPT | NTR | T_ratio | #RB | sim s | wall s |",
        "|" + "---|" * 12,
    ]
    for e in records:
        m = e.metrics
        if e.error:
            lines.append(f"| {e.system} | {e.route} | {e.repeat} | error: {e.error} |" + " |" * 8)
            continue
        lines.append(
            f"| {e.system} | {e.route} | {e.repeat} | {stop_reason(e)} | {int(m['success'])} | {m['fd_m']:.2f} | "
            f"{100 * m['ept']:.1f} | {100 * m['ntr']:.1f} | {m['t_ratio']:.2f} | {m['recoveries']} | "
            f"{m['time_s']:.1f} | {f'= {e.same_as}' if e.same_as else f'{e.wall_s:.1f}'} |"
        )
    lines += [
        "",
        "## Plan switches, EPT against the reference's",
        "",
        "| system | switches / 100 m | of which re-evaluation | EPT / reference EPT |",
        "|---|---|---|---|",
    ]
    lines += [
        f"| {name} | {row.get('switches_per_100m', math.nan):.1f} | "
        f"{row.get('reeval_switches_per_100m', math.nan):.1f} | {row.get('ept_rel', math.nan):.2f} |"
        for name, row in agg.items()
    ]
    causes = collision_causes(records)
    if causes:
        lines += ["", "## What the collisions were with", "", "| system | collisions |", "|---|---|"]
        lines += [f"| {name} | {', '.join(f'{k} {n}' for k, n in c.items())} |" for name, c in causes.items()]
    lines += ["", "## Pictures", ""] + [f"![{p.stem}]({p.name})" for p in pictures]
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def write_outputs(
    cfg: RootConfig,
    routes: Sequence[Route],
    records: Sequence[EpisodeRecord],
    agg: dict[str, dict[str, Any]],
    summary: dict[str, Any],
    meta: dict[str, Any],
    out: Path,
    plots: bool = True,
    systems: Mapping[str, System] = SYSTEMS,
) -> dict[str, Path]:
    out.mkdir(parents=True, exist_ok=True)
    files = {"episodes": write_episodes(records, out / "episodes.jsonl")}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "routes.json").write_text(json.dumps([r.to_json() for r in routes], indent=2) + "\n")
    files["summary"] = out / "summary.json"
    pics: list[Path] = []
    if plots:
        pics += route_plots(cfg, routes, records, out)
        pics += first_person_plots(cfg, routes, records, out, systems)
    files["report"] = markdown_report(agg, routes, records, meta, pics, out)
    return files
