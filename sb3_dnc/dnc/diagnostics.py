"""What a DnC run's policies look like on a set of states: their noise and how far apart they are.

Where DnC ends below its base learner these say why: a central policy far from its local ensemble (or wider
than it) points at the distillation, local policies far apart at a weak penalty, a std that does not shrink at
the exploration noise the policies act with.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch as th
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.policies import ActorCriticPolicy

from sb3_dnc.dnc.observations import ObservationBatch, index_observations, n_observations
from sb3_dnc.dnc.penalty import kl_per_state, pairwise_kl_matrix


def _action_std(policy: ActorCriticPolicy, states: ObservationBatch) -> th.Tensor:
    """The policy's action std per state, averaged over the action dimensions, (n,); NaN for discrete actions."""
    distribution = policy.get_distribution(states).distribution
    if not hasattr(distribution, "scale"):
        return th.full((n_observations(states),), float("nan"), device=policy.device)
    scale = distribution.scale
    return scale.mean(dim=-1) if scale.dim() > 1 else scale


def policy_divergences(
    central: ActorCriticPolicy,
    local_policies: Sequence[ActorCriticPolicy],
    observations: ObservationBatch,
    contexts: np.ndarray,
) -> dict[str, float]:
    """
    The central and local policies compared on states labelled with the context of their episode.

    :param central: the central policy pi_c
    :param local_policies: the local policies pi_i
    :param observations: a batch of observations as the policies take them (normalized where training was)
    :param contexts: (n,) the context of each state's episode (that of its first observation)
    :return: ``central_std`` and ``local_std`` (the mean action std of pi_c and of the episode's pi_i),
        ``ensemble_to_central_kl`` = E_s KL(pi_i(s) || pi_c(s)) (what the distillation minimises) and
        ``pairwise_kl`` = the mean over pairs i != j of E_{s in context i} KL(pi_i || pi_j) (what the penalty
        keeps small; over the contexts that have states)
    """
    contexts = np.asarray(contexts, dtype=int)
    present = [i for i in range(len(local_policies)) if np.any(contexts == i)]
    with th.no_grad():
        states = central.obs_to_tensor(observations)[0]
        per_context = [index_observations(states, th.as_tensor(contexts == i, device=central.device)) for i in present]
        central_std = _action_std(central, states).mean().item()
        local_std = th.cat([_action_std(local_policies[i], s) for i, s in zip(present, per_context)]).mean().item()
        to_central = th.cat([kl_per_state(local_policies[i].get_distribution(s), central.get_distribution(s))
                             for i, s in zip(present, per_context)]).mean().item()
    result = {"central_std": central_std, "local_std": local_std, "ensemble_to_central_kl": to_central,
              "pairwise_kl": float("nan")}
    if len(present) > 1:
        matrix = pairwise_kl_matrix([local_policies[i] for i in present], per_context)
        result["pairwise_kl"] = float(matrix[~np.eye(len(present), dtype=bool)].mean())
    return result


def record_divergences(logger: Logger, policies: Sequence[ActorCriticPolicy], states: Sequence[ObservationBatch]) -> None:
    """Log the mean and largest KL between two local policies on the first one's states (two policies or more)."""
    matrix = pairwise_kl_matrix(policies, states)
    off_diagonal = matrix[~np.eye(len(policies), dtype=bool)]
    logger.record("dnc/pairwise_kl_mean", float(off_diagonal.mean()))
    logger.record("dnc/pairwise_kl_max", float(off_diagonal.max()))
