"""`semnav datagen`: generate the synthetic training set, or print statistics of one (--stats DIR)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from semnav.cli.common import add_backend_args, add_config_args, backend_from_args, config_from_args


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "datagen",
        help="generate the synthetic multi-modal training set (worlds, routes, samples, shards)",
        description="Generate shards + manifest.json of training samples from procedural worlds, "
        "or with --stats DIR print counts and histograms of a generated set and draw a few samples.",
    )
    add_config_args(p)
    p.add_argument("--profile", default=None, help="world profile (default: sim.profile)")
    p.add_argument("--worlds", type=int, default=2, help="number of worlds")
    p.add_argument("--samples-per-world", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=None, help="output directory")
    add_backend_args(p, "worlds")
    p.add_argument(
        "--world-size", type=float, default=None, metavar="M", help="override the profile's world side [m]"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--stats", type=Path, default=None, metavar="DIR", help="print statistics of a generated set"
    )
    p.add_argument(
        "--from-recording",
        nargs="+",
        type=Path,
        default=None,
        metavar="MCAP",
        help="build the set from recorded drives (files, or a directory per drive) instead of worlds",
    )
    p.add_argument(
        "--max-samples", type=int, default=None, help="with --from-recording: at most N samples per drive"
    )
    p.add_argument(
        "--compare-drive",
        type=Path,
        default=None,
        metavar="DIR",
        help="with --from-recording of a scripted drive (semnav world --drive DIR): compare the labels "
        "with those of the world's ground truth",
    )
    p.add_argument(
        "--png", type=Path, default=None, help="with --stats: where to draw samples (default DIR/samples.png)"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from semnav.data.format import FormatError

    if args.stats is not None:
        from semnav.data.stats import dataset_stats, format_stats, save_sample_grid

        try:
            st = dataset_stats(args.stats)
        except FormatError as exc:
            print(f"datagen --stats: {exc}", file=sys.stderr)
            return 2
        print(format_stats(st))
        if st["n_samples"]:
            png = save_sample_grid(args.stats, args.png or args.stats / "samples.png")
            print(f"wrote {png}")
        return 0
    if args.out is None:
        print("datagen: --out DIR is required (or --stats DIR)", file=sys.stderr)
        return 2
    if args.worlds < 1 or args.samples_per_world < 1:
        print("datagen: --worlds and --samples-per-world must be >= 1", file=sys.stderr)
        return 2
    backend = backend_from_args(args, "datagen")
    if backend is None:
        return 2
    cfg = config_from_args(args)
    if args.from_recording is not None:
        return _from_recordings(cfg, args)
    from semnav.data.datagen import generate_dataset

    try:
        m = generate_dataset(
            cfg,
            args.out,
            n_worlds=args.worlds,
            samples_per_world=args.samples_per_world,
            seed=args.seed,
            profile=args.profile,
            workers=backend.workers or 1,
            world_size_m=args.world_size,
            show_progress=not args.no_progress,
            backend=backend,
        )
    except ValueError as exc:
        print(f"datagen: {exc}", file=sys.stderr)
        return 2
    rate = m["n_samples"] / max(m["elapsed_s"], 1e-9)
    print(
        f"wrote {m['n_samples']} samples in {len(m['shards'])} shards to {args.out} ({m['elapsed_s']:.1f} s, {rate:.1f} samples/s)"
    )
    return 0


def _from_recordings(cfg: Any, args: argparse.Namespace) -> int:
    import json

    from semnav.data.recorded import RecordingError, dataset_from_recordings
    from semnav.replay.drive import compare_with_ground_truth

    try:
        m = dataset_from_recordings(
            cfg,
            args.from_recording,
            args.out,
            seed=args.seed,
            max_samples=args.max_samples,
            show_progress=not args.no_progress,
        )
    except (RecordingError, FileNotFoundError) as exc:
        print(f"datagen --from-recording: {exc}", file=sys.stderr)
        return 2
    for d in m["drives"]:
        print(
            f"drive {', '.join(d['recording'])}: {d['duration_s']:.0f} s, {d['distance_m']:.0f} m driven, "
            f"{d['samples']} samples (classes from {d['classes_from']}; map {args.out / d['map_png']})"
        )
    print(
        f"wrote {m['n_samples']} samples in {len(m['shards'])} shards to {args.out} ({m['elapsed_s']:.1f} s)"
    )
    if args.compare_drive is not None:
        try:
            q = compare_with_ground_truth(cfg, args.out, args.compare_drive)
        except (RecordingError, FileNotFoundError) as exc:
            print(f"datagen --compare-drive: {exc}", file=sys.stderr)
            return 2
        (args.out / "label_quality.json").write_text(json.dumps(q, indent=2) + "\n")
        print(
            f"labels vs ground truth over {q['samples']} samples (end points within {q['tolerance_m']} m): "
            f"recall {q['endpoint_recall']:.3f}, precision {q['endpoint_precision']:.3f}, F1 {q['endpoint_f1']:.3f}; "
            f"waypoints on preferred cells: recorded {q['preferred_share_recorded']:.3f}, "
            f"ground truth {q['preferred_share_ground_truth']:.3f}; recorded end points off the world "
            f"{q['recorded_ends_off_world']:.3f}"
        )
        _print_decomposition(q)
    return 0


def _print_decomposition(q: dict[str, Any]) -> None:
    """The label check's split (`compare_with_ground_truth`): coverage, class accuracy on the cells
    a view saw, and F1 against the ground truth restricted to what the drive knew."""
    m, k = q.get("map"), q.get("known_only")
    if m is not None:
        print(
            f"  drive map within R_max of the poses: {m['off_world_share']:.3f} off the world; of the rest "
            f"{m['known_share']:.3f} known (a return or a view), {m['classified_share']:.3f} classified by a view; "
            f"class accuracy {m['class_accuracy']:.3f} on classified cells; strict cells: recall "
            f"{m['strict_recall']:.3f}, precision {m['strict_precision']:.3f}"
        )
        worst = ", ".join(
            f"{c['true']} as {c['recorded']} {c['share_of_classified']:.3f}" for c in m["top_confusions"][:4]
        )
        print(f"  most frequent confusions (share of classified cells): {worst}")
    if k is not None:
        a, b = k["recorded_vs_known_only"], k["known_only_vs_ground_truth"]
        print(
            f"  ground truth on what the drive knew: recorded labels against it F1 {a['f1']} "
            f"(recall {a['recall']}, precision {a['precision']}); it against the full ground truth F1 "
            f"{b['f1']} (recall {b['recall']}, precision {b['precision']}: what the coverage costs)"
        )
