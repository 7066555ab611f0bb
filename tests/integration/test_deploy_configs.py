"""Deployment files, checked without a Docker engine or a cluster: docker/compose.yml, docker/envoy.yaml,
docker/prometheus.yml and the Grafana provisioning parse and name each other consistently (services, ports,
mounted files); the Dockerfile's pins, user, HEALTHCHECK and ENTRYPOINT are sound, it installs the serving
dependencies only and runs the README's command; deploy/kubernetes validates against the Kubernetes schemas and
agrees with the image (ports, user, probes, drain time); and the ENTRYPOINT, run outside the container as written
(loopback host, free ports) with every package outside the serving dependencies unimportable, serves: /readyz,
the HEALTHCHECK command, a short real load test over REST and gRPC, and a /metrics scrape that holds every metric
the Grafana dashboard queries."""

from __future__ import annotations

import asyncio
import inspect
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

import kubernetes_validate
import pytest
import yaml
from dependencies import EXTRAS, PROJECT, ROOT, closure, extras, serving, serving_only_env
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from trajplan import main
from trajplan.config import Settings
from trajplan.metrics import Metrics
from trajplan.runtime.workers import WorkerPool

DOCKER = ROOT / "docker"
KUBERNETES = ROOT / "deploy" / "kubernetes"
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


def constraint_pins() -> dict[str, str]:
    pins = {}
    for line in (DOCKER / "constraints.txt").read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, _, version = line.partition("==")
            assert version, f"not an exact pin: {line}"
            assert canonicalize_name(name) not in pins, f"pinned twice: {name}"
            pins[canonicalize_name(name)] = version
    return pins


def test_constraints_pin_every_dependency_of_every_group_within_pyproject() -> None:
    pins = constraint_pins()
    groups = {"serving": PROJECT["dependencies"], **EXTRAS}
    for group, specs in groups.items():
        for requirement in map(Requirement, specs):
            name = canonicalize_name(requirement.name)
            if name == "trajplan":
                assert requirement.extras <= set(EXTRAS), f"[{group}] names an unknown extra: {requirement}"
                continue
            assert name in pins, f"[{group}] {name} is not pinned in docker/constraints.txt"
            within = requirement.specifier.contains(pins[name], prereleases=True)
            assert within, f"{name}=={pins[name]} vs {requirement}"
        unpinned = sorted(set(closure(specs)) - set(pins))
        assert not unpinned, f"[{group}] pulls in packages docker/constraints.txt does not pin: {unpinned}"
    stale = sorted(set(pins) - serving() - extras())
    assert not stale, f"docker/constraints.txt pins packages no group needs: {stale}"


def test_the_serving_dependencies_are_only_what_serving_needs() -> None:
    serving_names = {canonicalize_name(Requirement(spec).name) for spec in PROJECT["dependencies"]}
    for package in ("toppra", "ruckig", "pymoo", "matplotlib", "tqdm", "httpx"):
        assert package not in serving(), f"{package} is in the serving closure"
        assert any(package in {canonicalize_name(Requirement(s).name) for s in group} for group in EXTRAS.values())
    assert {"fastapi", "grpcio", "torch", "pin"} <= serving_names
    dev = {Requirement(spec).name: Requirement(spec) for spec in EXTRAS["dev"]}
    assert dev["trajplan"].extras == set(EXTRAS) - {"dev"}  # the README's `.[dev]` installs what the tests need


def test_the_image_installs_the_serving_dependencies_only() -> None:
    """The build stage installs pyproject's [project.dependencies] under the pins, then the package without
    dependencies; torch comes from the CPU index without its own (those come pinned from the second install)."""
    runs = [args for kw, args in dockerfile_instructions() if kw == "RUN"]
    installs = [run for run in runs if "pip install" in run]
    assert len(installs) == 3, installs
    torch_cpu, dependencies, package = installs
    assert "--no-deps --index-url https://download.pytorch.org/whl/cpu torch==2.13.0" in torch_cpu
    assert "['project']['dependencies']" in dependencies
    assert "-c /tmp/constraints.txt -r /tmp/serving.txt" in dependencies
    assert "--no-deps" in package and package.rstrip().endswith("pip check")
    assert not re.search(r"\.\[|trajplan\[|-r /tmp/constraints", " ".join(runs)), "an extra or every pin is installed"
    assert "TRAJPLAN_MODEL_DIR" not in _image_env()  # the model ships inside the installed package


