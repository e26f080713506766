"""Arguments shared by every subcommand: `--config PATH` and repeated `--set key.path=value`."""

from __future__ import annotations

import argparse
import sys

from semnav.config import ConfigError, RootConfig, load_config


def add_config_args(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config",
        metavar="PATH",
        default=argparse.SUPPRESS,
        help="config file (default: the repository's config.yaml)",
    )
    parser.add_argument(
        "--set",
        dest="sets",
        metavar="KEY.PATH=VALUE",
        action="append",
        default=argparse.SUPPRESS,
        help="override a config value; repeatable (env: SEMNAV__KEY__PATH=VALUE)",
    )


def config_from_args(args: argparse.Namespace) -> RootConfig:
    """The validated config for a command. On error, prints one line per problem and exits 2."""
    try:
        return load_config(getattr(args, "config", None), getattr(args, "sets", None) or [])
    except ConfigError as exc:
        print_config_error(exc)
        raise SystemExit(2) from None


def print_config_error(exc: ConfigError) -> None:
    for line in exc.lines:
        print(line, file=sys.stderr)
