"""What an option does from one state of a long run: a grid trial's stored checkpoint (its resume store) trained on
with each value of the option, every branch from the same state with the same seeds, paired by seed.

    # DnC-PPO's reset: the branches start 5 iterations before the next full distillation and run 4 past it
    python benchmarks/branch.py --store benchmarks/resume/long_antpos --method dnc_ppo --option reset_optimizer \\
        --values false true --align-reset 5 --iterations 10 --seeds 0 1 2
    # PPO's KL bound on the locals of DnC-PPO and on PPO alone
    python benchmarks/branch.py --store benchmarks/resume/long_antpos --method dnc_ppo --option target_kl \\
        --values none 0.03 --iterations 30 --seeds 0 1 2

Up to the first iteration where the option acts, the paired branches run alike (the same parameters, seeds and
episodes), so what differs after it is the option's. Printed per branch and seed, every iteration: the PPO-family
learners' ``approx_kl`` (SB3's estimate of KL(old || new) over an update, the mean over contexts for DnC), their
clip fraction and action std, and the epochs the update ran (fewer than ``n_epochs`` when ``target_kl`` stopped it);
at the end the trial's evaluation (mean actions: return, success rate, task metric). With ``--align-reset`` the
ratio of each post-reset update's KL to the pre-reset mean too.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import tempfile
import time
import warnings
from dataclasses import fields
from typing import Any

import numpy as np
import torch as th
from learning_effect import OPTIONS
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.logger import KVWriter, Logger

from sb3_dnc.benchmark.grid import GridSpec, cell, param_space_constants
from sb3_dnc.benchmark.resume import STORE_SPEC, TrialStore, recorded_spec
from sb3_dnc.benchmark.trial import (
    TrialSettings,
    evaluate,
    load_checkpoint,
    make_eval_env,
    model_iterations,
    samples_per_iteration,
    save_checkpoint,
    trial_key,
)
from sb3_dnc.methods import is_dnc

#: what is printed of every iteration's update, by SB3's name of the figure
FIGURES = ("approx_kl", "clip_fraction", "std", "n_updates")


class Capture(KVWriter):
    """Keeps every dump of a logger (one per iteration with ``log_interval=1``)."""

    def __init__(self) -> None:
        self.rows: list[dict[str, float]] = []

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, Any], step: int = 0) -> None:
        self.rows.append({k: float(v) for k, v in key_values.items() if isinstance(v, int | float | np.floating)})


def update_figure(row: dict[str, float], name: str) -> float:
    """A figure of the iteration's update: a learner's own (``train/``) or the mean over DnC's contexts."""
    values = [v for k, v in row.items() if re.fullmatch(rf"(train|context_\d+)/{name}", k)]
    return float(np.mean(values)) if values else float("nan")