def test_the_image_runs_the_readmes_serve_command() -> None:
    readme = (ROOT / "README.md").read_text()
    first_block = readme.split("```bash\n", 1)[1].split("```", 1)[0]
    (line,) = [line for line in first_block.splitlines() if line.startswith("trajplan serve")]
    assert entrypoint() == shlex.split(line.split("#", 1)[0])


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


def test_links_in_the_package_resolve_in_the_build_stage() -> None:
    """service/trajplan/model_store links to model_store/: the build stage copies both to the same places, so
    the package it installs holds the model's files (the wheel test in test_install.py builds from them)."""
    stages = [i for i, (kw, _) in enumerate(dockerfile_instructions()) if kw == "FROM"]
    copies = {}  # source -> destination, relative to the build stage's WORKDIR (/src)
    for keyword, args in dockerfile_instructions()[stages[0] : stages[1]]:
        if keyword == "COPY":
            *sources, destination = shlex.split(args)
            copies.update({source.rstrip("/"): destination.rstrip("/") or "." for source in sources})
    links = [Path(folder, name) for folder, dirs, files in os.walk(ROOT / "service") for name in dirs + files
             if Path(folder, name).is_symlink()]
    assert [link.relative_to(ROOT) for link in links] == [Path("service/trajplan/model_store")]
    assert copies["service"] == "service"
    for link in links:
        target = str(link.resolve().relative_to(ROOT))
        assert copies.get(target) == target, f"{link} points at {target}, which the build stage does not copy there"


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
    defined = exported_names(Metrics().registry.collect())
    missing = queried_metrics() - defined - PROMETHEUS_SYNTHESISED
    assert not missing, f"the dashboard queries metrics the service does not define: {sorted(missing)}"


# ---------------------------------------------------------------------------------------------- Kubernetes

OLDEST_KUBERNETES = "1.27.0"  # the oldest release the manifests are checked against (docs/deployment.md)
# The main process's share of a replica's memory: 404 MiB resident after 80 REST plans with the shipped model
# (2 workers of about 140 MiB each beside it), measured with `ps -o rss` on `trajplan serve`; 512 MiB allowed.
MAIN_PROCESS_MIB = 512


def kubernetes_documents() -> dict[tuple[str, str], dict]:
    """{(kind, name): manifest} of every resource deploy/kubernetes/kustomization.yaml lists."""
    documents = {}
    for name in yaml.safe_load((KUBERNETES / "kustomization.yaml").read_text())["resources"]:
        for document in yaml.safe_load_all((KUBERNETES / name).read_text()):
            documents[(document["kind"], document["metadata"]["name"])] = document
    return documents


def _pod(documents: dict) -> dict:
    return documents[("Deployment", "trajplan")]["spec"]["template"]


def _container(documents: dict) -> dict:
    (container,) = _pod(documents)["spec"]["containers"]
    return container


def _settings_of(container: dict) -> Settings:
    """The settings the container's TRAJPLAN_* environment gives, checked as the service checks them at start."""
    values = {e["name"].removeprefix("TRAJPLAN_").lower(): e["value"] for e in container["env"]}
    assert all(e["name"].startswith("TRAJPLAN_") for e in container["env"])
    return Settings(**values)


def _mebibytes(quantity: str) -> float:
    number, unit = re.fullmatch(r"(\d+(?:\.\d+)?)(Mi|Gi)", quantity).groups()
    return float(number) * {"Mi": 1, "Gi": 1024}[unit]


