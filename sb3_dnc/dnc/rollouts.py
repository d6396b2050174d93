"""What DnC's rollout loop does with each step: one forward for the slots of every context, and the actions the env
takes."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import PyTorchObs

from sb3_dnc.dnc.observations import index_observations
from sb3_dnc.dnc.stacked import RolloutOutputs, StackedPolicies, forward_each


class RolloutSink(Protocol):
    """What DnC's rollout loop fills with the steps of a block of slots: a local learner, or the central policy's
    :class:`~sb3_dnc.dnc.central_rl.WholeEpisodes`."""

    def start_rollout(self) -> None:
        """Get ready for a new rollout (the policy in evaluation mode, the buffer emptied)."""

    def add_step(self, observations: Any, actions: np.ndarray, rewards: np.ndarray, episode_starts: np.ndarray,
                 values: th.Tensor, log_probs: th.Tensor, dones: np.ndarray, infos: list[dict[str, Any]],
                 gamma: float) -> None:
        """Record one step of the block's slots."""

    def finish_rollout(self, last_observations: Any, dones: np.ndarray) -> None:
        """The returns and advantages of the rollout, from the states it ends in."""


def rollout_policy(policies: Sequence[ActorCriticPolicy], slices: Sequence[slice]) -> Callable[[PyTorchObs], RolloutOutputs]:
    """
    The policies of consecutive blocks of slots acting together: one batched forward where they can be stacked
    (:class:`~sb3_dnc.dnc.stacked.StackedPolicies`), else one forward per block.

    :param policies: one policy per block
    :param slices: the slots of each block
    """
    stacked = StackedPolicies.build(policies)
    if stacked is not None:
        return stacked
    return lambda obs: forward_each(policies, [index_observations(obs, s) for s in slices])


def env_actions(policy: ActorCriticPolicy, action_space: spaces.Space, actions: np.ndarray) -> np.ndarray:
    """The actions the env takes: clipped to a Box (or unscaled from a squashing policy's [-1, 1]), as SB3 does."""
    if not isinstance(action_space, spaces.Box):
        return actions
    if policy.squash_output:
        return policy.unscale_action(actions)
    return np.clip(actions, action_space.low, action_space.high)
