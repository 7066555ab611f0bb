"""Which model the service loads: an empty store means the heuristic; a broken pointer is an error."""

from __future__ import annotations

from pathlib import Path

import pytest
from trajplan.bench.run import load_predictors
from trajplan.config import Settings
from trajplan.errors import ModelError
from trajplan.runtime.model_store import SHIPPED_STORE, load_predictor, model_location, store_location
from trajplan.runtime.service import stored_model

ROOT = Path(__file__).resolve().parents[2]


def test_store_without_a_default_model_means_heuristic(tmp_path: Path) -> None:
    assert model_location(Settings(model_dir=tmp_path)) is None


def test_the_shipped_store_serves_its_default_model() -> None:
    location = model_location(Settings(model_dir=ROOT / "model_store"))
    assert location == ROOT / "model_store"
    predictor = load_predictor(location)
    assert predictor.version == (ROOT / "model_store" / "kinova_gen3_6dof" / "DEFAULT").read_text().strip()
    assert predictor.max_waypoints == 128


def test_default_pointer_to_a_missing_version_fails_loudly(tmp_path: Path) -> None:
    (tmp_path / "kinova_gen3_6dof").mkdir()
    (tmp_path / "kinova_gen3_6dof" / "DEFAULT").write_text("v9\n")
    location = model_location(Settings(model_dir=tmp_path))
    assert location == tmp_path
    with pytest.raises(ModelError, match="v9"):
        load_predictor(location)


def test_model_can_be_switched_off(tmp_path: Path) -> None:
    (tmp_path / "kinova_gen3_6dof").mkdir()
    (tmp_path / "kinova_gen3_6dof" / "DEFAULT").write_text("v1\n")
    assert model_location(Settings(model_dir=tmp_path, warm_start_model=False)) is None


def test_stored_model_names_what_the_service_loads_without_loading_it() -> None:
    """`trajplan robots` lists the model version a server would load: the same (robot, version) as the loaded
    predictor, for the store and for one version's folder; none when the model is off."""
    store = ROOT / "model_store"
    predictor = load_predictor(store)
    assert stored_model(Settings(model_dir=store)) == (predictor.robot, predictor.version)
    version_folder = store / predictor.robot / predictor.version
    assert stored_model(Settings(model_dir=version_folder)) == (predictor.robot, load_predictor(version_folder).version)
    assert stored_model(Settings(model_dir=store, warm_start_model=False)) is None


def test_stored_model_refuses_a_pointer_to_nothing(tmp_path: Path) -> None:
    (tmp_path / "kinova_gen3_6dof").mkdir()
    (tmp_path / "kinova_gen3_6dof" / "DEFAULT").write_text("v9\n")
    with pytest.raises(ModelError, match="v9"):
        stored_model(Settings(model_dir=tmp_path))
def test_without_model_dir_the_store_installed_with_the_package_serves() -> None:
    """`trajplan/model_store` is, in a checkout, the link to the repository's model_store/ (a wheel holds the
    files: tests/integration/test_wheel_install.py)."""
    assert model_location(Settings(model_dir=None)) == SHIPPED_STORE
    assert SHIPPED_STORE.resolve() == (ROOT / "model_store").resolve()


def test_bench_finds_both_learned_models_where_serve_finds_its_model(tmp_path: Path) -> None:
    """`trajplan bench` without --model-store: TRAJPLAN_MODEL_DIR, else the installed store (any directory)."""
    assert store_location(Settings(model_dir=None)) == SHIPPED_STORE
    assert store_location(Settings(model_dir=tmp_path)) == tmp_path
    assert set(load_predictors(store_location(Settings(model_dir=None)))) == {"transformer", "lstm"}