def test_kustomization_lists_every_manifest() -> None:
    listed = yaml.safe_load((KUBERNETES / "kustomization.yaml").read_text())["resources"]
    assert sorted(listed) == sorted(p.name for p in KUBERNETES.glob("*.yaml") if p.name != "kustomization.yaml")
    assert sorted(kind for kind, _ in kubernetes_documents()) == [
        "ConfigMap", "Deployment", "HorizontalPodAutoscaler", "PodDisruptionBudget", "Service", "Service"
    ]


@pytest.mark.parametrize("version", [OLDEST_KUBERNETES, kubernetes_validate.latest_version()])
def test_manifests_validate_against_the_kubernetes_schemas(version: str) -> None:
    for (kind, name), document in kubernetes_documents().items():
        try:
            kubernetes_validate.validate(document, version, strict=True)
        except kubernetes_validate.ValidationError as error:
            pytest.fail(f"{kind} {name} (Kubernetes {version}) at {list(error.path)}: {error.message}")


def test_the_deployment_runs_the_image_as_built(compose: dict) -> None:
    documents = kubernetes_documents()
    pod, container = _pod(documents), _container(documents)
    assert container["image"] == compose["services"]["planner"]["image"] == f"trajplan:{PROJECT['version']}"
    assert "command" not in container and "args" not in container  # the image's ENTRYPOINT, the README's command
    ports = {port["name"]: port["containerPort"] for port in container["ports"]}
    assert ports == {"http": HTTP_PORT, "grpc": GRPC_PORT}
    assert set(ports.values()) == {int(port) for port in _one("EXPOSE").split()}
    uid, gid = (int(part) for part in _one("USER").split(":"))
    security = pod["spec"]["securityContext"]
    assert security["runAsNonRoot"] and (security["runAsUser"], security["runAsGroup"]) == (uid, gid)
    selector = documents[("Deployment", "trajplan")]["spec"]["selector"]["matchLabels"]
    assert selector.items() <= pod["metadata"]["labels"].items()


def test_probes_are_the_services_health_endpoints() -> None:
    container = _container(kubernetes_documents())
    for probe, path in (("startupProbe", "/readyz"), ("readinessProbe", "/readyz"), ("livenessProbe", "/livez")):
        assert container[probe]["httpGet"] == {"path": path, "port": "http"}, probe
    startup = container["startupProbe"]
    start_s = startup["periodSeconds"] * startup["failureThreshold"]
    assert start_s >= _settings_of(container).worker_start_timeout_s  # a replica may take that long to be ready
    healthcheck = _one("HEALTHCHECK")
    assert f"--start-period={start_s:g}s" in healthcheck  # the image's own probe allows the same


def test_the_environment_is_valid_settings_that_fit_the_limits() -> None:
    container = _container(kubernetes_documents())
    settings = _settings_of(container)
    limits, requests = container["resources"]["limits"], container["resources"]["requests"]
    assert settings.workers <= float(limits["cpu"])  # the default would count the node's cores, not the limit
    assert settings.worker_max_rss_mb > 0  # a worker past it is replaced before the pod's limit is reached
    assert settings.workers * settings.worker_max_rss_mb + MAIN_PROCESS_MIB <= _mebibytes(limits["memory"])
    assert _mebibytes(requests["memory"]) <= _mebibytes(limits["memory"]) and requests["cpu"] == limits["cpu"]


def test_compose_planner_fits_its_memory_limit(compose: dict) -> None:
    planner = compose["services"]["planner"]
    values = {name.removeprefix("TRAJPLAN_").lower(): re.sub(r"^\$\{\w+:-(.*)\}$", r"\1", str(value))
              for name, value in planner["environment"].items()}  # ${VAR:-default}: the default
    settings = Settings(**values)
    limit = planner["deploy"]["resources"]["limits"]["memory"]
    assert limit.endswith("g") and settings.workers <= float(planner["deploy"]["resources"]["limits"]["cpus"])
    assert settings.workers * settings.worker_max_rss_mb + MAIN_PROCESS_MIB <= float(limit[:-1]) * 1024


