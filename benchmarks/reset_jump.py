"""What a reset does to the local PPO updates of DnC-PPO, and which candidate fix removes the jump: from one stored
checkpoint of a grid trial (its resume store), train to the iteration before the next full distillation, then branch,
each branch trained from that same state with the same seeds through the reset and a few iterations after it.

    python benchmarks/reset_jump.py --store benchmarks/resume/long_antpos --task AntPosition-v0 --budget long \\
        --trial-seed 0 --seeds 0 1 2

Paired by seed, the branches' rollouts up to the reset are the same, so the first update after it differs by the
branch's option alone. Printed per branch and iteration (relative to the reset): the local updates' ``approx_kl``
(SB3's estimate of KL(old || new) over an update, averaged over contexts), their clip fraction, the penalty and the
KL of each local to the central policy; and the ratio of the first post-reset update's KL to the mean of the
pre-reset iterations'. The branches: ``default`` (the locals' optimizer moments kept across the reset),
``reset_optimizer`` (the moments of their actors cleared) and ``clip_after_reset`` (moments kept, PPO's clip range
halved in the first update after a reset).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import tempfile
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.logger import KVWriter, Logger

from sb3_dnc import DnC
from sb3_dnc.benchmark.resume import TrialStore
from sb3_dnc.benchmark.trial import TrialSettings, load_checkpoint, samples_per_iteration, save_checkpoint, trial_key


class Capture(KVWriter):
    """Keeps every dump of a logger (one per iteration with ``log_interval=1``)."""

    def __init__(self) -> None:
        self.rows: list[dict[str, Any]] = []

    def write(self, key_values: dict[str, Any], key_excluded: dict[str, Any], step: int = 0) -> None:
        self.rows.append({k: v for k, v in key_values.items() if isinstance(v, int | float | np.floating)})


def context_mean(row: dict[str, Any], name: str) -> float:
    values = [v for k, v in row.items() if k.startswith("context_") and k.endswith(f"/{name}")]
    return float(np.mean(values)) if values else float("nan")


def learn(model: DnC, iterations: int, settings: TrialSettings) -> list[dict[str, Any]]:
    """``iterations`` more iterations of ``model``, one logged row per iteration."""
    capture = Capture()
    model.set_logger(Logger(folder=None, output_formats=[capture]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        model.learn(iterations * samples_per_iteration(settings), reset_num_timesteps=False, log_interval=1)
    return capture.rows


BRANCHES: dict[str, Callable[[DnC], None]] = {
    "default": lambda model: None,
    "reset_optimizer": lambda model: setattr(
        model, "distillation_kwargs", {**model.distillation_kwargs, "reset_optimizer": True}),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--store", required=True, help="a grid's resume store")
    parser.add_argument("--task", default="AntPosition-v0")
    parser.add_argument("--method", default="dnc_ppo", help="a DnC method with PPO learners")
    parser.add_argument("--budget", default="long", help="the grid's budget")
    parser.add_argument("--penalty", type=float, default=0.1)
    parser.add_argument("--trial-seed", type=int, default=0, help="the stored trial's seed")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2], help="the branches' seeds")
    parser.add_argument("--before", type=int, default=5, help="iterations recorded before the reset")
    parser.add_argument("--after", type=int, default=4, help="iterations recorded after the reset")
    parser.add_argument("--branches", nargs="+", choices=sorted(BRANCHES), default=sorted(BRANCHES))
    parser.add_argument("--json", default=None, help="also write every branch's rows to this file")
    args = parser.parse_args()
    th.set_num_threads(1)
    config = {"cell": {"method": args.method, "penalty": args.penalty, "n_contexts": 4, "partition": None,
                       "evaluate": "central", "partition_name": "kmeans4"},
              "task": args.task, "seed": args.trial_seed, "budget": args.budget}
    settings = TrialSettings.from_config(config)
    store = TrialStore(args.store, trial_key(config))
    latest = store.latest()
    if latest is None:
        raise SystemExit(f"{args.store} holds no checkpoint of {trial_key(config)}")
    work = tempfile.mkdtemp(prefix="reset_jump_")
    checkpoint = shutil.copytree(latest, os.path.join(work, "stored"))  # the grid may replace it meanwhile
    model = load_checkpoint(settings, checkpoint, None, store.state().iteration)
    period = model.resolved_distillation_period
    done = model._n_updates  # noqa: SLF001
    reset_at = (done // period + 1) * period  # the next full distillation (Algorithm 1: every R-th iteration)
    if reset_at - done <= args.before:
        reset_at += period
    started = time.perf_counter()
    learn(model, reset_at - args.before - done, settings)
    print(f"trained from iteration {done} to {reset_at - args.before} in {time.perf_counter() - started:.0f} s "
          f"(R = {period}, the reset after iteration {reset_at})", flush=True)
    branch_point = os.path.join(work, "branch_point")
    os.makedirs(branch_point)
    save_checkpoint(model, branch_point)
    results: dict[str, list[list[dict[str, float]]]] = {name: [] for name in args.branches}
    for seed in args.seeds:
        for name in args.branches:
            branch = load_checkpoint(settings, branch_point, None, 0)
            branch.set_random_seed(seed)
            BRANCHES[name](branch)
            # SB3 dumps an iteration's log before its update: the dump after rollout j holds update j - 1
            rows = learn(branch, args.before + args.after + 1, settings)
            summary = [{"iteration": rel,
                        "approx_kl": context_mean(rows[rel + args.before], "approx_kl"),
                        "clip_fraction": context_mean(rows[rel + args.before], "clip_fraction"),
                        "penalty": context_mean(rows[rel + args.before], "kl_divergence_loss"),
                        "local_return": context_mean(rows[rel + args.before - 1], "ep_rew_mean")}
                       for rel in range(1 - args.before, args.after + 1)]
            results[name].append(summary)
            before = np.mean([r["approx_kl"] for r in summary if r["iteration"] <= 0])
            first = next(r["approx_kl"] for r in summary if r["iteration"] == 1)
            print(f"seed {seed} {name}: approx_kl " + " ".join(f"{r['iteration']:+d}:{r['approx_kl']:.4f}"
                                                               for r in summary)
                  + f"  first after the reset / before = {first / before:.2f}", flush=True)
    for name, runs in results.items():
        ratios = []
        for summary in runs:
            before = np.mean([r["approx_kl"] for r in summary if r["iteration"] <= 0])
            ratios.append([r["approx_kl"] / before for r in summary if r["iteration"] > 0])
        ratios = np.array(ratios)
        print(f"{name}: approx_kl after the reset / before it, by iteration after it (mean +- sd over "
              f"{len(runs)} seeds): " + " ".join(f"+{k + 1}: {m:.2f} +- {s:.2f}" for k, (m, s) in enumerate(
                  zip(ratios.mean(0), ratios.std(0, ddof=1) if len(runs) > 1 else ratios.mean(0) * np.nan,
                      strict=True))))
    shutil.rmtree(work, ignore_errors=True)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"store": args.store, "trial": trial_key(config), "reset_after": reset_at, "period": period,
                       "results": results}, handle, indent=1)


if __name__ == "__main__":
    main()
