"""Load config.yaml into the frozen schema, with overrides and one clear line per error.

Order of precedence (last wins): the file, then `SEMNAV__KEY__PATH=value` environment variables,
then `--set key.path=value` options. Values of overrides are parsed as YAML scalars, so
`--set planner.kind=pure_pursuit` and `--set rates.tasks.planner_hz=25` both work.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from pydantic import ValidationError

from semnav.config.schema import RootConfig

ENV_PREFIX = "SEMNAV__"
DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "config.yaml"


class ConfigError(Exception):
    """An invalid config. `lines` holds one `field.path: reason` line per error."""

    def __init__(self, lines: list[str]):
        self.lines = lines
        super().__init__("invalid config:\n" + "\n".join(lines))


# --------------------------------------------------------------------------------------------------
# Overrides
# --------------------------------------------------------------------------------------------------
def _parse_scalar(text: str) -> Any:
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def _set_path(tree: dict[str, Any], dotted: str, value: Any) -> None:
    parts = [p for p in dotted.split(".") if p]
    if not parts:
        raise ConfigError([f"{dotted!r}: empty key path"])
    node: Any = tree
    for i, key in enumerate(parts):
        last = i == len(parts) - 1
        if isinstance(node, list):
            try:
                idx = int(key)
            except ValueError:
                raise ConfigError(
                    [f"{'.'.join(parts[: i + 1])}: list index expected (got {key!r})"]
                ) from None
            if not -len(node) <= idx < len(node):
                raise ConfigError([f"{'.'.join(parts[: i + 1])}: index out of range"])
            if last:
                node[idx] = value
            else:
                node = node[idx]
            continue
        if not isinstance(node, dict):
            raise ConfigError([f"{'.'.join(parts[:i])}: not a mapping, cannot set {key!r}"])
        if last:
            node[key] = value
        else:
            if key not in node or node[key] is None:
                node[key] = {}
            node = node[key]


def _defaults_tree() -> dict[str, Any]:
    return RootConfig().model_dump(mode="python")


def apply_overrides(
    tree: dict[str, Any],
    sets: Iterable[str] = (),
    environ: Mapping[str, str] | None = None,
) -> dict[str, Any]:
    """Apply environment and `--set` overrides to a raw config tree (in place, and returned)."""
    environ = os.environ if environ is None else environ
    # Overrides may name keys the file leaves at their defaults (or lists); fill them in first so
    # the path exists, without changing what the file says.
    for key in sorted(k for k in environ if k.startswith(ENV_PREFIX)):
        dotted = ".".join(p.lower() for p in key[len(ENV_PREFIX) :].split("__"))
        _set_with_defaults(tree, dotted, _parse_scalar(environ[key]))
    for item in sets:
        if "=" not in item:
            raise ConfigError([f"--set {item}: expected key.path=value"])
        dotted, _, raw = item.partition("=")
        _set_with_defaults(tree, dotted.strip(), _parse_scalar(raw))
    return tree


def _set_with_defaults(tree: dict[str, Any], dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    defaults: Any = _defaults_tree()
    node: Any = tree
    for key in parts[:-1]:
        if isinstance(defaults, dict):
            defaults = defaults.get(key)
        elif isinstance(defaults, list) and key.lstrip("-").isdigit():
            defaults = defaults[int(key)] if -len(defaults) <= int(key) < len(defaults) else None
        else:
            defaults = None
        if isinstance(node, dict):
            if key not in node and isinstance(defaults, dict | list):
                node[key] = defaults
            node = node.get(key)
        elif isinstance(node, list) and key.lstrip("-").isdigit():
            node = node[int(key)] if -len(node) <= int(key) < len(node) else None
        else:
            break
    _set_path(tree, dotted, value)


# --------------------------------------------------------------------------------------------------
# Error formatting
# --------------------------------------------------------------------------------------------------
def _loc(loc: tuple[int | str, ...]) -> str:
    return ".".join(str(p) for p in loc) or "<root>"


def _reason(err: Mapping[str, Any]) -> str:
    kind = err["type"]
    ctx = err.get("ctx") or {}
    got = err.get("input")
    if kind == "extra_forbidden":
        return "unknown key"
    if kind == "missing":
        return "required"
    bounds = {
        "greater_than": (">", "gt"),
        "greater_than_equal": (">=", "ge"),
        "less_than": ("<", "lt"),
        "less_than_equal": ("<=", "le"),
    }
    if kind in bounds:
        op, key = bounds[kind]
        bound = ctx.get(key)
        shown = f"{bound:g}" if isinstance(bound, int | float) else bound
        return f"must be {op} {shown} (got {got!r})"
    if kind == "literal_error":
        return f"must be one of {ctx.get('expected')} (got {got!r})"
    if kind == "value_error":
        return str(ctx.get("error", err["msg"]))
    return f"{err['msg'].rstrip('.').lower()} (got {got!r})"


def format_validation_error(exc: ValidationError) -> list[str]:
    return [f"{_loc(e['loc'])}: {_reason(e)}" for e in exc.errors()]


# --------------------------------------------------------------------------------------------------
# Cross-checks (span blocks; run once the structure is valid)
# --------------------------------------------------------------------------------------------------
def _rigid_errors(path: str, m: list[list[float]]) -> list[str]:
    arr = np.asarray(m, dtype=float)
    if arr.shape != (4, 4):
        return [f"{path}: must be a 4x4 matrix (got shape {arr.shape})"]
    if not np.all(np.isfinite(arr)):
        return [f"{path}: must be finite"]
    rot = arr[:3, :3]
    errs = []
    if not np.allclose(arr[3], [0, 0, 0, 1], atol=1e-6):
        errs.append(f"{path}: last row must be [0, 0, 0, 1] (got {arr[3].tolist()})")
    ortho = float(np.abs(rot @ rot.T - np.eye(3)).max())
    if ortho > 1e-4:
        errs.append(f"{path}: rotation is not orthonormal (max |R R^T - I| = {ortho:.3g})")
    det = float(np.linalg.det(rot))
    if abs(det - 1.0) > 1e-4:
        errs.append(f"{path}: rotation must have det +1 (got {det:.4g})")
    return errs


def cross_check(cfg: RootConfig) -> list[str]:
    """Rules that span fields: staleness >= 2 periods, min < max, rigid extrinsics, classes."""
    errs: list[str] = []
    for name, inp in cfg.rates.inputs:
        period = 1.0 / inp.rate_hz
        if inp.timeout_s < 2 * period:
            errs.append(
                f"rates.inputs.{name}.timeout_s: must be >= 2 input periods "
                f"({2 * period:g} s at {inp.rate_hz:g} Hz) (got {inp.timeout_s:g})"
            )
    gen_period = 1.0 / cfg.rates.tasks.generator_hz
    if cfg.safety.plan_timeout_s < 2 * gen_period:
        errs.append(
            f"safety.plan_timeout_s: must be >= 2 generator periods ({2 * gen_period:g} s) "
            f"(got {cfg.safety.plan_timeout_s:g})"
        )
    if not cfg.robot.min_speed_mps < cfg.robot.max_speed_mps:
        errs.append("robot.min_speed_mps: must be below robot.max_speed_mps")
    if cfg.planner.cruise_speed_mps > cfg.robot.max_speed_mps:
        errs.append(
            f"planner.cruise_speed_mps: must be <= robot.max_speed_mps ({cfg.robot.max_speed_mps:g}) "
            f"(got {cfg.planner.cruise_speed_mps:g})"
        )
    if not cfg.lidar.min_range_m < cfg.lidar.max_range_m:
        errs.append("lidar.min_range_m: must be below lidar.max_range_m")
    if cfg.training.beta.start > cfg.training.beta.end:
        errs.append("training.beta.start: must be <= training.beta.end")
    errs += _rigid_errors("camera.T_rc", cfg.camera.T_rc)
    errs += _rigid_errors("lidar.T_base_lidar", cfg.lidar.T_base_lidar)
    errs += class_list_errors("segmentation.classes", [(c.name, c.cost) for c in cfg.segmentation.classes])
    names = {c.name for c in cfg.segmentation.classes}
    for i, name in enumerate(cfg.selection.keep_out_classes):
        if name not in names:
            errs.append(
                f"selection.keep_out_classes.{i}: {name!r} is not a segmentation class "
                f"(classes: {', '.join(sorted(names))})"
            )
    if "{}" not in cfg.segmentation.prompt_template:
        errs.append("segmentation.prompt_template: must contain {} for the class name")
    return errs


def class_list_errors(path: str, classes: list[tuple[str, float]]) -> list[str]:
    """Validation shared by config and run-time prompt updates: non-empty, unique, finite."""
    errs: list[str] = []
    if not classes:
        errs.append(f"{path}: must not be empty")
    seen: set[str] = set()
    for i, (name, cost) in enumerate(classes):
        if not name.strip():
            errs.append(f"{path}.{i}.name: must not be blank")
        if name in seen:
            errs.append(f"{path}.{i}.name: duplicate class {name!r}")
        seen.add(name)
        if not math.isfinite(cost):
            errs.append(f"{path}.{i}.cost: must be finite (got {cost})")
    return errs


# --------------------------------------------------------------------------------------------------
# Entry points
# --------------------------------------------------------------------------------------------------
def validate_tree(tree: Mapping[str, Any]) -> RootConfig:
    try:
        cfg = RootConfig.model_validate(dict(tree))
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc)) from None
    errs = cross_check(cfg)
    if errs:
        raise ConfigError(errs)
    return cfg


def read_tree(path: str | Path | None) -> dict[str, Any]:
    p = Path(path) if path is not None else DEFAULT_CONFIG
    try:
        text = p.read_text()
    except OSError as exc:
        raise ConfigError([f"{p}: cannot read ({exc.strerror})"]) from None
    try:
        tree = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError([f"{p}: not valid YAML ({str(exc).splitlines()[0]})"]) from None
    if tree is None:
        tree = {}
    if not isinstance(tree, dict):
        raise ConfigError([f"{p}: top level must be a mapping"])
    return tree


def load_config(
    path: str | Path | None = None,
    sets: Iterable[str] = (),
    environ: Mapping[str, str] | None = None,
) -> RootConfig:
    """Read, override and validate. Raises ConfigError with one line per problem."""
    tree = read_tree(path)
    apply_overrides(tree, sets, environ)
    return validate_tree(tree)


def with_overrides(cfg: RootConfig, sets: Iterable[str]) -> RootConfig:
    """A copy of a validated config with `key.path=value` overrides applied (re-validated)."""
    tree = cfg.model_dump(mode="python")
    apply_overrides(tree, sets, environ={})
    return validate_tree(tree)
