"""What the app builds in its lifespan and every request shares."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field

from sqlalchemy.engine import Engine

from mocap_common.settings import Settings
from service.api_keys import KeyVerifier
from service.index_holder import IndexHolder
from service.metrics import Metrics
from service.rate_limit import RateLimiter
from service.stream import CorrectorFactory
from worker.jobs.enqueue import Enqueuer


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
    enqueuer: Enqueuer | None = None
    """Tells workers about submitted jobs (``None``: they poll the database)."""
    corrector_factory: CorrectorFactory | None = None
    """A new posture corrector per stream, when ``MOCAP_CORRECTION_MODEL`` is set."""
