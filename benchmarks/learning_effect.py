"""What an option that changes DnC's numbers does to learning: DnC at a task's cpu budget (the grid's trial: its env,
VecNormalize, schedule and evaluation) with each value of the option, seed by seed, alternated, each trial's final
evaluation printed and the mean and sd over seeds.

    python benchmarks/learning_effect.py --task AntPosition-v0 --method dnc --option fisher_sub_sampling_factor \\
        --values 1 5 --seeds 0 1 2
    python benchmarks/learning_effect.py --task AntPosition-v0 --method dnc_ppo --option reset_optimizer \\
        --values false true --seeds 0 1 2

The options: ``fisher_sub_sampling_factor`` (TRPO learners: the Fisher-vector products on every k-th state),
``reset_optimizer`` (a reset also clears the locals' optimizer moments of their actors), ``penalty_fraction`` (PPO
learners: the share of each context's states the penalty takes per minibatch step; ``none``: the minibatch's share),
``target_kl`` (PPO learners, of DnC-PPO or PPO itself: SB3's early stop of an update's epochs once its KL
estimate passes 1.5 x the value; ``none``: no stop) and ``batch_size`` (PPO learners: the minibatch, e.g. the
baseline's divided by the contexts, so that every local takes the baseline's steps per iteration).
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_dnc import DnC
from sb3_dnc.benchmark.grid import cell
from sb3_dnc.benchmark.trial import TrialSettings, build_model, evaluate, make_eval_env, samples_per_iteration
from sb3_dnc.methods import is_dnc


def learners(model: BaseAlgorithm) -> list[BaseAlgorithm]:
    """A DnC model's local learners, or a base learner itself."""
    return list(model.learners) if isinstance(model, DnC) else [model]


def fisher_sub_sampling_factor(model: DnC, value: str) -> None:
    for learner in learners(model):
        learner.fisher_sub_sampling_factor = int(value)


def reset_optimizer(model: DnC, value: str) -> None:
    if value not in ("true", "false"):
        raise ValueError(f"reset_optimizer takes true or false, got {value!r}")
    model.distillation_kwargs = {**model.distillation_kwargs, "reset_optimizer": value == "true"}


def penalty_fraction(model: DnC, value: str) -> None:
    for learner in learners(model):
        learner.penalty_fraction = None if value == "none" else float(value)


def target_kl(model: BaseAlgorithm, value: str) -> None:
    for learner in learners(model):
        learner.target_kl = None if value == "none" else float(value)


def batch_size(model: BaseAlgorithm, value: str) -> None:
    for learner in learners(model):
        learner.batch_size = int(value)


#: what each option sets on a built model, from its value on the command line
OPTIONS: dict[str, Callable[[DnC, str], None]] = {
    "fisher_sub_sampling_factor": fisher_sub_sampling_factor,
    "reset_optimizer": reset_optimizer,
    "penalty_fraction": penalty_fraction,
    "target_kl": target_kl,
    "batch_size": batch_size,
}


def trial(task: str, method: str, seed: int, option: str, value: str) -> dict[str, float]:
    """One trial at the cpu budget with the option's value: its final evaluation and its seconds."""
    config = {"cell": cell(method, 0.1 if is_dnc(method) else 0.0, "kmeans4"), "task": task, "seed": seed,
              "budget": "cpu"}
    settings = TrialSettings.from_config(config)
    model = build_model(settings, None)
    OPTIONS[option](model, value)
    started = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model.learn(settings.schedule.iterations * samples_per_iteration(settings))
    seconds = time.perf_counter() - started
    metrics = evaluate(model, make_eval_env(settings), settings)
    return {"return": metrics["eval_return"], "return_stochastic": metrics["eval_return_stochastic"],
            "metric": metrics.get("eval_metric", float("nan")), "seconds": seconds}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="AntPosition-v0")
    parser.add_argument("--method", default="dnc", help="a method of sb3_dnc.methods (dnc, dnc_ppo, ppo: target_kl only, ...)")
    parser.add_argument("--option", choices=sorted(OPTIONS), required=True)
    parser.add_argument("--values", nargs="+", required=True, help="the option's values, the default first")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--threads", type=int, default=1, help="torch threads (a grid trial's: 1)")
    parser.add_argument("--json", default=None, help="also write every trial's figures to this file")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    results: dict[str, list[dict[str, Any]]] = {value: [] for value in args.values}
    for seed in args.seeds:
        for value in args.values:
            result = trial(args.task, args.method, seed, args.option, value)
            results[value].append(result)
            print(f"seed {seed} {args.option}={value}: return {result['return']:.2f} (sampled actions "
                  f"{result['return_stochastic']:.2f}), task metric {result['metric']:.3f}, {result['seconds']:.0f} s",
                  flush=True)
    for value, rows in results.items():
        returns = np.array([row["return"] for row in rows])
        sd = returns.std(ddof=1) if len(returns) > 1 else float("nan")
        print(f"{args.option}={value}: final return {returns.mean():.2f} +- {sd:.2f} over {len(returns)} seeds "
              f"(seeds: {', '.join(f'{r:.2f}' for r in returns)}), {np.mean([r['seconds'] for r in rows]):.0f} s "
              "per trial")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"task": args.task, "method": args.method, "option": args.option, "results": results}, handle,
                      indent=1)


if __name__ == "__main__":
    main()
