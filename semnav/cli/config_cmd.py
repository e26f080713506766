"""`semnav config check [PATH]` and `semnav config show`."""

from __future__ import annotations

import argparse
import sys

import yaml

from semnav.cli.common import add_config_args, print_config_error
from semnav.config import ConfigError, load_config


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("config", help="check or show the configuration")
    csub = p.add_subparsers(dest="config_command", metavar="ACTION", required=True)
    check = csub.add_parser(
        "check", help="validate a config file: exit 0 if valid, 2 with one line per error"
    )
    check.add_argument("path", nargs="?", default=None, help="config file (default: config.yaml)")
    add_config_args(check)
    check.set_defaults(func=_check)
    show = csub.add_parser("show", help="print the effective config after overrides")
    show.add_argument("path", nargs="?", default=None)
    add_config_args(show)
    show.set_defaults(func=_show)


def _load(args: argparse.Namespace):  # type: ignore[no-untyped-def]
    path = args.path or getattr(args, "config", None)
    return load_config(path, getattr(args, "sets", None) or [])


def _check(args: argparse.Namespace) -> int:
    try:
        _load(args)
    except ConfigError as exc:
        print_config_error(exc)
        return 2
    print(f"{args.path or getattr(args, 'config', None) or 'config.yaml'}: ok")
    return 0


def _show(args: argparse.Namespace) -> int:
    try:
        cfg = _load(args)
    except ConfigError as exc:
        print_config_error(exc)
        return 2
    yaml.safe_dump(cfg.model_dump(mode="json"), sys.stdout, sort_keys=False)
    return 0
