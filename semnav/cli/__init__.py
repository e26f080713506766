"""The `semnav` command. Each subcommand lives in its own module with a `register(subparsers)`."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from semnav.cli.common import add_config_args

# One module per subcommand, in the order `semnav --help` lists them. Imported lazily by name so
# that the heavy ones (torch, transformers, zenoh) load only when their command runs.
COMMAND_MODULES: list[str] = [
    "config_cmd",
    "dry_run",
    "run",
    "mock",
    "bench",
    "datagen",
    "recording",
    "replay",
    "train",
    "evaluate",
    "eval",
    "models",
    "frame",
    "world",
    "soak",
]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="semnav",
        description="Sem-NaVAE onboard navigation runtime",
    )
    add_config_args(parser)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        module = importlib.import_module(f"semnav.cli.{name}")
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func = getattr(args, "func", None)
    if func is None:
        parser.print_help()
        return 2
    try:
        return int(func(args) or 0)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
