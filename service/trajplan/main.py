"""`trajplan serve`: REST (uvicorn) and gRPC (grpc.aio) in one process and one event loop, sharing one
`PlanningService` (model, batcher, SQP worker pool), which starts in the app's lifespan.

Shutdown (SIGTERM or SIGINT): stop admitting requests (new ones get 503 / UNAVAILABLE), report not ready on
/readyz and gRPC health, let in-flight requests finish within `grace_period_s`, then close both servers, stop the
workers and exit 0. Building an `Application` starts nothing; importing this module loads no model or solver.

The longest shutdown, SIGTERM to exit: `grace_period_s` (the drain), then `GRPC_STOP_S` (gRPC calls still
running are cancelled), then uvicorn's own wait, at most `HTTP_STOP_S` (REST requests still running are
cancelled; the drain already gave them `grace_period_s`), then the SQP workers' stop (`WorkerPool.stop`'s
timeout). tests/integration/test_deploy_configs.py adds these up against the deployment's termination grace.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import signal
import socket
import sys
from collections.abc import AsyncIterator, Iterator
from typing import TYPE_CHECKING

from pydantic import ValidationError

from trajplan.api.grpc import GrpcServer, create_server
from trajplan.api.http_protocol import ConnectionLimits, guarded_protocol
from trajplan.api.rest import create_app
from trajplan.config import Settings, setting_errors
from trajplan.metrics import Metrics
from trajplan.runtime.service import PlanningService
from trajplan.runtime.workers import freeze_startup_objects

if TYPE_CHECKING:
    import uvicorn
    from fastapi import FastAPI

    from trajplan.core.warm_start import IntervalPredictor

log = logging.getLogger("trajplan")

GRPC_STOP_S = 1.0  # the gRPC server's grace once the drain is over
HTTP_STOP_S = 1  # uvicorn's timeout_graceful_shutdown, which only starts once the drain is over


class Application:
    """Everything one `trajplan serve` process runs. `await run(sock)` serves until `request_shutdown()`."""

    def __init__(
        self,
        settings: Settings,
        *,
        predictor: IntervalPredictor | None = None,
        metrics: Metrics | None = None,
    ) -> None:
        self.settings = settings
        self.metrics = metrics or Metrics()
        self.service = PlanningService(settings, self.metrics, predictor)
        self.app: FastAPI = create_app(
            self.service, self.metrics, max_body_bytes=settings.max_body_bytes, lifespan=self._lifespan
        )
        self.grpc: GrpcServer | None = None
        self.http_port: int | None = None
        self._uvicorn: uvicorn.Server | None = None
        self._drain_task: asyncio.Task[None] | None = None
        self._grpc_stopped = False
        self._health_updates: set[asyncio.Task[None]] = set()
        self.ready = asyncio.Event()  # set once both servers serve (for tests and the benchmark)
        self.exit_code = 0

    @property
    def grpc_port(self) -> int | None:
        return self.grpc.port if self.grpc is not None else None

    @contextlib.asynccontextmanager
    async def _lifespan(self, app: FastAPI) -> AsyncIterator[None]:
        settings = self.settings
        self.grpc = create_server(
            self.service, self.metrics, host=settings.host, port=settings.grpc_port,
            max_message_bytes=settings.max_body_bytes, max_samples=settings.max_samples,
        )
        await self.grpc.set_serving(False)
        await self.grpc.start()
        self.service.ready_listeners.append(self._readiness_changed)
        try:
            await self.service.start()
        except BaseException:
            await self.grpc.stop(0)
            raise
        await self.grpc.set_serving(True)
        log.info(
            "serving REST on http://%s:%s and gRPC on %s:%s (%d SQP workers, model: %s)",
            settings.host, self.http_port, settings.host, self.grpc.port, settings.workers,
            self.service.model_version or "none, heuristic warm start",
        )
        freeze_startup_objects()  # no full garbage collection scans start-up's objects again (a 120–190 ms stall)
        self.ready.set()
        try:
            yield
        finally:
            await self._stop_grpc(0)
            await self.service.stop()
            log.info("stopped")

    def _readiness_changed(self, ready: bool) -> None:
        """gRPC health follows /readyz, e.g. NOT_SERVING while the only SQP worker is being replaced."""
        if self.grpc is None or self._grpc_stopped:
            return
        task = asyncio.get_running_loop().create_task(self.grpc.set_serving(ready))
        self._health_updates.add(task)
        task.add_done_callback(self._health_updates.discard)

    async def run(self, sock: socket.socket) -> None:
        """Serve REST on the bound socket `sock` and gRPC on the configured port until shut down."""
        import uvicorn

        self.http_port = sock.getsockname()[1]
        settings = self.settings
        config = uvicorn.Config(
            self.app,
            http=self._http_protocol(),
            lifespan="on",
            log_config=None,
            access_log=False,
            timeout_graceful_shutdown=HTTP_STOP_S,
            timeout_keep_alive=settings.http_keep_alive_s,
            limit_concurrency=settings.http_max_connections,
            h11_max_incomplete_event_size=settings.http_max_header_bytes,
        )
        self._uvicorn = _Server(config)
        try:
            await self._uvicorn.serve(sockets=[sock])
        finally:  # a forced exit skips the lifespan's shutdown: still stop the workers
            await self._stop_grpc(0)
            await self.service.stop()
        if not self._uvicorn.started:
            self.exit_code = 1

    def _http_protocol(self) -> type[asyncio.Protocol]:
        """uvicorn's h11 protocol with head and body read deadlines and the connection cap (see http_protocol)."""
        settings = self.settings
        counter = self.metrics.http_connections_closed
        return guarded_protocol(ConnectionLimits(
            header_timeout_s=settings.http_header_timeout_s,
            body_timeout_s=settings.http_body_timeout_s,
            max_connections=settings.http_max_connections,
            on_close=lambda reason: counter.labels(reason=reason).inc(),
        ))

    @property
    def shutting_down(self) -> bool:
        return self._drain_task is not None

    def request_shutdown(self) -> None:
        """Begin the graceful shutdown (idempotent; a second call forces it)."""
        if self._drain_task is None:
            self._drain_task = asyncio.get_running_loop().create_task(self._drain())
        elif self._uvicorn is not None:
            log.warning("second shutdown request: exiting without waiting")
            self._uvicorn.should_exit = self._uvicorn.force_exit = True

    async def _drain(self) -> None:
        grace = self.settings.grace_period_s
        log.info("shutting down: draining %d in-flight requests (grace %g s)", self.service.inflight, grace)
        self.service.begin_drain()
        if self.grpc is not None:
            await self.grpc.set_serving(False)
        if not await self.service.wait_idle(grace):
            log.warning("grace period over with %d requests in flight", self.service.inflight)
        await self._stop_grpc(GRPC_STOP_S)
        if self._uvicorn is not None:
            self._uvicorn.should_exit = True

    async def _stop_grpc(self, grace_s: float) -> None:
        if self.grpc is not None and not self._grpc_stopped:
            self._grpc_stopped = True
            await self.grpc.stop(grace_s)


