"""Logging set-up with structlog.

On a terminal the output is human-readable; otherwise (systemd, pipes) it is one
JSON object per line, which journald stores as the message text. Log state
transitions and ~1 Hz summaries, never every tick: one JSON line costs ~20 us.
"""

from __future__ import annotations

import logging
import sys
from typing import Literal, TextIO

import structlog

LogFormat = Literal["auto", "console", "json"]


def configure_logging(
    fmt: LogFormat = "auto", level: str = "info", stream: TextIO | None = None
) -> None:
    """Configure structlog for the process.

    Args:
        fmt: ``console`` (colours, aligned), ``json`` (one object per line) or
            ``auto`` (console when ``stream`` is a terminal, JSON otherwise).
        level: minimum level name (``debug``, ``info``, ``warning``, ``error``).
        stream: where log lines go; standard error by default so that command
            output on standard output stays machine-readable.
    """
    out = stream if stream is not None else sys.stderr
    if fmt == "auto":
        fmt = "console" if out.isatty() else "json"
    renderer: structlog.typing.Processor
    if fmt == "console":
        renderer = structlog.dev.ConsoleRenderer(colors=out.isatty())
    else:
        renderer = structlog.processors.JSONRenderer()

    def logger_factory(*_args: object) -> structlog.PrintLogger:
        # Look the default stream up per logger, not once: standard error may be
        # replaced after configuration (test capture, a daemon re-opening it).
        return structlog.PrintLogger(file=stream if stream is not None else sys.stderr)

    structlog.configure(
        processors=[
            structlog.contextvars.merge_contextvars,
            structlog.processors.add_log_level,
            structlog.processors.TimeStamper(fmt="iso", utc=True),
            structlog.processors.StackInfoRenderer(),
            structlog.processors.format_exc_info,
            renderer,
        ],
        wrapper_class=structlog.make_filtering_bound_logger(
            logging.getLevelNamesMapping()[level.upper()]
        ),
        logger_factory=logger_factory,
        cache_logger_on_first_use=False,
    )


def get_logger(name: str) -> structlog.typing.FilteringBoundLogger:
    """A logger bound to a component name (``component=name`` in every line).

    Safe to create at import time: it follows the configuration that is current when
    it logs, not when it was created.
    """
    logger: structlog.typing.FilteringBoundLogger = structlog.get_logger(component=name)
    return logger