def _uvicorn_pauses_s() -> float:
    """uvicorn's own sleeps between `should_exit` and its wait for the connections: main_loop's tick and the pause
    in Server.shutdown, read from the installed uvicorn's source."""
    import uvicorn.server

    total = 0.0
    for method in (uvicorn.server.Server.main_loop, uvicorn.server.Server.shutdown):
        sleeps = re.findall(r"asyncio\.sleep\(([\d.]+)\)", inspect.getsource(method))
        assert sleeps, f"no asyncio.sleep in uvicorn's {method.__name__}: recount the shutdown budget"
        total += float(sleeps[0])
    return total


def shutdown_budget_s(grace_period_s: float) -> float:
    """The longest `trajplan serve` takes from SIGTERM to exit, from the code (trajplan.main's docstring): the
    drain, the gRPC server's grace, uvicorn's pauses and its graceful-shutdown timeout (set by Application.run),
    then WorkerPool.stop's timeout (a worker still alive after it is killed)."""
    workers_stop_s = inspect.signature(WorkerPool.stop).parameters["timeout_s"].default
    return grace_period_s + main.GRPC_STOP_S + _uvicorn_pauses_s() + main.HTTP_STOP_S + workers_stop_s


def test_the_application_gives_uvicorn_the_budgeted_timeout() -> None:
    """uvicorn's graceful-shutdown timeout is the one budgeted, whatever the grace period."""
    application = main.Application(Settings(grace_period_s=20))
    captured: dict[str, Any] = {}

    class Stop(Exception):
        pass

    def server(config: Any) -> Any:
        captured["config"] = config
        raise Stop

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(main, "_Server", server)
        with pytest.raises(Stop), socket.socket() as sock:
            sock.bind(("127.0.0.1", 0))
            asyncio.run(application.run(sock))
    assert captured["config"].timeout_graceful_shutdown == main.HTTP_STOP_S


def test_termination_grace_covers_the_prestop_wait_and_the_drain(compose: dict) -> None:
    """SIGKILL comes terminationGracePeriodSeconds after the pod is told to stop: after preStop, SIGTERM starts
    the shutdown, whose longest duration `shutdown_budget_s` adds up from the code."""
    documents = kubernetes_documents()
    container = _container(documents)
    command = container["lifecycle"]["preStop"]["exec"]["command"]
    assert command[0] == "sleep" and len(command) == 2
    budget_s = shutdown_budget_s(_settings_of(container).grace_period_s)
    assert float(command[1]) + budget_s <= _pod(documents)["spec"]["terminationGracePeriodSeconds"]
    compose_grace = compose["services"]["planner"]["stop_grace_period"]
    default_grace_s = Settings.model_fields["grace_period_s"].default  # compose leaves it at the default
    assert float(compose_grace.removesuffix("s")) >= shutdown_budget_s(default_grace_s)


def test_services_reach_rest_and_every_grpc_pod() -> None:
    documents = kubernetes_documents()
    labels = _pod(documents)["metadata"]["labels"]
    rest, grpc = documents[("Service", "trajplan")]["spec"], documents[("Service", "trajplan-grpc")]["spec"]
    for spec, port, name in ((rest, HTTP_PORT, "http"), (grpc, GRPC_PORT, "grpc")):
        assert spec["selector"].items() <= labels.items()
        assert [(p["port"], p["targetPort"]) for p in spec["ports"]] == [(port, name)]
    assert rest.get("clusterIP") is None and grpc["clusterIP"] == "None"  # gRPC headless: a DNS record per pod


