"""Train one grid trial in this process and print, at every evaluation, the central policy against its ensemble.

Where DnC ends below its base learner this shows where the return is lost: the central policy below its
local ensemble (the distillation), the ensemble low (the local policies), a std that stays wide (the noise the
returns with sampled actions pay), the pairwise KL (the penalty's hold). The trial is the grid's (the same
model, budget, evaluation episodes), so its figures match a grid's trial of the same cell and seed.

    python benchmarks/diagnose_dnc.py --task Pusher-v5 --method dnc --seed 0
    python benchmarks/diagnose_dnc.py --task Reacher-v5 --method dnc --seed 0 --dnc distiller.loss=mean
"""

from __future__ import annotations

import argparse
import ast
import functools
import time

import torch as th

from sb3_dnc.benchmark.trial import (
    TrialSettings,
    build_model,
    evaluate,
    evaluation_points,
    make_eval_env,
    samples_per_iteration,
)

COLUMNS = (("samples", "timesteps", "{:>9,d}"), ("central", "eval_return", "{:9.2f}"),
           ("ensemble", "eval_ensemble_return", "{:9.2f}"), ("central~", "eval_return_stochastic", "{:9.2f}"),
           ("ensemble~", "eval_ensemble_return_stochastic", "{:9.2f}"), ("c std", "central_std", "{:7.3f}"),
           ("l std", "local_std", "{:7.3f}"), ("KL(l|c)", "ensemble_to_central_kl", "{:8.3f}"),
           ("KL pairs", "pairwise_kl", "{:8.3f}"), ("success", "eval_success_rate", "{:7.2f}"))


def keyword(text: str) -> tuple[str, object]:
    """``name=value`` with a Python literal value (a string where it is not one)."""
    name, _, value = text.partition("=")
    if not name or not value:
        raise argparse.ArgumentTypeError(f"expected name=value, got {text!r}")
    try:
        return name, ast.literal_eval(value)
    except (ValueError, SyntaxError):
        return name, value


def policy_std(model) -> float:
    """The mean action std of a model's policy with a state-independent std (a baseline's; DnC's central one)."""
    log_std = getattr(model.policy, "log_std", None)
    return float("nan") if log_std is None else float(th.exp(log_std.detach()).mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", required=True)
    parser.add_argument("--method", default="dnc")
    parser.add_argument("--penalty", type=float, default=0.1)
    parser.add_argument("--contexts", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--budget", default="cpu")
    parser.add_argument("--dnc", type=keyword, nargs="*", default=[],
                        help="attributes set on the built model before training (name=value), e.g. "
                             "distillation_period=5")
    args = parser.parse_args()
    th.set_num_threads(1)
    cell = {"method": args.method, "penalty": args.penalty, "n_contexts": args.contexts, "partition": None,
            "evaluate": "central", "partition_name": f"kmeans{args.contexts}"}
    settings = TrialSettings.from_config({"cell": cell, "task": args.task, "seed": args.seed, "budget": args.budget})
    model = build_model(settings, None)
    for name, value in args.dnc:
        *path, last = name.split(".")
        owner = functools.reduce(getattr, path, model)  # a dotted name reaches into a part, e.g. distiller.loss
        if not hasattr(owner, last):
            raise SystemExit(f"{type(model).__name__} has no attribute {name!r}")
        setattr(owner, last, value)
    eval_env = make_eval_env(settings)
    print(f"{args.method} on {args.task}, {args.contexts} contexts, penalty {args.penalty:g}, seed {args.seed}, "
          f"budget {args.budget}, set {dict(args.dnc)}")
    print(" ".join(f"{header:>9}" for header, _, _ in COLUMNS))
    started, done = time.time(), 0
    for iteration in [0, *evaluation_points(settings.schedule)]:
        if iteration > done:
            model.learn((iteration - done) * samples_per_iteration(settings), reset_num_timesteps=False)
            done = iteration
        metrics = {"central_std": policy_std(model), **evaluate(model, eval_env, settings),
                   "timesteps": int(model.num_timesteps)}
        print(" ".join(f"{form.format(metrics[key]) if key in metrics else 'n/a':>9}" for _, key, form in COLUMNS),
              flush=True)
    print(f"{time.time() - started:.0f} s")


if __name__ == "__main__":
    main()
