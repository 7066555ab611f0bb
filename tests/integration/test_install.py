"""trajplan as installed, not as checked out: a wheel built from the sources, installed without dependencies into
a folder of its own and run from another directory, finds its shipped model and its entry points; serving imports
nothing outside the serving dependencies; a command whose extra is missing says which to install."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from dependencies import ROOT, modules_outside_serving, serving_only_env

# What the wheel is built from: the Dockerfile's build-stage sources and the load generator.
SOURCES = ("pyproject.toml", "README.md", "service", "model_store", "loadtest")
# the last joint held, as in every path the shipped model was trained on (one that turns it is planned from the
# heuristic start, with a note: test_cli_model.py)
REQUEST = {"waypoints": [[0, 0, 0, 0, 0, 1.0], [0.6, 0.3, -0.4, 0.5, 0.2, 1.0], [1.2, -0.2, 0.3, 1.0, -0.4, 1.0]],
           "warm_start": "model"}


def _run(command: list[str], cwd: Path, env: dict[str, str], stdin: str | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(command, input=stdin, capture_output=True, text=True, timeout=300, cwd=cwd, env=env)


class Installed:
    """The wheel installed into `site` (its scripts in site/bin), run from `cwd` with only `site` on PYTHONPATH."""

    def __init__(self, site: Path, cwd: Path) -> None:
        self.site, self.cwd = site, cwd
        self.env = {**os.environ, "PYTHONPATH": str(site)}
        self.env.pop("TRAJPLAN_MODEL_DIR", None)

    def run(self, *args: str, stdin: str | None = None, **env: str) -> subprocess.CompletedProcess:
        """Run the installed script args[0] with args[1:], `env` added to the environment."""
        return _run([str(self.site / "bin" / args[0]), *args[1:]], self.cwd, {**self.env, **env}, stdin)

    def python(self, *args: str) -> subprocess.CompletedProcess:
        return _run([sys.executable, *args], self.cwd, self.env)


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Installed:
    tmp = tmp_path_factory.mktemp("install")
    source = tmp / "src"
    source.mkdir()
    for name in SOURCES:  # a copy, so the build leaves nothing in the checkout; the model_store link kept a link
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, source / name, symlinks=True,
                            ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        else:
            shutil.copy2(ROOT / name, source / name)
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "--no-input"]
    built = _run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-w", str(tmp / "dist"), str(source)], tmp,
                 dict(os.environ))
    assert built.returncode == 0, built.stderr[-3000:]
    (wheel,) = (tmp / "dist").glob("trajplan-*.whl")
    site = tmp / "site"
    done = _run([*pip, "install", "--no-deps", "--no-index", "--target", str(site), str(wheel)], tmp, dict(os.environ))
    assert done.returncode == 0, done.stderr[-3000:]
    elsewhere = tmp / "elsewhere"
    elsewhere.mkdir()
    return Installed(site, elsewhere)


def test_the_installed_package_carries_the_model_store_as_files(installed: Installed) -> None:
    code = ("import trajplan.runtime.model_store as m; print(m.__file__); print(m.SHIPPED_STORE.is_symlink()); "
            "print(m.resolve(m.SHIPPED_STORE, 'kinova_gen3_6dof').name)")
    result = installed.python("-c", code)
    assert result.returncode == 0, result.stderr
    module, is_link, version = result.stdout.split()
    assert Path(module).is_relative_to(installed.site)  # the installed copy, not the checkout
    assert is_link == "False"
    assert version == (ROOT / "model_store" / "kinova_gen3_6dof" / "DEFAULT").read_text().strip()


def test_installed_plan_with_the_model_warm_start(installed: Installed) -> None:
    result = installed.run("trajplan", "plan", "-", stdin=json.dumps(REQUEST))
    assert result.returncode == 0, result.stderr
    response = json.loads(result.stdout)
    assert response["warm_start"] == "model" and response["warm_start_note"] is None
    assert response["model_version"] == (ROOT / "model_store" / "kinova_gen3_6dof" / "DEFAULT").read_text().strip()
    assert response["status"] in ("optimal", "feasible")


def test_installed_plan_without_a_model_says_so(installed: Installed, tmp_path: Path) -> None:
    """An operator's empty store (TRAJPLAN_MODEL_DIR) holds no default model: the heuristic, and the note."""
    result = installed.run("trajplan", "plan", "-", stdin=json.dumps(REQUEST), TRAJPLAN_MODEL_DIR=str(tmp_path))
    assert result.returncode == 0, result.stderr
    response = json.loads(result.stdout)
    assert response["warm_start"] == "heuristic" and response["model_version"] is None
    assert "no model is loaded" in response["warm_start_note"]


@pytest.mark.parametrize("command", [["trajplan", "loadtest"], ["trajplan", "bench"]])
def test_installed_entry_points_work_from_any_directory(installed: Installed, command: list[str]) -> None:
    result = installed.run(*command, "--help")
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f"usage: {' '.join(command)} ")


def test_python_m_loadtest_stays_an_alias(installed: Installed) -> None:
    result = installed.python("-m", "loadtest", "--help")
    assert result.returncode == 0, result.stderr
    assert "--target" in result.stdout and "--find-max" in result.stdout


SERVING_IMPORTS = (
    "import sys; import trajplan.cli, trajplan.runtime.workers, trajplan.runtime.model_store; "
    "from trajplan.config import Settings; from trajplan.main import Application; "
    "Application(Settings(http_port=0, grpc_port=0)); "
    "print(*sorted({name.partition('.')[0] for name in sys.modules}))"
)  # the app built (not started), the CLI, the SQP workers' module and the model store


def _serving_imports(tmp_path: Path, env: dict[str, str]) -> set[str]:
    result = _run([sys.executable, "-c", SERVING_IMPORTS], tmp_path, env)
    assert result.returncode == 0, result.stderr[-3000:]
    imported = set(result.stdout.split())
    assert {"trajplan", "fastapi", "grpc", "torch", "pinocchio"} <= imported
    return imported


def test_serving_imports_work_without_any_extra(tmp_path: Path) -> None:
    """Every package outside the serving dependencies unimportable, as in the image (the served entry point in
    test_deploy_configs.py runs that way too)."""
    absent = set(modules_outside_serving())
    assert {"toppra", "ruckig", "pymoo", "matplotlib", "tqdm", "httpx", "pytest"} <= absent
    _serving_imports(tmp_path, serving_only_env(tmp_path / "serving_only"))


def test_serving_pulls_in_no_package_of_bench_or_train(tmp_path: Path) -> None:
    """With every extra installed, the serving import graph holds none of their packages. tqdm is not asked
    about: torch.hub imports it whenever it is installed (and does without it, as the test above shows)."""
    imported = _serving_imports(tmp_path, dict(os.environ))
    assert not imported & {"toppra", "ruckig", "pymoo", "matplotlib", "httpx"}, sorted(imported)


@pytest.mark.parametrize("command", [["bench", "--out", "unused"], ["loadtest", "--help"]])
def test_a_command_without_its_extra_names_it(tmp_path: Path, command: list[str]) -> None:
    env = serving_only_env(tmp_path / "serving_only")
    result = _run([sys.executable, "-m", "trajplan.cli", *command], tmp_path, env)
    assert result.returncode == 2
    assert f"trajplan {command[0]} needs the [bench] extra" in result.stderr
    assert "pip install 'trajplan[bench]'" in result.stderr
    assert not (tmp_path / "unused").exists()
