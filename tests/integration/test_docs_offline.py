"""Swagger UI (/docs) and ReDoc (/redoc) render with no network beyond the server: headless chromium loads each
page from a real server on port 0 and its rendered DOM must list every operation of the OpenAPI document.

The outside network is blocked inside chromium, not around the process: every host name resolves to nothing
(`--host-resolver-rules`) and every request that is not loopback goes to a proxy on a closed port, so a script
from a CDN (by name or by address) cannot load. A network namespace would need privileges CI containers lack.
A control page, FastAPI's stock /docs (its scripts on a CDN), must render nothing under the same flags: that is
what shows the block holds and that this test can fail. Chromium is a CI requirement (.ci/run installs it); when
it is missing the test fails and says so."""

from __future__ import annotations

import re
import shutil
import subprocess
import threading
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
import uvicorn
from fastapi import FastAPI
from service_harness import RunningServer, settings
from trajplan.main import bind_socket

VIRTUAL_TIME_BUDGET_MS = 15_000  # virtual time the page gets to load and render (no wall-clock sleep)
OFFLINE_FLAGS = [
    "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
    "--proxy-server=127.0.0.1:9",  # loopback bypasses a proxy implicitly; everything else meets a closed port
]


def chromium() -> str:
    found = shutil.which("chromium") or shutil.which("chromium-browser")
    if found is None:
        pytest.fail("chromium is not installed: apt-get install -y --no-install-recommends chromium (.ci/run does)")
    return found


def rendered_dom(url: str, profile: Path) -> str:
    """The DOM of `url` after chromium ran its scripts offline for VIRTUAL_TIME_BUDGET_MS of virtual time."""
    command = [
        chromium(), "--headless", "--no-sandbox",  # --no-sandbox: CI runs as root, where the sandbox cannot start
        "--disable-gpu", "--no-first-run", f"--user-data-dir={profile}", *OFFLINE_FLAGS,
        f"--virtual-time-budget={VIRTUAL_TIME_BUDGET_MS}", "--dump-dom", url,
    ]
    completed = subprocess.run(command, capture_output=True, text=True, timeout=180, check=False)
    assert completed.returncode == 0, completed.stderr[-2000:]
    return completed.stdout


@pytest.fixture(scope="module")
def server() -> Iterator[RunningServer]:
    running = RunningServer(settings()).start()
    yield running
    running.stop()


@pytest.fixture(scope="module")
def operations(server: RunningServer) -> list[tuple[str, str, str]]:
    """(method, path, summary) of every operation the server's OpenAPI document lists."""
    spec = httpx.get(f"{server.rest_url}/openapi.json", timeout=30).json()
    found = [(m.upper(), path, op["summary"]) for path, ops in spec["paths"].items() for m, op in ops.items()]
    assert ("POST", "/plan", "Plan a trajectory through the waypoints") in found
    return found


def test_swagger_ui_lists_every_operation_offline(
    server: RunningServer, operations: list[tuple[str, str, str]], tmp_path: Path
) -> None:
    dom = rendered_dom(f"{server.rest_url}/docs", tmp_path)
    for method, path, _ in operations:
        shown = rf'opblock-summary-method">{method}</span>.{{0,300}}?data-path="{re.escape(path)}"'
        assert re.search(shown, dom, flags=re.S), f"/docs does not list {method} {path}"


def test_redoc_lists_every_operation_offline(
    server: RunningServer, operations: list[tuple[str, str, str]], tmp_path: Path
) -> None:
    dom = rendered_dom(f"{server.rest_url}/redoc", tmp_path)
    for method, path, summary in operations:
        shown = rf'operation-type {method.lower()}">{method.lower()}</span><span[^>]*>{re.escape(summary)}<'
        assert re.search(shown, dom), f"/redoc does not list {method} {path} ({summary})"


def test_a_page_from_a_cdn_renders_nothing_under_the_same_block(tmp_path: Path) -> None:
    stock = FastAPI()  # FastAPI's own /docs: Swagger UI from cdn.jsdelivr.net

    @stock.post("/plan", summary="Plan a trajectory through the waypoints")
    def plan() -> dict[str, str]:
        return {}

    sock = bind_socket("127.0.0.1", 0)
    control = uvicorn.Server(uvicorn.Config(stock, log_level="warning"))
    thread = threading.Thread(target=control.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    try:
        port = sock.getsockname()[1]
        assert httpx.get(f"http://127.0.0.1:{port}/openapi.json", timeout=30).status_code == 200
        dom = rendered_dom(f"http://127.0.0.1:{port}/docs", tmp_path)
    finally:
        control.should_exit = True
        thread.join(30)
    assert "cdn.jsdelivr.net" in dom and "opblock-summary-method" not in dom