def test_the_autoscaler_and_the_disruption_budget_keep_replicas() -> None:
    documents = kubernetes_documents()
    deployment = documents[("Deployment", "trajplan")]
    assert "replicas" not in deployment["spec"]  # the autoscaler owns the count; an apply would reset it
    hpa = documents[("HorizontalPodAutoscaler", "trajplan")]["spec"]
    assert hpa["scaleTargetRef"] == {"apiVersion": "apps/v1", "kind": "Deployment", "name": "trajplan"}
    (metric,) = hpa["metrics"]
    assert metric["resource"]["name"] == "cpu" and metric["resource"]["target"]["type"] == "Utilization"
    pdb = documents[("PodDisruptionBudget", "trajplan")]["spec"]
    assert pdb["selector"] == deployment["spec"]["selector"]
    assert 2 <= hpa["minReplicas"] <= hpa["maxReplicas"] and pdb["maxUnavailable"] < hpa["minReplicas"]


def test_the_prometheus_scrape_job_finds_the_pods_the_dashboard_selects() -> None:
    documents = kubernetes_documents()
    config = yaml.safe_load(documents[("ConfigMap", "trajplan-prometheus-scrape")]["data"]["trajplan.yml"])
    (job,) = config["scrape_configs"]
    assert all('job="trajplan"' in expr for expr in dashboard_queries() if "trajplan_" in expr)
    assert job["job_name"] == "trajplan" and job["metrics_path"] == "/metrics"
    assert job["kubernetes_sd_configs"] == [{"role": "pod"}]
    keep = {rule["source_labels"][0]: rule["regex"] for rule in job["relabel_configs"] if rule.get("action") == "keep"}
    pod_labels = _pod(documents)["metadata"]["labels"]
    (label,) = [key for key in keep if key.startswith("__meta_kubernetes_pod_label_")]
    name = label.removeprefix("__meta_kubernetes_pod_label_")
    assert [value for key, value in pod_labels.items() if re.sub(r"[^a-zA-Z0-9_]", "_", key) == name] == [keep[label]]
    ports = {port["name"]: port["containerPort"] for port in _container(documents)["ports"]}
    assert ports[keep["__meta_kubernetes_pod_container_port_name"]] == HTTP_PORT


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
    """The Dockerfile's ENV of the final stage, but PATH."""
    env: dict[str, str] = {}
    stages = [i for i, (kw, _) in enumerate(dockerfile_instructions()) if kw == "FROM"]
    for keyword, args in dockerfile_instructions()[stages[-1] :]:
        if keyword == "ENV":
            env.update(part.split("=", 1) for part in shlex.split(args))
    env.pop("PATH", None)
    return env


class Served:
    def __init__(self, process: subprocess.Popen, http_port: int, grpc_port: int, log: Path) -> None:
        self.process, self.http_port, self.grpc_port, self.log = process, http_port, grpc_port, log

    @property
    def http(self) -> str:
        return f"http://127.0.0.1:{self.http_port}"


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    """The ENTRYPOINT as written, with the host narrowed to loopback and the ports moved to free ones, run from
    an empty folder with what only the extras install unimportable (the image holds the serving dependencies)."""
    command = entrypoint()
    http_port, grpc_port = _free_port(), _free_port()
    command[command.index("--host") + 1] = "127.0.0.1"
    command[command.index("--http-port") + 1] = str(http_port)
    command[command.index("--grpc-port") + 1] = str(grpc_port)
    folder = tmp_path_factory.mktemp("serve")
    log = folder / "serve.log"
    env = serving_only_env(folder / "serving_only", {**os.environ, **_image_env()})
    env.pop("TRAJPLAN_MODEL_DIR", None)  # the model store installed with the package, as in the image
    with log.open("wb") as sink:
        process = subprocess.Popen(command, stdout=sink, stderr=subprocess.STDOUT, env=env, cwd=folder)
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
    status, body = _get(served.http + "/readyz")
    assert status == 200
    default = (ROOT / "model_store" / "kinova_gen3_6dof" / "DEFAULT").read_text().strip()
    assert json.loads(body)["model_version"] == default  # found from an empty folder, TRAJPLAN_MODEL_DIR unset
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
