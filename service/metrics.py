"""Prometheus metrics of one app instance (its own registry, so tests can run several apps)."""

from __future__ import annotations

import time

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from starlette.types import ASGIApp, Message, Receive, Scope, Send

_LATENCY_BUCKETS = (0.002, 0.005, 0.01, 0.02, 0.04, 0.08, 0.12, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0)


class Metrics:
    """The server's counters, gauges and histograms."""

    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        self.request_seconds = Histogram(
            "mocap_http_request_seconds",
            "HTTP request latency by route",
            ["method", "route", "status"],
            buckets=_LATENCY_BUCKETS,
            registry=self.registry,
        )
        self.queries = Counter(
            "mocap_search_queries_total",
            "Similarity queries by query source",
            ["source"],
            registry=self.registry,
        )
        self.index_clips = Gauge(
            "mocap_index_clips", "Clips in the loaded index bundle", registry=self.registry
        )
        self.index_generation = Gauge(
            "mocap_index_generation", "Times the index bundle was loaded", registry=self.registry
        )
        self.ws_connections = Gauge(
            "mocap_stream_connections", "Open websocket streams", registry=self.registry
        )
        self.ws_frames = Counter(
            "mocap_stream_frames_total",
            "Frames received on websocket streams",
            registry=self.registry,
        )
        self.ws_dropped = Counter(
            "mocap_stream_frames_dropped_total",
            "Frames dropped because a client sent faster than the server could process",
            registry=self.registry,
        )
        self.ws_frame_seconds = Histogram(
            "mocap_stream_frame_seconds",
            "Server time per streamed frame",
            buckets=(0.0005, 0.001, 0.002, 0.005, 0.01, 0.05),
            registry=self.registry,
        )

    def render(self) -> bytes:
        return generate_latest(self.registry)


class MetricsMiddleware:
    """Times every HTTP request, labelled by its route template (not the raw path)."""

    def __init__(self, app: ASGIApp, *, metrics: Metrics) -> None:
        self.app = app
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        status = {"code": 500}

        async def send_wrapper(message: Message) -> None:
            if message["type"] == "http.response.start":
                status["code"] = int(message["status"])
            await send(message)

        try:
            await self.app(scope, receive, send_wrapper)
        finally:
            route = scope.get("route")
            template = getattr(route, "path", None) or "unmatched"
            self.metrics.request_seconds.labels(
                scope.get("method", ""), template, str(status["code"])
            ).observe(time.perf_counter() - start)
