"""A fast task with a wide goal distribution for the algorithm tests: move a point to a goal on a circle."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec


class PointGoalEnv(gym.Env):
    """
    A point starts at the origin; the goal is uniform on a circle of radius 1. The action moves the point by
    ``0.1 * a``; the reward is minus the distance to the goal. Observation: (x, y, goal_x, goal_y).

    :param horizon: episode length
    :param discrete: 5 discrete actions (stay, +x, -x, +y, -y) instead of a 2-d Box
    :param dict_observations: Dict observation {"observation": position, "desired_goal": goal}
    """

    metadata = {"render_modes": []}

    def __init__(self, horizon: int = 20, discrete: bool = False, dict_observations: bool = False) -> None:
        self.horizon = horizon
        self.discrete = discrete
        self.dict_observations = dict_observations
        box = spaces.Box(-3.0, 3.0, (2,), np.float32)
        if dict_observations:
            self.observation_space = spaces.Dict({"observation": box, "desired_goal": box})
        else:
            self.observation_space = spaces.Box(-3.0, 3.0, (4,), np.float32)
        self.action_space = spaces.Discrete(5) if discrete else spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.position = np.zeros(2)
        self.goal = np.zeros(2)
        self.t = 0
        # the time limit a registered env's spec carries (whole episodes of DnC's central_rl read it)
        self.spec = EnvSpec("PointGoal-v0", max_episode_steps=horizon)
        # what carries the initial-state randomness, as the project's tasks declare it
        self.context_features = ("desired_goal",) if dict_observations else (2, 3)

    def _obs(self):
        if self.dict_observations:
            return {"observation": self.position.astype(np.float32), "desired_goal": self.goal.astype(np.float32)}
        return np.concatenate([self.position, self.goal]).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        angle = self.np_random.uniform(-np.pi, np.pi)
        self.goal = np.array([np.cos(angle), np.sin(angle)])
        self.position = np.zeros(2)
        self.t = 0
        return self._obs(), {}

    def step(self, action):
        if self.discrete:
            move = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], dtype=float)[int(action)]
        else:
            move = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        self.position = np.clip(self.position + 0.1 * move, -3.0, 3.0)
        self.t += 1
        distance = float(np.linalg.norm(self.position - self.goal))
        truncated = self.t >= self.horizon
        info = {"is_success": distance < 0.1} if truncated else {}
        return self._obs(), -distance, False, truncated, info


class ConstantStartEnv(PointGoalEnv):
    """Every episode starts in the same state (a single distinct initial state)."""

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = super().reset(seed=seed, options=options)
        self.goal = np.array([1.0, 0.0])
        return self._obs(), info


class GoalFixedAfterResets(PointGoalEnv):
    """
    The goal is uniform on the circle for the first ``free_resets`` resets, then always at (1, 0): the other
    contexts become unreachable. Counts its resets in ``n_resets``.

    :param free_resets: resets with a random goal
    """

    def __init__(self, free_resets: int = 100, **kwargs) -> None:
        super().__init__(**kwargs)
        self.free_resets = free_resets
        self.n_resets = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = super().reset(seed=seed, options=options)
        self.n_resets += 1
        if self.n_resets > self.free_resets:
            self.goal = np.array([1.0, 0.0])
        return self._obs(), info


class NaNInThirdQuadrantEnv(PointGoalEnv):
    """
    Returns a NaN position at step ``nan_step`` of every episode whose goal lies in the quadrant x < 0, y < 0
    (context 0 of the tests' ``goal_quadrant`` partition).

    :param nan_step: the step of the episode whose observation is NaN
    """

    def __init__(self, nan_step: int = 5, **kwargs) -> None:
        super().__init__(**kwargs)
        self.nan_step = nan_step

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        if self.t == self.nan_step and self.goal[0] < 0 and self.goal[1] < 0:
            obs[0] = np.nan
        return obs, reward, terminated, truncated, info
