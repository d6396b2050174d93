"""What the TRPO learners' Fisher-vector products on every k-th state do to learning: DnC at a task's cpu budget (the
grid's trial: its env, VecNormalize, schedule and evaluation) with ``fisher_sub_sampling_factor`` 1 (every state,
the default) and k, seed by seed, alternated, each trial's final evaluation printed and the mean and sd over seeds.

    python benchmarks/fisher_subsample.py --task AntPosition-v0 --factors 1 5 --seeds 0 1 2
"""

from __future__ import annotations

import argparse
import json
import time
import warnings

import numpy as np
import torch as th

from sb3_dnc.benchmark.trial import TrialSettings, build_model, evaluate, make_eval_env, samples_per_iteration


def trial(task: str, seed: int, factor: int) -> dict[str, float]:
    """One DnC trial at the cpu budget with the given factor: its final evaluation and its seconds."""
    config = {"cell": {"method": "dnc", "penalty": 0.1, "n_contexts": 4, "partition": None, "evaluate": "central",
                       "partition_name": "kmeans4"}, "task": task, "seed": seed, "budget": "cpu"}
    settings = TrialSettings.from_config(config)
    model = build_model(settings, None)
    for learner in model.learners:
        learner.fisher_sub_sampling_factor = factor
    started = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model.learn(settings.schedule.iterations * samples_per_iteration(settings))
    seconds = time.perf_counter() - started
    metrics = evaluate(model, make_eval_env(settings), settings)
    return {"return": metrics["eval_return"], "return_stochastic": metrics["eval_return_stochastic"],
            "distance": metrics.get("eval_distance_to_goal", float("nan")), "seconds": seconds}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="AntPosition-v0")
    parser.add_argument("--factors", nargs="+", type=int, default=[1, 5])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--threads", type=int, default=1, help="torch threads (a grid trial's: 1)")
    parser.add_argument("--json", default=None, help="also write every trial's figures to this file")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    results: dict[int, list[dict[str, float]]] = {factor: [] for factor in args.factors}
    for seed in args.seeds:
        for factor in args.factors:
            result = trial(args.task, seed, factor)
            results[factor].append(result)
            print(f"seed {seed} k={factor}: return {result['return']:.2f} (sampled actions "
                  f"{result['return_stochastic']:.2f}), distance {result['distance']:.2f}, {result['seconds']:.0f} s",
                  flush=True)
    for factor, rows in results.items():
        values = np.array([row["return"] for row in rows])
        sd = values.std(ddof=1) if len(values) > 1 else float("nan")
        seconds = np.mean([row["seconds"] for row in rows])
        print(f"k={factor}: final return {values.mean():.2f} +- {sd:.2f} over {len(values)} seeds, {seconds:.0f} s "
              "per trial")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({str(factor): rows for factor, rows in results.items()}, handle, indent=1)


if __name__ == "__main__":
    main()
