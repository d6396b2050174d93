"""The central policy's own RL step (the authors' code, ``DnC(central_rl=...)``): rollouts on the unrestricted task,
then one update of a learner of the local learners' class."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import VecEnv

from sb3_dnc.dnc.context_logger import ContextLogger
from sb3_dnc.dnc.contexts import find_restriction
from sb3_dnc.dnc.local_learner import LocalLearner


def central_rollout_steps(n_steps: int, n_contexts: int) -> int:
    """Default steps per slot of the central policy's own rollouts: one context's batch over every slot."""
    return max(1, n_steps // n_contexts)


class CentralRL:
    """
    After the local updates and the distillation of every iteration, the central policy collects its own
    rollouts on the unrestricted task (every slot, episodes started anew, as rllab's samplers start new paths)
    and takes one step of its learner on them, at the local learners' step size, as the authors'
    ``optimize_global_policy`` does. The learner's policy *is* the central policy.

    :param learner: the central policy's learner, for every slot of the VecEnv
    """

    def __init__(self, learner: LocalLearner) -> None:
        self.learner = learner

    @classmethod
    def build(
        cls,
        learner_class: type[LocalLearner],
        policy: str | type[ActorCriticPolicy],
        observation_space: spaces.Space,
        action_space: spaces.Space,
        n_slots: int,
        **learner_kwargs: Any,
    ) -> CentralRL:
        """
        The central step with a learner of ``learner_class`` over ``n_slots`` slots.

        :param learner_class: the local learners' class
        :param policy: the policy class (or its alias)
        :param observation_space: the task's observation space
        :param action_space: the task's action space
        :param n_slots: the VecEnv's slots
        :param learner_kwargs: the learner's hyperparameters (``n_steps``: steps per slot of the central rollouts)
        """
        return cls(learner_class.for_context(policy, observation_space, action_space, n_slots, **learner_kwargs))

    @property
    def policy(self) -> ActorCriticPolicy:
        """The central policy."""
        return self.learner.policy

    def step(self, env: VecEnv, collect: Callable[[LocalLearner], bool], progress_remaining: float) -> bool:
        """
        Collect the central rollouts with the context restriction lifted, then update the central policy.

        :param env: DnC's context-restricted VecEnv
        :param collect: fills a learner's buffer from fresh episodes on every slot (DnC's rollout loop); False if
            a callback asked to stop
        :param progress_remaining: the training progress (1 to 0) for the learning-rate schedules
        :return: False if a callback asked to stop training (the update is then skipped)
        """
        restriction = find_restriction(env)
        if restriction is None:
            raise RuntimeError("central_rl needs DnC's context-restricted env (it lifts the restriction for the "
                               "central policy's rollouts); none is in the env's wrapper chain")
        with restriction.lifted():
            if not collect(self.learner):
                return False
        self.learner.train(penalty=None, progress_remaining=progress_remaining)
        return True

    def set_logger(self, logger: Logger, clear_episodes: bool) -> None:
        """Log the central update under ``central/``; forget its episodes when a new run starts."""
        self.learner.set_logger(ContextLogger(logger, "central"))
        if clear_episodes:
            self.learner.clear_episodes()


def central_rl_overrides(central_rl: bool | dict[str, Any]) -> dict[str, Any] | None:
    """
    ``DnC(central_rl=...)`` as the central learner's overrides of the local learners' hyperparameters.

    :param central_rl: False, True, or a dict of hyperparameters (``n_steps`` per slot, ...)
    :return: None without a central RL step, else the overrides (empty for True)
    """
    if isinstance(central_rl, bool):
        return {} if central_rl else None
    if not isinstance(central_rl, dict):
        raise ValueError(f"central_rl must be a bool or a dict of the central learner's hyperparameters, got {central_rl!r}")
    n_steps = central_rl.get("n_steps", 1)
    if not isinstance(n_steps, int | np.integer) or n_steps < 1:
        raise ValueError(f"central_rl n_steps must be >= 1 step per slot, got {n_steps!r}")
    return dict(central_rl)
