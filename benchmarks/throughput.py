"""Samples per second of DnC (4 contexts) against sb3-contrib TRPO with the same batch, n_envs and network.

Runs are alternated in one process session (TRPO, DnC, TRPO, DnC, ...) so that machine load affects both
alike. Every figure is given per wall-clock second and per second of this process's CPU time: on a machine
shared with other jobs the CPU-time figures measure the cost per sample, the wall-clock ones also the load.
Each run times ``learn`` over a fixed number of iterations after construction (DnC's one-off partition
sampling is reported on its own line). The DnC run distils once per ``--distillation-period``
iterations with the default distillation settings, so set the period to the number of iterations to
include one full distillation per run; with the authors' schedule (the shipped configuration's) the central
policy also takes one distillation epoch every other iteration. The distillation's share of DnC's time is
printed on its own line; the last line is the requirement's figure.

    python benchmarks/throughput.py --env Ant-v5 --n-envs 8 --n-steps 512 --iterations 10 --rounds 3
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import torch as th
from sb3_contrib import TRPO
from stable_baselines3.common.env_util import make_vec_env

from sb3_dnc import DnC

NET = dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]))


class Seconds:
    """Wall-clock and CPU (process) seconds, measured together."""

    def __init__(self) -> None:
        self.wall = 0.0
        self.cpu = 0.0

    def add(self, function: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """Call ``function`` and add its seconds."""
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            return function(*args, **kwargs)
        finally:
            self.wall += time.perf_counter() - wall
            self.cpu += time.process_time() - cpu


class Stopwatch(Seconds):
    """Wraps a callable and adds up the seconds spent in it."""

    def __init__(self, function: Callable[..., Any]) -> None:
        super().__init__()
        self.function = function

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.add(self.function, *args, **kwargs)


def trpo_run(args, seed: int) -> tuple[float, float]:
    """Samples per wall-clock and per CPU second of sb3-contrib TRPO."""
    env = make_vec_env(args.env, n_envs=args.n_envs, seed=seed)
    model = TRPO("MlpPolicy", env, n_steps=args.n_steps, policy_kwargs=NET, seed=seed)
    samples = args.iterations * args.n_steps * args.n_envs
    learning = Seconds()
    learning.add(model.learn, samples)
    env.close()
    return samples / learning.wall, samples / learning.cpu


def dnc_run(args, seed: int) -> tuple[float, float, float, float]:
    """Samples per wall-clock and per CPU second of DnC, the share of its CPU time spent distilling, and its
    set-up seconds."""
    env = make_vec_env(args.env, n_envs=args.n_envs, seed=seed)
    start = time.perf_counter()
    model = DnC(
        "MlpPolicy",
        env,
        n_contexts=4,
        n_steps=args.n_steps,
        penalty=args.penalty,
        distillation_period=args.distillation_period,
        distillation_schedule=args.distillation_schedule,
        policy_kwargs=NET,
        seed=seed,
    )
    setup = time.perf_counter() - start
    distillation = Stopwatch(model.distiller.distill)  # every distillation, full or one epoch, goes through it
    model.distiller.distill = distillation
    samples = args.iterations * args.n_steps * args.n_envs
    learning = Seconds()
    learning.add(model.learn, samples)
    assert model.n_distillations == args.iterations // args.distillation_period
    env.close()
    return samples / learning.wall, samples / learning.cpu, distillation.cpu / learning.cpu, setup


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="Ant-v5")
    parser.add_argument("--n-envs", type=int, default=8, help="slots, a multiple of 4 (2 per context by default)")
    parser.add_argument("--n-steps", type=int, default=512, help="steps per slot per iteration")
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--distillation-period", type=int, default=10)
    parser.add_argument("--distillation-schedule", default="authors", choices=["authors", "paper"])
    parser.add_argument("--penalty", type=float, default=0.1)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    th.set_num_threads(1)
    import dnc_envs  # noqa: F401  (the project's task ids)

    batch = args.n_steps * args.n_envs
    print(f"env {args.env}, n_envs {args.n_envs}, batch {batch} per iteration (DnC: {batch // 4} per context), "
          f"{args.iterations} iterations per run, DnC distils every {args.distillation_period} "
          f"({args.distillation_schedule} schedule)")
    trpo, dnc, trpo_cpu, dnc_cpu, shares, setups = [], [], [], [], [], []
    for round_ in range(args.rounds):
        wall, cpu = trpo_run(args, seed=round_)
        trpo.append(wall)
        trpo_cpu.append(cpu)
        wall, cpu, share, setup = dnc_run(args, seed=round_)
        dnc.append(wall)
        dnc_cpu.append(cpu)
        shares.append(share)
        setups.append(setup)
        print(f"round {round_}: TRPO {trpo[-1]:.0f} samples/s ({trpo_cpu[-1]:.0f} per CPU s), DnC {dnc[-1]:.0f} "
              f"samples/s ({dnc_cpu[-1]:.0f} per CPU s), ratio {dnc[-1] / trpo[-1]:.3f} "
              f"(CPU {dnc_cpu[-1] / trpo_cpu[-1]:.3f}), distillation {100 * share:.1f}% of DnC's CPU time")
    print(f"TRPO samples_per_s: {np.median(trpo):.0f}, per CPU second {np.median(trpo_cpu):.0f} (medians of {args.rounds})")
    print(f"DnC samples_per_s: {np.median(dnc):.0f}, per CPU second {np.median(dnc_cpu):.0f} (medians of {args.rounds})")
    print(f"DnC one-off set-up (partition from 10,000 initial states): {np.median(setups):.1f} s")
    print(f"DnC distillation share of learn time (CPU): {100 * np.median(shares):.1f}% (median of {args.rounds})")
    print(f"ratio DnC/TRPO samples per CPU second: {np.median(dnc_cpu) / np.median(trpo_cpu):.3f}")
    print(f"ratio DnC/TRPO samples_per_s: {np.median(dnc) / np.median(trpo):.3f}")

if __name__ == "__main__":
    main()
