"""Deployment files, checked without a Docker engine: docker/compose.yml, docker/envoy.yaml, docker/prometheus.yml
and the Grafana provisioning parse and name each other consistently (services, ports, mounted files); the
Dockerfile's pins, user, HEALTHCHECK and ENTRYPOINT are sound, and the ENTRYPOINT, run outside the container as
written (loopback host, free ports), serves: /readyz, the HEALTHCHECK command, a short real load test over REST
and gRPC, and a /metrics scrape that holds every metric the Grafana dashboard queries."""

from __future__ import annotations

import json
import os
import re
import shlex
import socket
import subprocess
import sys
import time
import tomllib
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
DOCKER = ROOT / "docker"
HTTP_PORT, GRPC_PORT = 8000, 50051


def _yaml(name: str) -> Any:
    return yaml.safe_load((DOCKER / name).read_text())


@pytest.fixture(scope="module")
def compose() -> dict:
    return _yaml("compose.yml")


@pytest.fixture(scope="module")
def envoy() -> dict:
    return _yaml("envoy.yaml")


@pytest.fixture(scope="module")
def prometheus() -> dict:
    return _yaml("prometheus.yml")


# ---------------------------------------------------------------------------------------------- Dockerfile


def dockerfile_instructions() -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) in order, continuation lines joined, comments dropped."""
    instructions, pending = [], ""
    for raw in (DOCKER / "Dockerfile").read_text().splitlines():
        line = raw.strip()
        if not pending and (not line or line.startswith("#")):
            continue
        if line.endswith("\\"):
            pending += line[:-1] + " "
            continue
        line, pending = pending + line, ""
        keyword, _, rest = line.partition(" ")
        instructions.append((keyword.upper(), rest.strip()))
    return instructions


def _one(keyword: str) -> str:
    found = [args for kw, args in dockerfile_instructions() if kw == keyword]
    assert len(found) == 1, f"expected one {keyword}, found {len(found)}"
    return found[0]


def entrypoint() -> list[str]:
    command = json.loads(_one("ENTRYPOINT"))  # exec form: a JSON array, so no shell mangles signals
    assert isinstance(command, list) and all(isinstance(part, str) for part in command)
    return command


def _flag(command: list[str], name: str) -> str:
    return command[command.index(name) + 1]


def test_entrypoint_is_trajplan_serve_on_all_interfaces_with_both_ports() -> None:
    command = entrypoint()
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert command[:2] == ["trajplan", "serve"] and "trajplan" in scripts
    assert _flag(command, "--host") == "0.0.0.0"
    assert int(_flag(command, "--http-port")) == HTTP_PORT
    assert int(_flag(command, "--grpc-port")) == GRPC_PORT
    exposed = {int(port.split("/")[0]) for port in _one("EXPOSE").split()}
    assert exposed == {HTTP_PORT, GRPC_PORT}
    assert not [kw for kw, _ in dockerfile_instructions() if kw == "CMD"]  # nothing appended to the entry point


def test_entrypoint_flags_are_the_clis() -> None:
    """The ENTRYPOINT's flags as the installed `trajplan` command parses them (its --help)."""
    command = entrypoint()
    result = subprocess.run([*command[:2], "--help"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    for flag in (part for part in command[2:] if part.startswith("--")):
        assert flag in result.stdout


def test_image_is_pinned_non_root_and_cpu_only() -> None:
    instructions = dockerfile_instructions()
    base_images = [re.sub(r"^ARG ", "", args) for kw, args in instructions if kw == "ARG"]
    base = next(a.split("=", 1)[1] for a in base_images if a.startswith("PYTHON_IMAGE="))
    assert re.fullmatch(r"python:3\.11\.\d+-slim(-\w+)?", base), base  # version-pinned slim, never :latest
    assert all(args.split()[0] == "${PYTHON_IMAGE}" for kw, args in instructions if kw == "FROM")
    user = _one("USER").split(":")[0]
    assert user not in ("root", "0")
    runs = " ".join(args for kw, args in instructions if kw == "RUN")
    assert "--index-url https://download.pytorch.org/whl/cpu torch==2.13.0" in runs
    assert "-c /tmp/constraints.txt" in runs
    healthcheck = _one("HEALTHCHECK")
    probe = json.loads(healthcheck[healthcheck.index("CMD") + 3 :])
    assert probe[:2] == ["python", "-c"]
    compile(probe[2], "<healthcheck>", "exec")
    assert f"http://127.0.0.1:{HTTP_PORT}/readyz" in probe[2]


def test_constraints_pin_every_runtime_dependency_within_pyproject() -> None:
    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    pins = {}
    for line in (DOCKER / "constraints.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, _, version = line.partition("==")
            assert version, f"not an exact pin: {line}"
            pins[canonicalize_name(name)] = version
    for spec in tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]:
        requirement = Requirement(spec)
        name = canonicalize_name(requirement.name)
        assert name in pins, f"{name} is not pinned in docker/constraints.txt"
        assert requirement.specifier.contains(pins[name], prereleases=True), f"{name}=={pins[name]} vs {spec}"


def test_copied_paths_exist_and_the_build_context_admits_them() -> None:
    ignore = [line.strip() for line in (ROOT / ".dockerignore").read_text().splitlines()]
    allowed = {line[1:].rstrip("/") for line in ignore if line.startswith("!")}
    assert "*" in ignore  # allow-list: nothing reaches the build context unless named
    for keyword, args in dockerfile_instructions():
        if keyword != "COPY" or "--from=" in args:
            continue
        *sources, _ = [part for part in shlex.split(args) if not part.startswith("--")]
        for source in sources:
            path = source.rstrip("/")
            assert any(path == a or path.startswith(a + "/") for a in allowed), f"{source} is dockerignored"
            assert (ROOT / path).exists(), f"COPY source {source} missing"


# ---------------------------------------------------------------------------------------------- compose


def _published(service: dict) -> dict[int, int]:
    """{host port: container port} of a compose service's `ports`."""
    mapping = {}
    for entry in service.get("ports", []):
        parts = str(entry).split(":")
        mapping[int(parts[-2])] = int(parts[-1].split("/")[0])
    return mapping


def _mounts(service: dict) -> dict[str, Path]:
    """{container path: host path} of the bind mounts (relative to docker/) of a compose service."""
    mounts = {}
    for volume in service.get("volumes", []):
        source, target = volume.split(":")[:2]
        if source.startswith("."):
            mounts[target] = (DOCKER / source).resolve()
    return mounts


def test_compose_services_and_the_planner_scales(compose: dict) -> None:
    services = compose["services"]
    assert set(services) == {"planner", "lb", "prometheus", "grafana"}
    planner = services["planner"]
    assert "ports" not in planner and "container_name" not in planner  # `--scale planner=N` needs both absent
    assert {int(p) for p in planner["expose"]} == {HTTP_PORT, GRPC_PORT}
    assert (DOCKER / planner["build"]["context"] / planner["build"]["dockerfile"]).resolve() == DOCKER / "Dockerfile"
    assert services["lb"]["depends_on"]["planner"]["condition"] == "service_healthy"
    for name, service in services.items():
        for target, source in _mounts(service).items():
            assert source.exists(), f"{name}: {source} (mounted at {target}) missing"
        assert ":" in service.get("image", "x:y") and not service.get("image", "").endswith(":latest")


def test_envoy_balances_rest_and_grpc_per_request_over_every_replica(compose: dict, envoy: dict) -> None:
    lb = compose["services"]["lb"]
    config_path = lb["command"][lb["command"].index("-c") + 1]
    assert _mounts(lb)[config_path] == DOCKER / "envoy.yaml"
    listeners = {li["address"]["socket_address"]["port_value"]: li for li in envoy["static_resources"]["listeners"]}
    published = _published(lb)
    assert published[HTTP_PORT] == HTTP_PORT and published[GRPC_PORT] == GRPC_PORT
    assert set(published.values()) - {envoy["admin"]["address"]["socket_address"]["port_value"]} == set(listeners)
    clusters = {c["name"]: c for c in envoy["static_resources"]["clusters"]}
    routed = {}
    for port, listener in listeners.items():
        manager = listener["filter_chains"][0]["filters"][0]["typed_config"]
        assert manager["http_filters"][-1]["name"] == "envoy.filters.http.router"
        for host in manager["route_config"]["virtual_hosts"]:
            for route in host["routes"]:
                routed[port] = route["route"]["cluster"]
                assert routed[port] in clusters
        if port == GRPC_PORT:
            assert manager["codec_type"] in ("HTTP2", "AUTO")
    for port, name in routed.items():
        cluster = clusters[name]
        assert cluster["type"] == "STRICT_DNS"  # every A record a host, re-resolved: new replicas join
        assert cluster["lb_policy"] in ("LEAST_REQUEST", "ROUND_ROBIN", "RANDOM")
        endpoints = [
            e["endpoint"]["address"]["socket_address"]
            for e in cluster["load_assignment"]["endpoints"][0]["lb_endpoints"]
        ]
        assert endpoints == [{"address": "planner", "port_value": port}]  # container port = listener port
        options = cluster.get("typed_extension_protocol_options", {})
        http2 = "http2_protocol_options" in json.dumps(options)
        assert http2 == (port == GRPC_PORT)  # gRPC upstream over HTTP/2, REST over HTTP/1.1
        check = cluster["health_checks"][0]
        assert check.get("http_health_check", {}).get("path") == "/readyz" or "grpc_health_check" in check


def test_prometheus_discovers_every_replica_and_is_mounted(compose: dict, prometheus: dict) -> None:
    service = compose["services"]["prometheus"]
    flag = next(arg for arg in service["command"] if arg.startswith("--config.file="))
    assert _mounts(service)[flag.split("=", 1)[1]] == DOCKER / "prometheus.yml"
    jobs = {job["job_name"]: job for job in prometheus["scrape_configs"]}
    planner = jobs["trajplan"]
    assert planner.get("metrics_path", "/metrics") == "/metrics"
    (discovery,) = planner["dns_sd_configs"]
    assert discovery["names"] == ["planner"] and discovery["type"] == "A" and discovery["port"] == HTTP_PORT
    envoy_target = jobs["envoy"]["static_configs"][0]["targets"][0]
    host, port = envoy_target.split(":")
    assert host in compose["services"] and int(port) == 9901


def test_grafana_provisioning_points_at_prometheus_and_the_dashboard(compose: dict) -> None:
    grafana = compose["services"]["grafana"]
    mounts = _mounts(grafana)
    provisioning = mounts["/etc/grafana/provisioning"]
    (datasource,) = yaml.safe_load((provisioning / "datasources" / "prometheus.yml").read_text())["datasources"]
    assert datasource["type"] == "prometheus" and datasource["url"] == "http://prometheus:9090"
    assert 9090 in _published(compose["services"]["prometheus"]).values()
    (provider,) = yaml.safe_load((provisioning / "dashboards" / "trajplan.yml").read_text())["providers"]
    dashboards_dir = mounts[provider["options"]["path"]]
    assert (dashboards_dir / "trajplan.json").is_file()
    home = grafana["environment"]["GF_DASHBOARDS_DEFAULT_HOME_DASHBOARD_PATH"]
    assert home.startswith(provider["options"]["path"] + "/")
    assert (dashboards_dir / Path(home).name).is_file()
    dashboard = json.loads((dashboards_dir / "trajplan.json").read_text())
    uids = {t["datasource"]["uid"] for p in dashboard["panels"] for t in p["targets"]}
    uids |= {p["datasource"]["uid"] for p in dashboard["panels"]}
    assert uids == {datasource["uid"]}


# ---------------------------------------------------------------------------------------------- dashboard metrics


def dashboard_queries() -> list[str]:
    dashboard = json.loads((DOCKER / "grafana" / "dashboards" / "trajplan.json").read_text())
    return [target["expr"] for panel in dashboard["panels"] for target in panel["targets"]]


def queried_metrics() -> set[str]:
    names = set()
    for expr in dashboard_queries():
        names |= set(re.findall(r"\b([a-zA-Z_:][a-zA-Z0-9_:]*)\{", expr))
        assert not re.findall(r"\btrajplan_\w+\b(?!\{)", expr), f"selector without labels: {expr}"
    return names


PROMETHEUS_SYNTHESISED = {"up"}


def test_dashboard_covers_the_issues_panels() -> None:
    queries = " ".join(dashboard_queries())
    assert "histogram_quantile" in queries
    assert re.search(
        r"histogram_quantile\([^,]+, sum by \(le, stage\) \(rate\(trajplan_stage_duration_seconds_bucket", queries
    )
    assert "trajplan_request_duration_seconds_bucket" in queries
    assert "trajplan_request_duration_seconds_count" in queries  # request rate
    assert "trajplan_inference_batch_size_bucket" in queries
    assert "queue_depth" in queries


def exported_names(families: Any) -> set[str]:
    """Sample names a Prometheus scrape would hold for these metric families (prometheus_client's)."""
    suffixes = {
        "histogram": ("_bucket", "_sum", "_count"),
        "counter": ("_total",),
        "gauge": ("",),
        "summary": ("_sum", "_count", ""),
    }
    names = set()
    for family in families:
        names |= {family.name + suffix for suffix in suffixes.get(family.type, ("",))}
        names |= {sample.name for sample in family.samples}
    return names


def test_dashboard_metrics_are_defined_by_the_service() -> None:
    """Against the service's own metric definitions (trajplan.metrics); the live scrape below checks a server."""
    metrics = pytest.importorskip("trajplan.metrics")
    defined = exported_names(metrics.Metrics().registry.collect())
    missing = queried_metrics() - defined - PROMETHEUS_SYNTHESISED
    assert not missing, f"the dashboard queries metrics the service does not define: {sorted(missing)}"


# ---------------------------------------------------------------------------------------------- the entry point, run


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _get(url: str, timeout: float = 2.0) -> tuple[int, bytes]:
    try:
        with urllib.request.urlopen(url, timeout=timeout) as response:
            return response.status, response.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read()


def _image_env() -> dict[str, str]:
    """The Dockerfile's ENV of the final stage, with /app paths mapped to the repository."""
    env: dict[str, str] = {}
    stages = [i for i, (kw, _) in enumerate(dockerfile_instructions()) if kw == "FROM"]
    for keyword, args in dockerfile_instructions()[stages[-1] :]:
        if keyword == "ENV":
            env.update(part.split("=", 1) for part in shlex.split(args))
    env.pop("PATH", None)
    if "TRAJPLAN_MODEL_DIR" in env:  # the image's path of the shipped model store, here in the checkout
        env["TRAJPLAN_MODEL_DIR"] = str(ROOT / Path(env["TRAJPLAN_MODEL_DIR"]).relative_to("/app"))
    return env


class Served:
    def __init__(self, process: subprocess.Popen, http_port: int, grpc_port: int, log: Path) -> None:
        self.process, self.http_port, self.grpc_port, self.log = process, http_port, grpc_port, log

    @property
    def http(self) -> str:
        return f"http://127.0.0.1:{self.http_port}"


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    """The ENTRYPOINT as written, with the host narrowed to loopback and the ports moved to free ones."""
    pytest.importorskip("trajplan.main", reason="the service (trajplan serve) has not landed")
    command = entrypoint()
    http_port, grpc_port = _free_port(), _free_port()
    command[command.index("--host") + 1] = "127.0.0.1"
    command[command.index("--http-port") + 1] = str(http_port)
    command[command.index("--grpc-port") + 1] = str(grpc_port)
    log = tmp_path_factory.mktemp("serve") / "serve.log"
    env = {**os.environ, **_image_env()}
    with log.open("wb") as sink:
        process = subprocess.Popen(command, stdout=sink, stderr=subprocess.STDOUT, env=env, cwd=ROOT)
    server = Served(process, http_port, grpc_port, log)
    try:
        deadline = time.monotonic() + 180
        while True:
            if process.poll() is not None:
                pytest.fail(f"trajplan serve exited {process.returncode}:\n{log.read_text()[-3000:]}")
            try:
                if _get(server.http + "/readyz")[0] == 200:
                    break
            except OSError:
                pass
            if time.monotonic() > deadline:
                pytest.fail(f"/readyz not 200 within 180 s:\n{log.read_text()[-3000:]}")
            time.sleep(0.25)
        yield server
    finally:
        process.terminate()
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=10)


def test_served_entrypoint_is_live_ready_and_passes_its_healthcheck(served: Served) -> None:
    assert _get(served.http + "/livez")[0] == 200
    assert _get(served.http + "/readyz")[0] == 200
    healthcheck = _one("HEALTHCHECK")
    probe = json.loads(healthcheck[healthcheck.index("CMD") + 3 :])
    code = probe[2].replace(f"127.0.0.1:{HTTP_PORT}", f"127.0.0.1:{served.http_port}")
    assert subprocess.run([sys.executable, "-c", code], timeout=30).returncode == 0


@pytest.mark.parametrize("protocol", ["rest", "grpc"])
def test_short_real_load_test(served: Served, protocol: str, tmp_path: Path) -> None:
    """A few seconds at a low rate, through `python -m loadtest` as an operator runs it."""
    port = served.http_port if protocol == "rest" else served.grpc_port
    out = tmp_path / protocol
    command = [
        sys.executable,
        "-m",
        "loadtest",
        "--target",
        f"127.0.0.1:{port}",
        "--protocol",
        protocol,
        "--rate",
        "4",
        "--duration",
        "2",
        "--out",
        str(out),
        "--waypoints",
        "12",
        "--warmup",
        "2",
    ]
    result = subprocess.run(command, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sent"] == 8 and summary["ok"] == 8 and summary["errors"] == 0, summary
    assert 0 < summary["latency_ms"]["p50"] <= summary["latency_ms"]["p99"] <= summary["latency_ms"]["max"]
    assert (out / "latency.png").is_file()


def test_scraped_metrics_hold_every_dashboard_metric(served: Served) -> None:
    """A real scrape, after traffic over both protocols (labelled histograms appear once observed)."""
    from prometheus_client.parser import text_string_to_metric_families

    body = json.dumps(
        {"waypoints": [[0, 0, 0, 0, 0, 0], [0.4, 0.2, -0.3, 0.3, 0.1, 0.5], [0.8, -0.1, 0.2, 0.6, -0.2, 1.0]]}
    ).encode()
    request = urllib.request.Request(served.http + "/plan", body, {"content-type": "application/json"})
    with urllib.request.urlopen(request, timeout=60) as response:
        assert response.status == 200
    status, text = _get(served.http + "/metrics")
    assert status == 200
    families = list(text_string_to_metric_families(text.decode()))
    exported = exported_names(families)
    missing = queried_metrics() - exported - PROMETHEUS_SYNTHESISED
    assert not missing, f"the dashboard queries metrics this server does not export: {sorted(missing)}"
    labels: dict[str, set[str]] = {}
    for family in families:
        for sample in family.samples:
            labels.setdefault(sample.name, set()).update(sample.labels)
    for expr in dashboard_queries():  # every `by (...)` label exists on the metric it groups
        for grouping, metric in re.findall(r"by \(([^)]*)\) \(\w+\((trajplan_\w+)\{", expr):
            if metric in labels:
                wanted = {label.strip() for label in grouping.split(",")}
                assert wanted <= labels[metric] | {"le"}, (expr, labels[metric])
    stages = {s.labels.get("stage") for f in families for s in f.samples if s.name.startswith("trajplan_stage")}
    assert "sqp" in stages, stages


def test_served_grpc_health_is_what_envoy_probes(served: Served, envoy: dict) -> None:
    """envoy's `grpc_health_check` asks grpc.health.v1 for the overall service ("" unless a name is set)."""
    import grpc
    from grpc_health.v1 import health_pb2, health_pb2_grpc

    (cluster,) = [c for c in envoy["static_resources"]["clusters"] if "grpc_health_check" in c["health_checks"][0]]
    service = cluster["health_checks"][0]["grpc_health_check"].get("service_name", "")
    with grpc.insecure_channel(f"127.0.0.1:{served.grpc_port}") as channel:
        reply = health_pb2_grpc.HealthStub(channel).Check(health_pb2.HealthCheckRequest(service=service), timeout=10)
    assert reply.status == health_pb2.HealthCheckResponse.SERVING
