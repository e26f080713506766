"""`semnav dry-run`: the main job. Until the runtime and drivers land it runs what exists and says so."""

from __future__ import annotations

import argparse

from semnav.cli.common import add_config_args, config_from_args


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dry-run", help="mock world + runtime over Zenoh on loopback, driving to a goal")
    p.add_argument("--json", dest="json_path", default=None, metavar="PATH")
    add_config_args(p)
    p.set_defaults(func=_run)


def _run(args: argparse.Namespace) -> int:
    cfg = config_from_args(args)
    print("semnav dry-run: config valid; the mock world, runtime and drivers are not built yet.")
    print(f"  rates [Hz]: {cfg.rates.tasks.model_dump()}")
    return 0
