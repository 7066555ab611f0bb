"""The service's Prometheus metrics, defined once and shared by the HTTP middleware, the gRPC interceptor and the
runtime. Each `Metrics` owns its registry, so a test can run several servers in one process."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, Counter, Gauge, Histogram, generate_latest
from prometheus_client.exposition import CONTENT_TYPE_LATEST

CONTENT_TYPE = CONTENT_TYPE_LATEST

# Latency buckets [s]: a 6–12 waypoint plan takes tens of ms; a long path or a deadline takes up to seconds.
_LATENCY_BUCKETS = (0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 30.0)
_BATCH_BUCKETS = (1, 2, 4, 8, 16, 32, 64, 128, 256)
_ITERATION_BUCKETS = (0, 1, 2, 3, 5, 8, 13, 20, 30, 50, 100, 200)

PROTOCOLS = ("rest", "grpc")
STAGES = ("queue", "inference", "ik", "sqp", "total")
QUEUES = ("inference", "sqp")
REJECTION_REASONS = ("overloaded", "draining", "deadline_exceeded")
RESTART_REASONS = ("crash", "deadline", "memory")
# Why the HTTP server closed a connection itself (trajplan.api.http_protocol.CLOSE_REASONS).
CONNECTION_CLOSE_REASONS = ("header_timeout", "body_timeout", "over_limit")


class Metrics:
    """All trajplan metrics on one registry. Label values are fixed sets (the tuples above; `status` of a
    request is "ok" or an error kind of the error table `trajplan.api.errors.ERROR_TABLE`: 4xx outcomes such as
    `invalid_argument` (422), `body_too_large` (413) and `method_not_allowed` (405), and `client_disconnect` for a
    client that went away before its response, apart from `internal`)."""

    def __init__(self, registry: CollectorRegistry | None = None) -> None:
        self.registry = registry if registry is not None else CollectorRegistry(auto_describe=True)
        r = self.registry
        self.request_duration = Histogram(
            "trajplan_request_duration_seconds",
            "End-to-end plan request latency by protocol and outcome",
            ["protocol", "status"],
            buckets=_LATENCY_BUCKETS,
            registry=r,
        )
        self.stage_duration = Histogram(
            "trajplan_stage_duration_seconds",
            "Time per request spent in each stage of planning",
            ["stage"],
            buckets=_LATENCY_BUCKETS,
            registry=r,
        )
        self.inference_batch_size = Histogram(
            "trajplan_inference_batch_size",
            "Plans per warm-start model forward pass (a front brings one per jerk weight)",
            buckets=_BATCH_BUCKETS,
            registry=r,
        )
        self.queue_depth = Gauge(
            "trajplan_queue_depth", "Requests waiting in a queue", ["queue"], registry=r
        )
        self.inflight = Gauge("trajplan_inflight_requests", "Plan requests admitted and not finished", registry=r)
        self.worker_restarts = Counter(
            "trajplan_worker_restarts", "SQP worker processes replaced", ["reason"], registry=r
        )
        self.workers_ready = Gauge("trajplan_workers_ready", "SQP worker processes ready to plan", registry=r)
        self.sqp_iterations = Histogram(
            "trajplan_sqp_iterations", "SQP iterations per plan", buckets=_ITERATION_BUCKETS, registry=r
        )
        self.rejections = Counter(
            "trajplan_rejections", "Requests refused before planning", ["reason"], registry=r
        )
        self.ready = Gauge("trajplan_ready", "1 when the service is ready to serve", registry=r)
        self.http_connections_closed = Counter(
            "trajplan_http_connections_closed",
            "HTTP connections the server closed: a request head or body too slow, or too many connections",
            ["reason"],
            registry=r,
        )
        for queue in QUEUES:
            self.queue_depth.labels(queue=queue)
        for reason in REJECTION_REASONS:
            self.rejections.labels(reason=reason)
        for reason in RESTART_REASONS:
            self.worker_restarts.labels(reason=reason)
        for reason in CONNECTION_CLOSE_REASONS:
            self.http_connections_closed.labels(reason=reason)

    def observe_request(self, protocol: str, status: str, seconds: float) -> None:
        self.request_duration.labels(protocol=protocol, status=status).observe(seconds)

    def observe_stage(self, stage: str, milliseconds: float) -> None:
        self.stage_duration.labels(stage=stage).observe(milliseconds / 1e3)

    def render(self) -> bytes:
        """The Prometheus text exposition of this registry."""
        return generate_latest(self.registry)
