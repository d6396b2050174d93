"""Where a long run's ants end: stored grid trials played with mean actions on many episodes of the full task
distribution, each episode's distance to the goal followed step by step.

    python benchmarks/goal_reach.py --store benchmarks/resume/long_antpos_kl --methods dnc dnc_ppo ppo \\
        --seeds 0 1 --episodes 100

The grid counts an episode a success when the ant is within the radius at its last step (``info["is_success"]``).
Printed per trial, on the same initial states as its grid evaluations (the first of them are those episodes):
success as the grid counts it, the share of episodes that come within the radius at any step, of those the share of
the steps after the first arrival spent within it and the median step of arrival, the quartiles of the final and of
the closest distance, the episodes that ended early (a fall), and the success by the goal's direction (quadrants
of its angle round the start). A policy that arrives and leaves, one that stops short and one that fails towards
some directions read differently here, where one success rate looks the same.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
from typing import Any

import numpy as np
import torch as th
from branch import load_stored
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecEnv

from sb3_dnc.benchmark.trial import eval_seed, make_eval_env, sync_normalization, time_limit
from sb3_dnc.methods import is_dnc


def follow_episodes(model: BaseAlgorithm, env: VecEnv, n_episodes: int, seed: int,
                    agent: Any = None) -> list[dict[str, Any]]:
    """
    ``n_episodes`` episodes of mean actions; each one's distance to the goal at every step and its goal.

    :param model: the trained model (its normalization statistics; its central policy plays unless ``agent``)
    :param env: the trial's evaluation env
    :param n_episodes: the episodes to play
    :param seed: the evaluation env's seed (the grid's evaluations use :func:`eval_seed`)
    :param agent: what plays instead of the model (a DnC model's ``local_ensemble()``)
    :return: per episode ``distances`` (one per step) and ``goal`` (x, y)
    """
    sync_normalization(model, env)
    env.seed(seed)
    episodes: list[dict[str, Any]] = []
    running: list[list[float]] = [[] for _ in range(env.num_envs)]
    goals: list[Any] = [None] * env.num_envs

    def record(local_vars: dict[str, Any], _globals: dict[str, Any]) -> None:
        i, info = local_vars["i"], local_vars["info"]
        running[i].append(float(info["distance_to_goal"]))
        goals[i] = np.asarray(info["goal"], dtype=float) if goals[i] is None else goals[i]
        if local_vars["done"]:
            episodes.append({"distances": np.array(running[i]), "goal": goals[i]})
            running[i], goals[i] = [], None

    evaluate_policy(model if agent is None else agent, env, n_eval_episodes=n_episodes, deterministic=True,
                    callback=record)
    return episodes


def summarize(episodes: list[dict[str, Any]], radius: float, horizon: int) -> dict[str, Any]:
    """
    What the episodes' distances say about reaching the goal.

    :param episodes: from :func:`follow_episodes`
    :param radius: the success radius (m)
    :param horizon: the episodes' time limit (an episode shorter than it ended early)
    :return: the figures printed per trial
    """
    final = np.array([episode["distances"][-1] for episode in episodes])
    closest = np.array([episode["distances"].min() for episode in episodes])
    reached = [episode["distances"] < radius for episode in episodes]
    arrived = [np.flatnonzero(within) for within in reached]
    stays = [within[steps[0]:].mean() for within, steps in zip(reached, arrived, strict=True) if len(steps)]
    angles = np.array([np.arctan2(episode["goal"][1], episode["goal"][0]) % (2 * np.pi) for episode in episodes])
    quadrant = (angles // (np.pi / 2)).astype(int)
    return {
        "episodes": len(episodes),
        "success": float((final < radius).mean()),
        "ever_within": float((closest < radius).mean()),
        "share_of_steps_within_after_arrival": float(np.mean(stays)) if stays else float("nan"),
        "median_arrival_step": float(np.median([steps[0] for steps in arrived if len(steps)])) if stays else float("nan"),
        "final_quartiles": np.percentile(final, [25, 50, 75]).round(3).tolist(),
        "closest_quartiles": np.percentile(closest, [25, 50, 75]).round(3).tolist(),
        "ended_early": int(sum(len(episode["distances"]) < horizon for episode in episodes)),
        "success_by_quadrant": [float((final[quadrant == q] < radius).mean()) if (quadrant == q).any() else float("nan")
                                for q in range(4)],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--store", required=True, help="a grid's resume store")
    parser.add_argument("--task", default="AntPosition-v0", help="a task whose info has distance_to_goal and goal")
    parser.add_argument("--methods", nargs="+", default=["dnc", "dnc_ppo", "ppo"])
    parser.add_argument("--penalty", type=float, default=0.1, help="the DnC trials' penalty")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0], help="the trials' seeds")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--radius", type=float, default=0.5, help="the success radius (AntPosition's: 0.5 m)")
    parser.add_argument("--ensemble", action="store_true",
                        help="a DnC trial's local ensemble (the oracle) plays the same episodes too")
    parser.add_argument("--json", default=None, help="also write the figures to this file")
    args = parser.parse_args()
    if args.episodes < 1 or args.radius <= 0:
        parser.error(f"--episodes must be at least 1 and --radius positive, got {args.episodes} and {args.radius}")
    th.set_num_threads(1)
    work = tempfile.mkdtemp(prefix="goal_reach_")
    results = []
    try:
        for seed in args.seeds:
            for method in args.methods:
                model, settings, _ = load_stored(args.store, method, args.task, args.penalty, seed, work)
                players = {"central": None}
                if args.ensemble and is_dnc(method):
                    players["local ensemble"] = model.local_ensemble()
                env = make_eval_env(settings)
                for player, agent in players.items():  # each on the same episodes: the env is seeded anew
                    episodes = follow_episodes(model, env, args.episodes, eval_seed(settings), agent)
                    figures = {"method": method, "seed": seed, "player": player, "samples": int(model.num_timesteps),
                               **summarize(episodes, args.radius, time_limit(settings))}
                    results.append(figures)
                    report(figures, args.radius)
                env.close()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"store": args.store, "task": args.task, "radius": args.radius, "results": results}, handle,
                      indent=1)


def report(figures: dict[str, Any], radius: float) -> None:
    """One trial's (and player's) figures on one line."""
    player = "" if figures["player"] == "central" else f" [{figures['player']}]"
    print(f"{figures['method']}{player} seed {figures['seed']} at {figures['samples']:,} samples, "
          f"{figures['episodes']} episodes: "
          f"success {figures['success']:.2f}, ever within {radius} m {figures['ever_within']:.2f}, "
          f"steps within after arrival {figures['share_of_steps_within_after_arrival']:.2f}, median "
          f"arrival step {figures['median_arrival_step']:.0f}; final distance quartiles "
          f"{figures['final_quartiles']}, closest {figures['closest_quartiles']}; ended early "
          f"{figures['ended_early']}; success by goal quadrant "
          + " ".join(f"{rate:.2f}" for rate in figures["success_by_quadrant"]), flush=True)


if __name__ == "__main__":
    main()
