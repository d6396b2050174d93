"""The central policy's own RL step (the authors' code, ``DnC(central_rl=...)``): rollouts of whole episodes on the
unrestricted task, then one update of a learner of the local learners' class."""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import VecEnv

from sb3_dnc.dnc.context_logger import ContextLogger
from sb3_dnc.dnc.contexts import find_restriction
from sb3_dnc.dnc.local_learner import LocalLearner, bootstrap_truncated
from sb3_dnc.dnc.observations import index_observations


def central_min_steps(n_steps: int, n_contexts: int) -> int:
    """Default least steps per slot of the central policy's own rollouts: one context's batch over every slot."""
    return max(1, n_steps // n_contexts)


def whole_episode_steps(min_steps: int, max_episode_steps: int) -> int:
    """
    Steps per slot of rollouts of whole episodes of at least ``min_steps`` steps per slot (:class:`WholeEpisodes`):
    the episode under way at the last of them ends within ``max_episode_steps - 1`` more.

    :param min_steps: the least recorded steps per slot
    :param max_episode_steps: the env's time limit T
    """
    return min_steps + max_episode_steps - 1


def episode_limit(env: VecEnv) -> int:
    """
    The most steps of a VecEnv's episodes, which whole episodes need: its envs' time limit
    (``spec.max_episode_steps``) or their ``horizon`` attribute (an env that ends every episode after that many steps,
    as the project's tasks declare it), the smaller where both are set.
    """
    spec = env.get_attr("spec", indices=[0])[0]
    limits = [getattr(spec, "max_episode_steps", None)]
    with contextlib.suppress(AttributeError):  # an env without one
        limits.append(env.get_attr("horizon", indices=[0])[0])
    limits = [int(limit) for limit in limits if limit is not None]
    if not limits:
        raise ValueError("central_rl collects whole episodes, which needs the env's episodes to end within a known "
                         "number of steps: a time limit (gymnasium.make(..., max_episode_steps=T), or register the "
                         "env with one) or a horizon attribute")
    return min(limits)


class WholeEpisodes:
    """
    The central policy's rollouts as whole episodes, as rllab's samplers collect paths (never cut): every slot,
    started anew, records its steps until its first episode end after ``min_steps`` of them, then idles (its steps
    are simulated, not recorded) while the other slots finish theirs. With episodes of at most T steps that takes
    :func:`whole_episode_steps` per slot, which the rollout always runs, so every iteration costs the same samples.
    The recorded episodes fill the learner's buffer slot after slot as one env's, where GAE stops at every episode's
    end; a time-limit cut's value is in its last reward, as in the locals' rollouts.

    :param learner: the central policy's learner (its ``rollout_buffer`` is replaced by the recorded episodes')
    :param min_steps: the least recorded steps per slot
    :param max_episode_steps: the env's time limit T
    """

    def __init__(self, learner: LocalLearner, min_steps: int, max_episode_steps: int) -> None:
        self.learner = learner
        self.min_steps = min_steps
        self.n_steps = whole_episode_steps(min_steps, max_episode_steps)
        self._steps: list[list[tuple[Any, ...]]] = []
        self._recording = np.zeros(0, dtype=bool)

    @property
    def policy(self) -> ActorCriticPolicy:
        """The central policy, which acts in these rollouts."""
        return self.learner.policy

    @property
    def n_recorded(self) -> int:
        """The steps recorded so far (the samples the central update learns from)."""
        return sum(len(steps) for steps in self._steps)

    def start_rollout(self) -> None:
        """Start recording on every slot (DnC resets the env before)."""
        self.learner.policy.set_training_mode(False)
        self._steps, self._recording = [], np.zeros(0, dtype=bool)

    def add_step(self, observations: Any, actions: np.ndarray, rewards: np.ndarray, episode_starts: np.ndarray,
                 values: th.Tensor, log_probs: th.Tensor, dones: np.ndarray, infos: list[dict[str, Any]],
                 gamma: float) -> None:
        """Record the step of every slot still recording; a slot stops at its first episode end after ``min_steps``."""
        if not self._steps:
            self._steps, self._recording = [[] for _ in range(len(dones))], np.ones(len(dones), dtype=bool)
        slots = np.flatnonzero(self._recording)
        self.learner.record_episodes([infos[slot] for slot in slots], dones[slots])
        rewards = bootstrap_truncated(self.learner.policy, gamma, rewards[slots], dones[slots],
                                      [infos[slot] for slot in slots])
        for reward, slot in zip(rewards, slots.tolist()):
            one = slice(slot, slot + 1)
            self._steps[slot].append((index_observations(observations, one), actions[one], np.array([reward]),
                                      episode_starts[one], values[one], log_probs[one]))
            if dones[slot] and len(self._steps[slot]) >= self.min_steps:
                self._recording[slot] = False

    def finish_rollout(self, last_observations: Any, dones: np.ndarray) -> None:
        """Fill the learner's buffer with the recorded episodes, slot after slot, and compute their returns."""
        if self._recording.any():
            raise RuntimeError(f"Slots {np.flatnonzero(self._recording).tolist()} did not end an episode within "
                               f"{self.n_steps} steps: an episode outlasted the env's time limit")
        old = self.learner.rollout_buffer
        buffer = type(old)(self.n_recorded, old.observation_space, old.action_space, device=old.device,
                           gae_lambda=old.gae_lambda, gamma=old.gamma, n_envs=1)
        for steps in self._steps:
            for step in steps:
                buffer.add(*step)
        # every recorded episode has ended: nothing to bootstrap after the last step
        buffer.compute_returns_and_advantage(last_values=th.zeros(1), dones=np.ones(1, dtype=bool))
        self.learner.rollout_buffer = buffer


class CentralRL:
    """
    After the local updates and the distillation of every iteration, the central policy collects its own
    rollouts on the unrestricted task (every slot, whole episodes started anew, as rllab's samplers collect paths:
    :class:`WholeEpisodes`) and takes one step of its learner on them, at the local learners' step size, as the
    authors' ``optimize_global_policy`` does. The learner's policy *is* the central policy; its ``n_steps`` is the
    least steps per slot of the rollouts.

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

    def rollout_steps(self, env: VecEnv) -> int:
        """Steps per slot of the central rollouts on ``env``: whole episodes after the learner's ``n_steps``."""
        return whole_episode_steps(self.learner.n_steps, episode_limit(env))

    def step(self, env: VecEnv, collect: Callable[[WholeEpisodes], bool], progress_remaining: float) -> bool:
        """
        Collect the central rollouts with the context restriction lifted, then update the central policy.

        :param env: DnC's context-restricted VecEnv
        :param collect: runs DnC's rollout loop into the recorder from fresh episodes on every slot, for its
            ``n_steps``; False if a callback asked to stop
        :param progress_remaining: the training progress (1 to 0) for the learning-rate schedules
        :return: False if a callback asked to stop training (the update is then skipped)
        """
        restriction = find_restriction(env)
        if restriction is None:
            raise RuntimeError("central_rl needs DnC's context-restricted env (it lifts the restriction for the "
                               "central policy's rollouts); none is in the env's wrapper chain")
        episodes = WholeEpisodes(self.learner, self.learner.n_steps, episode_limit(env))
        with restriction.lifted():
            if not collect(episodes):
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
