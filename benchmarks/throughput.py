"""Samples per second of DnC (4 contexts) against sb3-contrib TRPO with the same batch, n_envs and network.

Runs are alternated in one process session (TRPO, DnC, TRPO, DnC, ...) so that machine load affects both
alike. Each run times ``learn`` over a fixed number of iterations after construction (DnC's one-off
partition sampling is reported on its own line). The DnC run distils once per ``--distillation-period``
iterations with the default distillation settings, so set the period to the number of iterations to
include one distillation per run. The last line is the requirement's figure.

    python benchmarks/throughput.py --env Ant-v5 --n-envs 8 --n-steps 512 --iterations 10 --rounds 3
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch as th
from sb3_contrib import TRPO
from stable_baselines3.common.env_util import make_vec_env

from sb3_dnc import DnC

NET = dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]))


def time_learn(model, total_timesteps: int) -> float:
    start = time.perf_counter()
    model.learn(total_timesteps)
    return total_timesteps / (time.perf_counter() - start)


def trpo_run(args, seed: int) -> float:
    env = make_vec_env(args.env, n_envs=args.n_envs, seed=seed)
    model = TRPO("MlpPolicy", env, n_steps=args.n_steps, policy_kwargs=NET, seed=seed)
    speed = time_learn(model, args.iterations * args.n_steps * args.n_envs)
    env.close()
    return speed


def dnc_run(args, seed: int) -> tuple[float, float]:
    env = make_vec_env(args.env, n_envs=args.n_envs, seed=seed)
    start = time.perf_counter()
    model = DnC(
        "MlpPolicy",
        env,
        n_contexts=4,
        n_steps=args.n_steps,
        penalty=args.penalty,
        distillation_period=args.distillation_period,
        policy_kwargs=NET,
        seed=seed,
    )
    setup = time.perf_counter() - start
    speed = time_learn(model, args.iterations * args.n_steps * args.n_envs)
    assert model.n_distillations == args.iterations // args.distillation_period
    env.close()
    return speed, setup


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="Ant-v5")
    parser.add_argument("--n-envs", type=int, default=8, help="slots, a multiple of 4 (2 per context by default)")
    parser.add_argument("--n-steps", type=int, default=512, help="steps per slot per iteration")
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--distillation-period", type=int, default=10)
    parser.add_argument("--penalty", type=float, default=0.1)
    parser.add_argument("--rounds", type=int, default=3)
    args = parser.parse_args()
    th.set_num_threads(1)
    import dnc_envs  # noqa: F401  (the project's task ids)

    batch = args.n_steps * args.n_envs
    print(f"env {args.env}, n_envs {args.n_envs}, batch {batch} per iteration (DnC: {batch // 4} per context), "
          f"{args.iterations} iterations per run, DnC distils every {args.distillation_period}")
    trpo, dnc, setups = [], [], []
    for round_ in range(args.rounds):
        trpo.append(trpo_run(args, seed=round_))
        speed, setup = dnc_run(args, seed=round_)
        dnc.append(speed)
        setups.append(setup)
        print(f"round {round_}: TRPO {trpo[-1]:.0f} samples/s, DnC {dnc[-1]:.0f} samples/s, ratio {dnc[-1] / trpo[-1]:.3f}")
    print(f"TRPO samples_per_s: {np.median(trpo):.0f} (median of {args.rounds})")
    print(f"DnC samples_per_s: {np.median(dnc):.0f} (median of {args.rounds})")
    print(f"DnC one-off set-up (partition from 10,000 initial states): {np.median(setups):.1f} s")
    print(f"ratio DnC/TRPO samples_per_s: {np.median(dnc) / np.median(trpo):.3f}")


if __name__ == "__main__":
    main()
