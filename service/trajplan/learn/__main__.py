"""`python -m trajplan.learn generate|train|evaluate ...`: dataset generation, training, evaluation.

Each command is resumable: rerunning it with the same arguments continues where a killed run stopped
(missing shards; the last epoch checkpoint; evaluation is recomputed).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from trajplan.core.robot import DEFAULT_ROBOT
from trajplan.core.sqp import SolverSettings


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m trajplan.learn", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    gen = sub.add_parser("generate", help="make (or resume) a dataset of optimal trajectories")
    gen.add_argument("--data", type=Path, required=True, help="data dir (shards, settings, manifest)")
    gen.add_argument("--count", type=int, default=20_000)
    gen.add_argument("--seed", type=int, default=0)
    gen.add_argument("--shard-size", type=int, default=50)
    gen.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    gen.add_argument("--perturbed-starts", type=int, default=2)
    gen.add_argument("--max-iterations", type=int, default=SolverSettings().max_iterations)
    gen.add_argument("--robot", default=DEFAULT_ROBOT, help=f"robot profile (default: {DEFAULT_ROBOT})")
    gen.add_argument("--lengths", help="comma-separated path lengths to draw from uniformly instead of the mix")
    gen.add_argument("--roll-step", type=float, default=0.0,
                     help="[rad] the last joint's random-walk scale (GenerationSettings.roll_step; 0: held)")
    gen.add_argument("--no-progress", action="store_true")

    tr = sub.add_parser("train", help="train the dual-encoder model and its ablation")
    tr.add_argument("--data", type=Path, required=True, nargs="+",
                    help="data dirs: their train splits are trained on together (a dataset still growing too)")
    tr.add_argument("--init-from", metavar="VERSION",
                    help="start from this stored version in --store (and VERSION-lstm for the LSTM), with its "
                         "architecture and normalisation, instead of random weights")
    tr.add_argument("--refit-unseen-steps", action="store_true",
                    help="with --init-from: estimate again the step and coefficient spreads of joints the stored "
                    "model never saw move")
    tr.add_argument("--run", type=Path, required=True, help="run dir (checkpoints, history, loss_curves.png)")
    tr.add_argument("--variants", default="dual,source_only")
    tr.add_argument("--epochs", type=int, default=30)
    tr.add_argument("--batch-size", type=int, default=64)
    tr.add_argument("--lr", type=float, help="Adam's initial learning rate (default: TrainSettings.lr, 1e-3)")
    tr.add_argument("--knot-loss", default="positions", choices=("positions", "log_intervals", "shared_log_intervals"),
                    help="TrainSettings.knot_loss")
    tr.add_argument("--max-steps-per-epoch", type=int, default=0)
    tr.add_argument("--seed", type=int, default=0)
    tr.add_argument("--device", default="auto", help="auto, cpu, cuda")
    tr.add_argument("--threads", type=int, default=1,
                    help="torch CPU threads (0: torch's default); with D = 32 one thread was 3x faster than two here")
    tr.add_argument("--store", type=Path, help="model store root to export the dual model to")
    tr.add_argument("--version", help="version name of the exported model")
    tr.add_argument("--set-default", action="store_true")
    tr.add_argument("--time-law-prior", action="store_true",
                    help="learn the interval shares as a correction to the minimum-time shape (ModelConfig)")
    tr.add_argument("--timing-features", action="store_true",
                    help="add the timing features to every token (ModelConfig.timing_features)")
    tr.add_argument("--d-model", type=int, help="ModelConfig.d_model, the width of every layer (default 32)")
    tr.add_argument("--context-layers", type=int, help="ModelConfig.n_context_layers (default: the paper's 6)")
    tr.add_argument("--source-layers", type=int, help="ModelConfig.n_source_layers (default: the paper's 6)")
    tr.add_argument("--heads", type=int, help="ModelConfig.n_heads (default: the paper's 8)")
    tr.add_argument("--ffn-dim", type=int, help="ModelConfig.ffn_dim (default: the paper's 128)")
    tr.add_argument("--dropout", type=float,
                    help="ModelConfig.dropout (default 0.1); with --init-from too, where the architecture is kept")
    tr.add_argument("--no-progress", action="store_true")

    ev = sub.add_parser("evaluate", help="evaluate a stored model on the test split")
    ev.add_argument("--data", type=Path, required=True)
    ev.add_argument("--model", type=Path, required=True, help="a model folder model_store/<robot>/<version>")
    ev.add_argument("--out", type=Path, required=True)
    ev.add_argument("--per-length", type=int, default=0, help="at most this many test paths per length (0: all)")
    ev.add_argument("--update-store", action="store_true", help="write the metrics into the model's metrics.json")
    ev.add_argument("--split", default="test", choices=("train", "val", "test"))
    ev.add_argument("--threads", type=int, default=1)
    ev.add_argument("--no-progress", action="store_true")
    return parser


def _model_fields(args: argparse.Namespace) -> dict[str, object]:
    """The ModelConfig fields `train`'s flags set; the rest keep the paper's values."""
    fields: dict[str, object] = {"time_law_prior": args.time_law_prior, "timing_features": args.timing_features}
    for flag, name in (("d_model", "d_model"), ("context_layers", "n_context_layers"),
                       ("source_layers", "n_source_layers"), ("heads", "n_heads"), ("ffn_dim", "ffn_dim"),
                       ("dropout", "dropout")):
        if getattr(args, flag) is not None:
            fields[name] = getattr(args, flag)
    return fields


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "generate":
        from trajplan.learn.dataset import GenerationSettings, generate, ground_truth_solver

        solver = ground_truth_solver(max_iterations=args.max_iterations)
        settings = GenerationSettings(robot=args.robot, seed=args.seed, count=args.count,
                                      shard_size=args.shard_size, n_perturbed=args.perturbed_starts,
                                      roll_step=args.roll_step,
                                      solver=solver,
                                      lengths=tuple(int(n) for n in args.lengths.split(",")) if args.lengths else None)
        manifest = generate(args.data, settings, workers=args.workers, progress=not args.no_progress)
        print(json.dumps({k: manifest[k] for k in ("counts", "content_hash", "code_version", "worker_seconds")},
                         indent=2))
    elif args.command == "train":
        from trajplan.learn.train import TrainSettings, run_training

        learning_rate = {"lr": args.lr} if args.lr is not None else {}
        train_settings = TrainSettings(epochs=args.epochs, batch_size=args.batch_size, seed=args.seed, **learning_rate,
                                       max_steps_per_epoch=args.max_steps_per_epoch, knot_loss=args.knot_loss)
        summary = run_training(args.data, args.run, variants=args.variants.split(","), settings=train_settings,
                               device=args.device, store=args.store, version=args.version,
                               set_default=args.set_default, threads=args.threads or None,
                               progress=not args.no_progress, model_fields=_model_fields(args),
                               init_from=args.init_from, refit_unseen_steps=args.refit_unseen_steps)
        print(json.dumps({v: {"best_val": s.get("best_val")} for v, s in summary.items() if isinstance(s, dict)}
                         | {k: summary[k] for k in ("exported", "exported_lstm") if k in summary}, indent=2))
    else:
        from trajplan.learn.model_evaluation import run_evaluation

        metrics = run_evaluation(args.data, args.model, args.out, per_length=args.per_length or None,
                                 update_store=args.update_store, threads=args.threads, split=args.split,
                                 progress=not args.no_progress)
        print(json.dumps(metrics["summary"], indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