def _uvicorn_server_class() -> type[uvicorn.Server]:
    import uvicorn

    class Server(uvicorn.Server):
        """uvicorn without its own signal handlers: `Application` drains first, then tells it to exit."""

        @contextlib.contextmanager
        def capture_signals(self) -> Iterator[None]:
            yield

    return Server


def _Server(config: uvicorn.Config) -> uvicorn.Server:  # noqa: N802 - a class factory
    return _uvicorn_server_class()(config)


def bind_socket(host: str, port: int) -> socket.socket:
    """A listening TCP socket on host:port (0 picks a free port).

    The protocol is named (IPPROTO_TCP) so that asyncio sets TCP_NODELAY on accepted connections; with proto 0
    it does not, and a response written as headers then body waits 40 ms for the client's delayed ACK.
    """
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    sock.bind((host, port))
    sock.listen(2048)
    sock.setblocking(False)
    return sock


def serve(host: str | None = None, http_port: int | None = None, grpc_port: int | None = None) -> int:
    """Run the service until SIGTERM / SIGINT; flags given here override `TRAJPLAN_*` variables. Exit code."""
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s",
                        stream=sys.stderr)
    try:
        settings = Settings.load(host=host, http_port=http_port, grpc_port=grpc_port)
    except ValidationError as exc:
        for line in setting_errors(exc):
            print(f"trajplan: {line}", file=sys.stderr)
        return 2
    try:
        sock = bind_socket(settings.host, settings.http_port)
    except OSError as exc:
        print(f"trajplan: cannot bind {settings.host}:{settings.http_port}: {exc.strerror}", file=sys.stderr)
        return 2
    return asyncio.run(_serve(Application(settings), sock))


async def _serve(application: Application, sock: socket.socket) -> int:
    loop = asyncio.get_running_loop()
    for signum in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(signum, application.request_shutdown)
    try:
        await application.run(sock)
    finally:
        sock.close()
    return application.exit_code
