"""`python -m trajplan.learn train`'s architecture flags reach the model it builds, and the ones not given keep
ModelConfig's values."""

from __future__ import annotations

from trajplan.core.model import ModelConfig, build_model
from trajplan.learn.__main__ import _model_fields, _parser


def test_the_architecture_flags_set_the_models_fields() -> None:
    args = _parser().parse_args([
        "train", "--data", "d", "--run", "r", "--d-model", "48", "--context-layers", "2", "--source-layers", "1",
        "--heads", "4", "--ffn-dim", "96", "--time-law-prior", "--timing-features",
    ])
    config = ModelConfig(**_model_fields(args))  # type: ignore[arg-type]
    assert (config.d_model, config.n_context_layers, config.n_source_layers, config.n_heads, config.ffn_dim) == (
        48, 2, 1, 4, 96
    )
    assert config.time_law_prior and config.timing_features
    model = build_model(config)
    widths = {p.shape[-1] for name, p in model.named_parameters() if name.endswith("norm1.weight")}
    assert widths == {48}


def test_flags_not_given_keep_the_defaults() -> None:
    config = ModelConfig(**_model_fields(_parser().parse_args(["train", "--data", "d", "--run", "r"])))  # type: ignore[arg-type]
    default = ModelConfig()
    assert (config.d_model, config.n_context_layers, config.ffn_dim, config.dropout) == (
        default.d_model, default.n_context_layers, default.ffn_dim, default.dropout
    )
