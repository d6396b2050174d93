"""What DnC's rollout loop does with each step: one forward for the slots of every context, the actions the env
takes, and the value bootstrapped where a time limit cut an episode."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import PyTorchObs

from sb3_dnc.dnc.observations import index_observations, stack_observations
from sb3_dnc.dnc.stacked import RolloutOutputs, StackedPolicies, forward_each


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


def bootstrap_truncated(policy: ActorCriticPolicy, gamma: float, rewards: np.ndarray, dones: np.ndarray,
                        infos: list[dict[str, Any]]) -> np.ndarray:
    """
    The rewards with gamma * V(terminal state) added where a time limit cut the episode (as SB3 does), all cut
    slots in one forward: with thousands of slots whose time limits fall on the same step, one forward per slot
    would cost more than the step.

    :param policy: the policy whose critic values the terminal states
    :param gamma: the discount
    :param rewards: the step's rewards of the policy's slots
    :param dones: their dones
    :param infos: their infos
    """
    rewards = rewards.copy()
    cut = [idx for idx in np.flatnonzero(dones).tolist()
           if infos[idx].get("terminal_observation") is not None and infos[idx].get("TimeLimit.truncated", False)]
    if cut:
        terminals = stack_observations([infos[idx]["terminal_observation"] for idx in cut])
        with th.no_grad():
            values = policy.predict_values(policy.obs_to_tensor(terminals)[0]).flatten()
        # the value rounded to the rewards' dtype before the sum, as a Python scalar added to one entry is
        rewards[cut] += (gamma * values.cpu().numpy().astype(np.float64)).astype(rewards.dtype)
    return rewards