def learn(model: BaseAlgorithm, iterations: int, settings: TrialSettings) -> list[dict[str, float]]:
    """``iterations`` more iterations; the figures of each one's update."""
    capture = Capture()
    model.set_logger(Logger(folder=None, output_formats=[capture]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model.learn(iterations * samples_per_iteration(settings), reset_num_timesteps=False, log_interval=1)
    model.logger.dump(model.num_timesteps)  # SB3 dumps an update's figures at the next iteration: the last one here
    rows = [{name: update_figure(row, name) for name in FIGURES} for row in capture.rows[1:]]
    # n_updates counts epochs: the first update's are not known (its count before the branch is not logged)
    for before, row in zip([None, *rows], rows, strict=False):
        row["epochs"] = float("nan") if before is None else row["n_updates"] - before["n_updates"]
    return rows


def next_reset(model: BaseAlgorithm, lead: int) -> int:
    """The iteration after which the next full distillation (and reset) takes place, at least ``lead`` ahead."""
    period, done = model.resolved_distillation_period, model._n_updates  # noqa: SLF001 (DnC's: iterations)
    reset_at = (done // period + 1) * period  # Algorithm 1: every R-th iteration
    return reset_at + period if reset_at - done <= lead else reset_at


def load_stored(store_path: str, method: str, task: str, penalty: float, seed: int,
                work: str) -> tuple[BaseAlgorithm, TrialSettings, dict[str, Any]]:
    """
    A grid trial's latest stored checkpoint, copied into ``work`` first (the grid may replace it meanwhile), with the
    trial's settings as the grid that wrote the store ran it (its recorded budget, overrides and switches).

    :param store_path: the grid's resume store
    :param method: the trial's method (ppo, dnc_ppo, ...)
    :param task: its task
    :param penalty: its penalty (ignored for the baselines)
    :param seed: its seed
    :param work: a folder for the copy
    :return: the model, the trial's settings and its grid config
    """
    recorded = recorded_spec(store_path)
    if recorded is None:
        raise SystemExit(f"{store_path} is not a grid's resume store: no {STORE_SPEC}")
    spec = GridSpec(**{f.name: recorded[f.name] for f in fields(GridSpec) if f.name in recorded})
    config = {"cell": cell(method, penalty if is_dnc(method) else 0.0, "kmeans4"), "task": task, "seed": seed,
              **param_space_constants(spec)}
    settings = TrialSettings.from_config(config)
    store = TrialStore(store_path, trial_key(config))
    if store.latest() is None:
        raise SystemExit(f"{store_path} holds no checkpoint of {trial_key(config)}")
    stored = shutil.copytree(store.latest(), os.path.join(work, f"stored_{trial_key(config)}"))
    return load_checkpoint(settings, stored, None, store.state().iteration), settings, config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--store", required=True, help="a grid's resume store")
    parser.add_argument("--task", default="AntPosition-v0")
    parser.add_argument("--method", default="dnc_ppo", help="the stored trial's method (ppo, dnc_ppo, ...)")
    parser.add_argument("--penalty", type=float, default=0.1, help="the stored trial's penalty (DnC methods)")
    parser.add_argument("--trial-seed", type=int, default=0, help="the stored trial's seed")
    parser.add_argument("--option", choices=sorted(OPTIONS), required=True)
    parser.add_argument("--values", nargs="+", required=True, help="the option's values, the default first")
    parser.add_argument("--iterations", type=int, default=30, help="iterations of every branch")
    parser.add_argument("--align-reset", type=int, default=None, metavar="K",
                        help="start the branches K iterations before the next reset (DnC methods)")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2], help="the branches' seeds")
    parser.add_argument("--json", default=None, help="also write every branch's figures to this file")
    args = parser.parse_args()
    th.set_num_threads(1)
    work = tempfile.mkdtemp(prefix="branch_")
    model, settings, config = load_stored(args.store, args.method, args.task, args.penalty, args.trial_seed, work)
    start = model_iterations(model, settings)
    if args.align_reset is not None:
        reset_at = next_reset(model, args.align_reset)
        started = time.perf_counter()
        learn(model, reset_at - args.align_reset - start, settings)
        print(f"trained from iteration {start} to {reset_at - args.align_reset} in "
              f"{time.perf_counter() - started:.0f} s (R = {model.resolved_distillation_period}, a reset after "
              f"iteration {reset_at})", flush=True)
        start = reset_at - args.align_reset
    branch_point = os.path.join(work, "branch_point")
    os.makedirs(branch_point)
    save_checkpoint(model, branch_point)
    eval_env = make_eval_env(settings)
    results: dict[str, list[dict[str, Any]]] = {value: [] for value in args.values}
    for seed in args.seeds:
        for value in args.values:
            branch = load_checkpoint(settings, branch_point, None, 0)
            branch.set_random_seed(seed)
            OPTIONS[args.option](branch, value)
            started = time.perf_counter()
            rows = learn(branch, args.iterations, settings)
            metrics = evaluate(branch, eval_env, settings)
            result = {"seed": seed, "iterations": rows, "seconds": time.perf_counter() - started,
                      **{key: metrics[key] for key in ("eval_return", "eval_success_rate", "eval_metric")
                         if key in metrics}}
            results[value].append(result)
            print(f"seed {seed} {args.option}={value}: return {result['eval_return']:.2f}, success "
                  f"{result.get('eval_success_rate', float('nan')):.2f}, metric {result.get('eval_metric', np.nan):.3f}"
                  f" after {args.iterations} iterations ({result['seconds']:.0f} s); per iteration from {start + 1}:",
                  flush=True)
            for name in ("approx_kl", "clip_fraction", "std", "epochs"):
                print(f"  {name:13s} " + " ".join(f"{row[name]:.3g}" for row in rows), flush=True)
    summarise(results, args, start)
    shutil.rmtree(work, ignore_errors=True)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"store": args.store, "trial": trial_key(config), "option": args.option, "start": start,
                       "align_reset": args.align_reset, "results": results}, handle, indent=1)


def summarise(results: dict[str, list[dict[str, Any]]], args: argparse.Namespace, start: int) -> None:
    """Per value: the final evaluation and the updates' KL over seeds (and around the reset, if aligned)."""
    for value, runs in results.items():
        returns = np.array([run["eval_return"] for run in runs])
        kl = np.array([[row["approx_kl"] for row in run["iterations"]] for run in runs])
        sd = returns.std(ddof=1) if len(runs) > 1 else float("nan")
        line = (f"{args.option}={value}: return {returns.mean():.2f} +- {sd:.2f} over {len(runs)} seeds, "
                f"approx_kl {kl.mean():.4f} (iterations {start + 1}-{start + kl.shape[1]})")
        if args.align_reset is not None:
            before = kl[:, :args.align_reset].mean(1, keepdims=True)
            ratio = kl[:, args.align_reset:] / before
            line += "; after the reset / before it: " + " ".join(
                f"+{k + 1}: {m:.2f} +- {s:.2f}" for k, (m, s) in enumerate(zip(ratio.mean(0), ratio.std(0), strict=True)))
        print(line, flush=True)


if __name__ == "__main__":
    main()
