"""Validated configuration: `load_config()` returns a frozen `RootConfig`."""

from semnav.config.base import Section
from semnav.config.loader import (
    DEFAULT_CONFIG,
    ConfigError,
    apply_overrides,
    class_list_errors,
    cross_check,
    load_config,
    validate_tree,
    with_overrides,
)
from semnav.config.schema import RootConfig

__all__ = [
    "DEFAULT_CONFIG",
    "ConfigError",
    "RootConfig",
    "Section",
    "apply_overrides",
    "class_list_errors",
    "cross_check",
    "load_config",
    "validate_tree",
    "with_overrides",
]
