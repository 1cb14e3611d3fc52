"""Secrets never reach the logs: ``api_key`` and ``token`` query parameters are redacted.

A websocket client may pass its key as ``?api_key=TOKEN`` (browsers cannot set headers on a
websocket); uvicorn logs the path with its query string, on ``uvicorn.access`` for HTTP and on
``uvicorn.error`` for websocket handshakes. The filter rewrites those records.
"""

from __future__ import annotations

import logging
import re

_SECRET = re.compile(r"(?i)([?&](?:api_key|token|access_token|key)=)[^&\s\"']+")
REDACTED = "REDACTED"
LOGGERS = ("uvicorn.access", "uvicorn.error")


def redact(text: str) -> str:
    """``text`` with the values of secret query parameters replaced."""
    return _SECRET.sub(rf"\g<1>{REDACTED}", text)


class RedactSecrets(logging.Filter):
    """Redact secret query parameters in a record's message and arguments."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.msg, str):
            record.msg = redact(record.msg)
        if isinstance(record.args, tuple):
            record.args = tuple(redact(a) if isinstance(a, str) else a for a in record.args)
        return True


def install() -> None:
    """Add the filter to uvicorn's loggers (once; after uvicorn has configured logging)."""
    for name in LOGGERS:
        logger = logging.getLogger(name)
        if not any(isinstance(f, RedactSecrets) for f in logger.filters):
            logger.addFilter(RedactSecrets())
