"""structlog set-up: readable on a terminal, JSON lines otherwise (journald) or when asked.

Call `configure_logging(cfg.logging)` once at the start of a command; modules get a logger with
`get_logger("name")`, and runtime tasks bind their task name (`get_logger(task=name)`).
"""

from __future__ import annotations

import logging
import sys
from typing import Any

import structlog

from semnav.config.schema import LoggingConfig

_LEVELS = {"debug": logging.DEBUG, "info": logging.INFO, "warning": logging.WARNING, "error": logging.ERROR}


class _CurrentStderr:
    """Writes to whatever `sys.stderr` is when a line is logged (not when logging was configured),
    so a replaced stream (a test's capture, a daemon's redirect) that is later closed is never hit."""

    def write(self, text: str) -> int:
        return sys.stderr.write(text)

    def flush(self) -> None:
        sys.stderr.flush()

    def isatty(self) -> bool:
        return bool(getattr(sys.stderr, "isatty", lambda: False)())


def configure_logging(cfg: LoggingConfig | None = None, stream: Any = None) -> None:
    cfg = cfg or LoggingConfig()
    stream = stream or _CurrentStderr()
    json_out = cfg.format == "json" or (
        cfg.format == "auto" and not getattr(stream, "isatty", lambda: False)()
    )
    processors: list[Any] = [
        structlog.contextvars.merge_contextvars,
        structlog.processors.add_log_level,
        structlog.processors.TimeStamper(fmt="iso", utc=True),
    ]
    if json_out:
        processors += [structlog.processors.format_exc_info, structlog.processors.JSONRenderer()]
    else:
        processors += [structlog.dev.ConsoleRenderer(colors=getattr(stream, "isatty", lambda: False)())]
    structlog.configure(
        processors=processors,
        wrapper_class=structlog.make_filtering_bound_logger(_LEVELS[cfg.level]),
        logger_factory=structlog.PrintLoggerFactory(file=stream),
        cache_logger_on_first_use=False,
    )


def get_logger(name: str | None = None, **bound: Any) -> Any:
    log = structlog.get_logger()
    if name:
        log = log.bind(logger=name)
    return log.bind(**bound) if bound else log
