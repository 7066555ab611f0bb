"""trajplan's dependency groups as installed here: the serving closure ([project.dependencies] and everything they
pull in) and the extras' ([bench], [train], [dev]), from the installed distributions' metadata; and an
environment that runs trajplan as the serving install would, with every package outside the serving closure
unimportable (a sitecustomize on PYTHONPATH, so the SQP worker processes inherit it)."""

from __future__ import annotations

import inspect
import os
import tomllib
from functools import cache
from importlib.metadata import distribution
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[2]
PROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
EXTRAS: dict[str, list[str]] = PROJECT["optional-dependencies"]


def closure(requirements: list[str]) -> dict[str, str]:
    """{canonical name: installed version} of every distribution `requirements` pull in, markers evaluated for
    this interpreter; `trajplan[extra]` stands for that extra's requirements."""
    found: dict[str, str] = {}
    seen: set[tuple[str, frozenset[str]]] = set()
    todo = [Requirement(text) for text in requirements]
    while todo:
        requirement = todo.pop()
        name = canonicalize_name(requirement.name)
        if name == "trajplan":
            todo += [Requirement(text) for extra in requirement.extras for text in EXTRAS[extra]]
            continue
        if (name, frozenset(requirement.extras)) in seen:
            continue
        seen.add((name, frozenset(requirement.extras)))
        installed = distribution(name)
        found[name] = installed.version
        for text in installed.requires or []:
            nested = Requirement(text)
            if nested.marker is None or any(nested.marker.evaluate({"extra": e}) for e in ("", *requirement.extras)):
                todo.append(nested)
    return found


@cache
def serving() -> frozenset[str]:
    return frozenset(closure(PROJECT["dependencies"]))


@cache
def extras() -> frozenset[str]:
    """The distributions the extras pull in beyond the serving closure."""
    return frozenset(closure([text for group in EXTRAS.values() for text in group])) - serving()


def top_level_modules(name: str) -> set[str]:
    """The top-level modules and packages that distribution `name` installs (from its RECORD, so compiled
    modules count too)."""
    modules = set()
    for file in distribution(name).files or []:
        first = file.parts[0]
        if len(file.parts) > 1 and first != ".." and not first.endswith((".dist-info", ".data")):
            modules.add(first)
        elif len(file.parts) == 1 and (module := inspect.getmodulename(first)) is not None:
            modules.add(module)
    return modules


def modules_outside_serving() -> list[str]:
    """Top-level modules that only the extras' distributions provide (matplotlib, toppra, ...)."""
    def provided(names: frozenset[str]) -> set[str]:
        return set().union(*(top_level_modules(name) for name in names))

    return sorted(m for m in provided(extras()) - provided(serving()) if m.isidentifier() and m != "__pycache__")


SITECUSTOMIZE = '''"""Makes the extras' packages unimportable, as in an install of the serving dependencies only."""
import importlib.abc
import sys

ABSENT = frozenset({absent!r})


class Absent(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in ABSENT:
            raise ModuleNotFoundError(f"No module named {{name!r}} (not a serving dependency)", name=name)
        return None


sys.meta_path.insert(0, Absent())
'''


def serving_only_env(folder: Path, env: dict[str, str] | None = None) -> dict[str, str]:
    """`env` (default: os.environ) with PYTHONPATH led by `folder`, where a sitecustomize.py makes every
    module of `modules_outside_serving` unimportable in each Python process started with it."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "sitecustomize.py").write_text(SITECUSTOMIZE.format(absent=modules_outside_serving()))
    env = dict(os.environ if env is None else env)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(folder), env.get("PYTHONPATH", "")) if p)
    return env
