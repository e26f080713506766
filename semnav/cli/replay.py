"""`semnav replay FILE.mcap [-o OUT.npz] [--ref REF.npz]`: a recording through the runtime tasks.

The recording's inputs go through the runtime tasks under the simulated clock, in recorded time
order; the commands, plans, candidate sets, cost-image statistics and status go to OUT (an .npz,
format in semnav/replay/outputs.py). With `--ref`, OUT is compared with reference outputs and the
command exits 1 with a report of what differs, in the manner of openpilot's process replay.

Config: the config file (`--config`, default config.yaml), then the overrides the recording was
made with (its `semnav` metadata; `--no-recorded-config` skips them), then `--set`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from semnav.cli.common import add_config_args, print_config_error


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "replay",
        help="feed a recording through the runtime tasks (simulated clock); write or diff the outputs",
        description=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("files", nargs="+", metavar="FILE", help=".mcap files or a directory of rotated files")
    p.add_argument("-o", "--output", metavar="OUT", help="output .npz (default: FILE.replay.npz)")
    p.add_argument(
        "--ref", metavar="REF", help="reference outputs (.npz) to diff against; exit 1 if they differ"
    )
    p.add_argument("--seed", type=int, default=0, help="runtime seed (voxel sampling), as recorded: 0")
    p.add_argument("--tail-s", type=float, default=0.0, help="run on this long after the last message [s]")
    p.add_argument(
        "--no-recorded-config",
        action="store_true",
        help="ignore the config overrides stored in the recording",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object (counts, diff) instead of text")
    add_config_args(p)
    p.set_defaults(func=_replay)


def _replay(args: argparse.Namespace) -> int:
    from semnav.config import ConfigError
    from semnav.recording import recording_files, recording_info
    from semnav.replay import diff_outputs, load_outputs, replay, replay_config, sets_from_metadata

    try:
        files = recording_files(args.files)
    except FileNotFoundError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if not files:
        print(f"error: no .mcap files in {' '.join(args.files)}", file=sys.stderr)
        return 1
    try:
        recorded = None if args.no_recorded_config else sets_from_metadata(recording_info(files[0]).metadata)
    except ValueError as exc:
        print(f"error: {files[0]}: {exc}", file=sys.stderr)
        return 1
    try:
        cfg = replay_config(getattr(args, "config", None), recorded, getattr(args, "sets", None) or [])
    except ConfigError as exc:
        print_config_error(exc)
        return 2
    if args.ref is not None:
        try:
            ref = load_outputs(args.ref)
        except (ValueError, FileNotFoundError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 1
    try:
        out, stats = replay(files, cfg, seed=args.seed, tail_s=args.tail_s)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    path = Path(args.output) if args.output else files[0].with_suffix(".replay.npz")
    out.save(path)
    result: dict[str, Any] = {"output": str(path), "stats": stats.as_dict(), "counts": out.counts()}
    status = 0
    report = None
    if args.ref is not None:
        report = diff_outputs(load_outputs(path), ref)
        result["diff"] = {"ok": report.ok, "lines": report.lines}
        status = 0 if report.ok else 1
    if args.json:
        print(json.dumps(result))
        return status
    d = stats.as_dict()
    print(
        f"replayed {d['messages']} messages over {d['duration_s']:.3f} s "
        f"({', '.join(f'{k} {v}' for k, v in d['delivered'].items())})"
    )
    if d["undecodable"]:
        print(f"  undecodable: {json.dumps(d['undecodable'])}")
    print(f"  outputs: {', '.join(f'{k} {v}' for k, v in out.counts().items())} -> {path}")
    if report is not None:
        print(report.text())
    return status
