"""The oracle ensemble of local policies (paper, Appendix D, "Final Local Policies")."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import VecNormalize

from sb3_dnc.dnc.contexts import ContextPartition
from sb3_dnc.dnc.observations import index_observations, n_observations


class LocalEnsemble:
    """
    Acts in each episode with the local policy of the context of the episode's first observation.

    Has SB3's ``predict`` signature, so ``evaluate_policy(model.local_ensemble(), env)`` works. The context
    of each environment is kept in the returned ``state``.

    :param policies: the local policies, one per context
    :param partition: the context partition (defined on raw observations)
    :param vec_normalize: the training VecNormalize, if any, to map normalized observations back to raw ones
    """

    def __init__(
        self, policies: Sequence[ActorCriticPolicy], partition: ContextPartition, vec_normalize: VecNormalize | None = None
    ) -> None:
        self.policies = list(policies)
        self.partition = partition
        self.vec_normalize = vec_normalize

    def predict(
        self,
        observation: np.ndarray | dict[str, np.ndarray],
        state: np.ndarray | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = False,
    ) -> tuple[np.ndarray, np.ndarray]:
        """
        :param observation: batch of (possibly normalized) observations, or a single one
        :param state: context of each environment from the previous call, or None at the start
        :param episode_start: which environments start an episode with this observation
        :param deterministic: act with the mean action
        :return: actions and the contexts (the next ``state``)
        """
        _, vectorized = self.policies[0].obs_to_tensor(observation)
        if not vectorized:  # a single observation: as a batch of one
            actions, state = self.predict(index_observations(observation, None), state, episode_start, deterministic)
            return actions[0], state
        n = n_observations(observation)
        contexts = np.full(n, -1) if state is None else np.array(state, dtype=int)
        starting = np.ones(n, dtype=bool) if episode_start is None else np.asarray(episode_start, dtype=bool)
        starting |= contexts < 0
        if starting.any():
            raw = self._raw(observation)
            contexts[starting] = self.partition(index_observations(raw, starting))
        actions = None
        for context in np.unique(contexts):
            rows = contexts == context
            context_actions, _ = self.policies[context].predict(index_observations(observation, rows),
                                                                deterministic=deterministic)
            if actions is None:
                actions = np.zeros((n, *context_actions.shape[1:]), dtype=context_actions.dtype)
            actions[rows] = context_actions
        return actions, contexts

    def _raw(self, observation):
        if self.vec_normalize is None:
            return observation
        return self.vec_normalize.unnormalize_obs(observation)

