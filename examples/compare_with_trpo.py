"""DnC against sb3-contrib's TRPO at equal samples on one task: a table and a learning-curve plot.

    python examples/compare_with_trpo.py                          # AntPosition-v0, 40,960 steps each
    python examples/compare_with_trpo.py --env Picking-v0 --timesteps 200000 --plot curves.png
    python examples/compare_with_trpo.py --timesteps 2048 --n-steps 256 --eval-episodes 1   # a smoke test

As in the paper (Appendix A), TRPO gets ``n_contexts`` times the per-context batch of DnC for each update,
so both see the same number of samples per iteration and in total, and both take the paper's TRPO step:
``--target-kl`` is the paper's D_KL (the KL summed over action dimensions), which DnC's local learners bound
directly and sb3-contrib's TRPO receives as ``D_KL / |A|`` (``sb3_dnc.methods.PaperTRPO``). Both are evaluated
on a fresh, unrestricted env (DnC with its central policy, which the authors' schedule distils from the local
policies every iteration) after every iteration once ``--eval-every`` steps passed.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import matplotlib

matplotlib.use("Agg")  # headless: write the figure to a file
import matplotlib.pyplot as plt
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from sb3_dnc import DnC  # importing sb3_dnc also registers the tasks (dnc_envs)
from sb3_dnc.methods import PaperTRPO

NET_ARCH = dict(pi=[150, 100, 50], vf=[150, 100, 50])  # Appendix A, for both methods


class LearningCurve(BaseCallback):
    """
    Evaluate the model on a fresh env at the end of a rollout, every ``eval_every`` timesteps.

    :param env_id: the task
    :param eval_every: timesteps between evaluations
    :param n_episodes: episodes per evaluation
    :param seed: seed of the evaluation env
    """

    def __init__(self, env_id: str, eval_every: int, n_episodes: int, seed: int) -> None:
        super().__init__()
        self.eval_env = Monitor(gym.make(env_id))
        self.eval_env.reset(seed=seed)
        self.eval_every = eval_every
        self.n_episodes = n_episodes
        self.next_eval = 0
        self.timesteps: list[int] = []
        self.returns: list[float] = []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        if self.num_timesteps >= self.next_eval:
            self.evaluate()
            self.next_eval = self.num_timesteps + self.eval_every

    def evaluate(self) -> float:
        """Evaluate now and record the point of the curve."""
        mean_return, _ = evaluate_policy(self.model, self.eval_env, n_eval_episodes=self.n_episodes)
        self.timesteps.append(self.model.num_timesteps)
        self.returns.append(float(mean_return))
        return float(mean_return)


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="AntPosition-v0", help="task id")
    parser.add_argument("--timesteps", type=int, default=40_960, help="samples for each method")
    parser.add_argument("--n-contexts", type=int, default=4, help="DnC contexts")
    parser.add_argument("--n-steps", type=int, default=1024, help="DnC steps per context per iteration")
    parser.add_argument("--target-kl", type=float, default=0.01,
                        help="TRPO step size of both methods, the paper's D_KL (summed over action dimensions)")
    parser.add_argument("--penalty", type=float, default=None, help="DnC penalty alpha (default: DnC's)")
    parser.add_argument("--eval-every", type=int, default=8192, help="timesteps between evaluations")
    parser.add_argument("--eval-episodes", type=int, default=3, help="episodes per evaluation")
    parser.add_argument("--partition-samples", type=int, default=2000, help="initial states for k-means")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    parser.add_argument("--plot", default="compare_with_trpo.png", help="learning-curve figure")
    return parser.parse_args()


def make_models(args: argparse.Namespace) -> dict[str, BaseAlgorithm]:
    """DnC with n_steps per context, and TRPO with n_contexts * n_steps per update (equal samples)."""
    dnc_kwargs = {} if args.penalty is None else {"penalty": args.penalty}
    dnc = DnC(args.env, n_contexts=args.n_contexts, n_steps=args.n_steps, local_kwargs=dict(target_kl=args.target_kl),
              distillation_period=5, distillation_kwargs=dict(between_distillations="authors"),
              n_partition_samples=args.partition_samples, seed=args.seed, **dnc_kwargs)
    # sb3-contrib's TRPO, given target_kl = D_KL / |A| (its KL is averaged over the action dimensions)
    trpo = PaperTRPO("MlpPolicy", args.env, n_steps=args.n_contexts * args.n_steps, target_kl=args.target_kl,
                     policy_kwargs=dict(net_arch=NET_ARCH), seed=args.seed)
    return {"DnC": dnc, "TRPO": trpo}


def run(name: str, model: BaseAlgorithm, args: argparse.Namespace) -> dict:
    """Train one method and return its curve and final evaluation."""
    curve = LearningCurve(args.env, args.eval_every, args.eval_episodes, args.seed)
    start = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=curve)
    seconds = time.perf_counter() - start
    if not curve.timesteps or curve.timesteps[-1] != model.num_timesteps:
        curve.evaluate()  # the final policy
    batch = model.n_steps * model.n_envs
    return {"name": name, "batch": batch, "timesteps": curve.timesteps, "returns": curve.returns,
            "samples": model.num_timesteps, "seconds": seconds}


def print_table(results: list[dict], env_id: str) -> None:
    print(f"\n{env_id}: final return of the policy that acts on the whole task (DnC: central policy)")
    print(f"{'method':<6} {'samples/iter':>12} {'samples':>9} {'final return':>13} {'best return':>12} {'time [s]':>9}")
    for r in results:
        print(f"{r['name']:<6} {r['batch']:>12} {r['samples']:>9} {r['returns'][-1]:>13.2f} "
              f"{max(r['returns']):>12.2f} {r['seconds']:>9.1f}")


def plot(results: list[dict], env_id: str, path: str) -> None:
    fig, ax = plt.subplots(figsize=(6, 4))
    for r in results:
        ax.plot(np.asarray(r["timesteps"]), r["returns"], marker="o", label=f"{r['name']} ({r['batch']} samples/iter)")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("evaluation return")
    ax.set_title(f"{env_id}: DnC vs TRPO at equal samples")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    print(f"Learning curves saved to {path}")


def main() -> None:
    args = parse_args()
    th.set_num_threads(1)
    results = [run(name, model, args) for name, model in make_models(args).items()]
    print_table(results, args.env)
    plot(results, args.env, args.plot)


if __name__ == "__main__":
    main()
