"""Quickstart: train DnC on AntPosition-v0, save it, load it back and evaluate the central policy.

    python examples/quickstart.py                      # about 40,000 steps: a few minutes on 2 cores
    python examples/quickstart.py --timesteps 2048 --n-steps 256 --eval-episodes 1   # a smoke test

The evaluation uses a fresh, unrestricted AntPosition-v0 (goals anywhere on the circle): DnC's ``predict``
acts with the central policy, which needs no context. A budget this small shows the pipeline, not the
paper's results (those take 150 million steps, see sb3_dnc/hyperparams/dnc.yml).
"""

from __future__ import annotations

import argparse
import os
import tempfile

import gymnasium as gym
import torch as th
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from sb3_dnc import DnC  # importing sb3_dnc also registers the tasks (dnc_envs)

ENV_ID = "AntPosition-v0"


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--timesteps", type=int, default=40_960, help="training budget (all contexts together)")
    parser.add_argument("--n-steps", type=int, default=1024, help="steps per context per iteration")
    parser.add_argument("--partition-samples", type=int, default=2000, help="initial states for k-means")
    parser.add_argument("--eval-episodes", type=int, default=5, help="evaluation episodes of the central policy")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    parser.add_argument("--save-path", default=None, help="where to save the model (default: a temporary folder)")
    return parser.parse_args()


def main() -> None:
    args = parse_args()
    th.set_num_threads(1)  # small networks: one thread per process is fastest on a few cores
    model = DnC(
        ENV_ID,  # an env id: DnC makes n_contexts copies, one per context
        n_contexts=4,
        n_steps=args.n_steps,
        distillation_period=3,  # distil often: the budget is tiny (10 iterations) and predict() uses the central policy
        n_partition_samples=args.partition_samples,
        seed=args.seed,
        verbose=1,
    )
    model.learn(total_timesteps=args.timesteps)

    save_path = args.save_path or os.path.join(tempfile.mkdtemp(prefix="dnc_quickstart_"), "dnc_ant_position")
    model.save(save_path)
    loaded = DnC.load(save_path, device="cpu")

    eval_env = Monitor(gym.make(ENV_ID))  # fresh and unrestricted: the whole initial-state distribution
    mean_reward, std_reward = evaluate_policy(loaded, eval_env, n_eval_episodes=args.eval_episodes, deterministic=True)
    print(f"Saved to {save_path}.zip")
    print(f"Central policy on {ENV_ID}: mean return {mean_reward:.2f} +/- {std_reward:.2f} over {args.eval_episodes} episodes")


if __name__ == "__main__":
    main()
