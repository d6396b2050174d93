"""DnC on your own Gymnasium env: choosing the clustering features, or giving the partition yourself.

    python examples/custom_env.py                   # three short runs, a minute or two on 2 cores
    python examples/custom_env.py --timesteps 1024  # a smoke test

The env below is a point mass that must reach a goal drawn from a wide square: the initial-state
distribution is wide and structured (the goal position), which is where DnC's contexts help. Three ways to
define the contexts are shown:

1. k-means on chosen observation features (``context_features=[2, 3]``: the goal, not the start state);
2. a manual 2 x 2 grid over the goal coordinates (:class:`sb3_dnc.GridPartition`, the paper's "manual" one);
3. any callable from a batch of observations to context ids (``partition=goal_quadrant``).
"""

from __future__ import annotations

import argparse

import gymnasium as gym
import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from sb3_dnc import DnC, GridPartition

ENV_ID = "PointReach-v0"
GOAL_X, GOAL_Y = 2, 3  # indices of the goal in the observation


class PointReachEnv(gym.Env):
    """
    A point mass in the plane must reach a goal drawn uniformly from a 4 m x 4 m square.

    Observation: (x, y, goal_x, goal_y, vx, vy); action: a force in [-1, 1]^2; reward: minus the distance to
    the goal, minus a small control cost. Success: closer than 0.2 m at the end of the episode.

    :param goal_range: half-width of the square the goal is drawn from
    """

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(self, goal_range: float = 2.0, render_mode: str | None = None) -> None:
        self.goal_range = goal_range
        self.render_mode = render_mode
        high = np.full(6, np.inf, dtype=np.float32)
        self.observation_space = spaces.Box(-high, high, dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.position = np.zeros(2)
        self.velocity = np.zeros(2)
        self.goal = np.zeros(2)

    def _obs(self) -> np.ndarray:
        return np.concatenate([self.position, self.goal, self.velocity]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.goal = self.np_random.uniform(-self.goal_range, self.goal_range, 2)  # the wide part
        self.position = self.np_random.uniform(-0.1, 0.1, 2)
        self.velocity = np.zeros(2)
        return self._obs(), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        action = np.clip(action, -1.0, 1.0)
        self.velocity = 0.9 * self.velocity + 0.1 * action
        self.position = self.position + 0.1 * self.velocity * 10
        distance = float(np.linalg.norm(self.position - self.goal))
        reward = -distance - 0.01 * float(np.square(action).sum())
        return self._obs(), reward, False, False, {"is_success": distance < 0.2}

    def render(self) -> np.ndarray:
        """A 64 x 64 top view: the point in white, the goal in red."""
        image = np.zeros((64, 64, 3), dtype=np.uint8)
        for xy, color in ((self.goal, (255, 0, 0)), (self.position, (255, 255, 255))):
            col, row = np.clip(((xy / (2 * self.goal_range) + 0.5) * 63).astype(int), 0, 63)
            image[63 - row, col] = color
        return image


def goal_quadrant(observations: np.ndarray) -> np.ndarray:
    """A hand-written partition: the quadrant of the goal (0..3), for a batch of observations."""
    return (observations[:, GOAL_X] > 0).astype(int) + 2 * (observations[:, GOAL_Y] > 0).astype(int)


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--timesteps", type=int, default=20_480, help="training budget of each run")
    parser.add_argument("--n-steps", type=int, default=256, help="steps per context per iteration")
    parser.add_argument("--eval-episodes", type=int, default=20, help="evaluation episodes of each central policy")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    return parser.parse_args()


def train_and_evaluate(name: str, args: argparse.Namespace, **dnc_kwargs) -> float:
    """Train DnC with the given context settings and print the central policy's return on the whole task."""
    model = DnC(ENV_ID, n_contexts=4, n_steps=args.n_steps, distillation_period=5, n_partition_samples=2000,
                seed=args.seed, **dnc_kwargs)
    model.learn(total_timesteps=args.timesteps)
    rho = ", ".join(f"{weight:.2f}" for weight in model.partition.weights)
    mean_reward, _ = evaluate_policy(model, Monitor(gym.make(ENV_ID)), n_eval_episodes=args.eval_episodes)
    print(f"{name:<34} rho = [{rho}]  central policy return {mean_reward:8.2f}")
    return mean_reward


def main() -> None:
    args = parse_args()
    th.set_num_threads(1)
    if ENV_ID not in gym.registry:
        gym.register(ENV_ID, entry_point=PointReachEnv, max_episode_steps=50)
    observation_space = gym.make(ENV_ID).observation_space

    # 1. k-means, but only on the goal coordinates: the start state barely varies and would only add noise
    train_and_evaluate("k-means on context_features=[2, 3]", args, context_features=[GOAL_X, GOAL_Y])
    # 2. the paper's manual partition: a 2 x 2 grid along the axes of stochasticity (split at 0)
    grid = GridPartition(observation_space, axes=[(GOAL_X, 0.0), (GOAL_Y, 0.0)])
    train_and_evaluate("GridPartition over the goal", args, partition=grid)
    # 3. any callable from observations to context ids
    train_and_evaluate("partition=goal_quadrant (callable)", args, partition=goal_quadrant)


if __name__ == "__main__":
    main()
