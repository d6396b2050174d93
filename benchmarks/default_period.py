"""What a new user's first run returns: ``DnC("MlpPolicy", env).learn(N)`` with the constructor's defaults.

Issue 32: with a fixed R = 100 a 120,000-sample run (8 iterations at the defaults) never distilled, so the central
policy that ``predict``, ``save`` and ``evaluate_policy`` use was its initialisation. With
``distillation_period="auto"`` it distils every iteration of such a run. For each task and seed this trains, from
the same untrained network, at every method's defaults with 8 envs:

* ``dnc``: ``DnC("MlpPolicy", env)`` (TRPO learners), ``dnc_ppo``: ``DnC("MlpPolicy", env, local_learner="ppo")``,
* ``trpo``: sb3-contrib's ``TRPO("MlpPolicy", env)``, ``ppo``: SB3's ``PPO("MlpPolicy", env)``,

and scores the policy each returns (mean actions, 20 episodes of fixed seeds) against the untrained network's score.
Each finished run is a line of ``--out`` (JSON), so a stopped measurement resumes where it was.

    python benchmarks/default_period.py --tasks Pusher-v5 Reacher-v5 --seeds 0 1 2 --out runs.jsonl
    python benchmarks/default_period.py --out runs.jsonl --report
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import torch as th
from sb3_contrib import TRPO
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_dnc import DnC

METHODS = {
    "dnc": lambda env, seed: DnC("MlpPolicy", env, seed=seed),
    "dnc_ppo": lambda env, seed: DnC("MlpPolicy", env, local_learner="ppo", seed=seed),
    "trpo": lambda env, seed: TRPO("MlpPolicy", env, seed=seed),
    "ppo": lambda env, seed: PPO("MlpPolicy", env, seed=seed),
}
EVAL_EPISODES = 20


def score(model, task: str) -> float:
    """The mean return of the model's policy with mean actions on EVAL_EPISODES episodes of fixed seeds."""
    env = make_vec_env(task, n_envs=1, seed=10_000)
    mean, _ = evaluate_policy(model, env, n_eval_episodes=EVAL_EPISODES, deterministic=True)
    env.close()
    return float(mean)


def run(task: str, method: str, seed: int, budget: int) -> dict:
    """One run: the model at its defaults, scored before and after ``learn(budget)``."""
    env = make_vec_env(task, n_envs=8, seed=seed)
    model = METHODS[method](env, seed)
    untrained = score(model, task)
    start = time.perf_counter()
    model.learn(budget)
    seconds = time.perf_counter() - start
    record = {"task": task, "method": method, "seed": seed, "budget": budget, "untrained": untrained,
              "trained": score(model, task), "samples": model.num_timesteps, "seconds": seconds}
    if isinstance(model, DnC):
        record |= {"period": model.resolved_distillation_period, "distillations": model.n_distillations,
                   "ensemble": score(model.local_ensemble(), task)}
    env.close()
    return record


def spread(values: list[float]) -> str:
    """Mean ± sample sd (0 for one value)."""
    values = np.asarray(values, dtype=float)
    return f"{values.mean():8.2f} ± {values.std(ddof=1) if len(values) > 1 else 0.0:5.2f}"


def report(lines: list[dict]) -> None:
    """Per task and method: mean ± sd over seeds of the untrained and trained returns and of their difference."""
    cells = defaultdict(list)
    for line in lines:
        cells[line["task"], line["method"]].append(line)
    print(f"{'task':<12} {'method':<8} {'seeds':>5} {'untrained':>16} {'trained':>16} {'gain':>16} {'R':>4} "
          f"{'distil.':>7} {'ensemble':>16} {'samples/s':>9}")
    for (task, method), runs in sorted(cells.items()):
        dnc = "period" in runs[0]
        columns = [spread([r[key] for r in runs]) for key in ("untrained", "trained")]
        columns.append(spread([r["trained"] - r["untrained"] for r in runs]))
        extra = [str(runs[0]["period"]), str(runs[0]["distillations"]), spread([r["ensemble"] for r in runs])] \
            if dnc else ["", "", ""]
        rate = np.mean([r["samples"] / r["seconds"] for r in runs])
        print(f"{task:<12} {method:<8} {len(runs):>5} {columns[0]:>16} {columns[1]:>16} {columns[2]:>16} "
              f"{extra[0]:>4} {extra[1]:>7} {extra[2]:>16} {rate:>9.0f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", nargs="+", default=["Pusher-v5", "Reacher-v5"])
    parser.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--budget", type=int, default=120_000)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--report", action="store_true", help="print the table of --out and stop")
    args = parser.parse_args()
    lines = [json.loads(line) for line in args.out.read_text().splitlines()] if args.out.exists() else []
    if args.report:
        report(lines)
        return
    th.set_num_threads(1)
    done = {(line["task"], line["method"], line["seed"], line["budget"]) for line in lines}
    for task in args.tasks:
        for seed in args.seeds:
            for method in args.methods:
                if (task, method, seed, args.budget) in done:
                    continue
                record = run(task, method, seed, args.budget)
                print(json.dumps(record), flush=True)
                with args.out.open("a") as out:
                    out.write(json.dumps(record) + "\n")


if __name__ == "__main__":
    main()
