"""What the app builds in its lifespan and every request shares."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy.engine import Engine

from service.api_keys import KeyVerifier
from service.index_holder import IndexHolder
from service.metrics import Metrics
from service.rate_limit import RateLimiter
from service.settings import Settings


@dataclass
class AppState:
    settings: Settings
    engine: Engine
    holder: IndexHolder
    metrics: Metrics
    verifier: KeyVerifier
    limiter: RateLimiter
    ingest_lock: threading.Lock = field(default_factory=threading.Lock)
    stream_connections: int = 0
    extras: dict[str, Any] = field(default_factory=dict)
