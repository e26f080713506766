"""The config a recording was made with, carried in the file as `--set` overrides.

A recording holds an MCAP metadata record named `semnav` whose `config_sets` entry is a JSON list
of `key.path=value` strings: every leaf of the config that differs from the schema defaults (lists
whole). Replay rebuilds the config as: the config file (default config.yaml), then these overrides,
then the command line's `--set`. The overrides are relative to the schema defaults, so a field
added to the schema later takes its default and an old recording still loads.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from typing import Any

from semnav.config import ConfigError, RootConfig, apply_overrides, validate_tree
from semnav.config.loader import read_tree

METADATA_NAME = "semnav"
CONFIG_SETS_KEY = "config_sets"


def config_sets(cfg: RootConfig) -> list[str]:
    """`key.path=value` overrides that turn the schema defaults into `cfg` (values as JSON)."""
    out: list[str] = []
    _diff(RootConfig().model_dump(mode="json"), cfg.model_dump(mode="json"), "", out)
    return out


def _diff(default: Any, value: Any, path: str, out: list[str]) -> None:
    if isinstance(default, dict) and isinstance(value, dict):
        for key in value:
            sub = f"{path}.{key}" if path else str(key)
            if key not in default:
                out.append(f"{sub}={json.dumps(value[key])}")
            else:
                _diff(default[key], value[key], sub, out)
        return
    if default != value:
        out.append(f"{path}={json.dumps(value)}")


def recording_metadata(cfg: RootConfig, **extra: str) -> dict[str, str]:
    """The `semnav` metadata record for `Recorder(metadata=...)`: the config, and `extra` strings."""
    return {CONFIG_SETS_KEY: json.dumps(config_sets(cfg)), **{k: str(v) for k, v in extra.items()}}


def sets_from_metadata(metadata: Mapping[str, Mapping[str, str]]) -> list[str] | None:
    """The overrides stored in a recording's metadata; None when it has none."""
    md = metadata.get(METADATA_NAME)
    if md is None or CONFIG_SETS_KEY not in md:
        return None
    sets = json.loads(md[CONFIG_SETS_KEY])
    if not isinstance(sets, list) or not all(isinstance(s, str) and "=" in s for s in sets):
        raise ValueError(
            f"metadata {METADATA_NAME}.{CONFIG_SETS_KEY} is not a list of key.path=value strings"
        )
    return sets


def apply_recorded(tree: dict[str, Any], recorded: Iterable[str]) -> dict[str, Any]:
    """Set each `key.path=json` override in a raw config tree (in place, and returned).

    The values are parsed as JSON, not YAML, so that `1e-05` stays a number.
    """
    for item in recorded:
        dotted, _, raw = item.partition("=")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            raise ConfigError([f"recorded config {dotted}: not a JSON value ({raw[:40]!r})"]) from None
        parts = [p for p in dotted.split(".") if p]
        node = tree
        for key in parts[:-1]:
            child = node.get(key)
            if not isinstance(child, dict):
                child = node[key] = {}
            node = child
        node[parts[-1]] = value
    return tree


def replay_config(path: str | None, recorded: Iterable[str] | None, sets: Iterable[str]) -> RootConfig:
    """The config file, then the recording's overrides, then the environment and the command
    line's `--set`; validated (raises ConfigError with one line per problem)."""
    tree = read_tree(path)
    apply_recorded(tree, recorded or [])
    apply_overrides(tree, list(sets))
    return validate_tree(tree)
