"""KL penalties handed to the local TRPO learners as penalty callbacks.

A penalty callback is called with the learner's current policy and returns a differentiable scalar that the
learner subtracts from its surrogate objective. The other policies are fixed targets for the duration of
one update, so their distributions are computed once, when the callback is built.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence

import numpy as np
import torch as th
from stable_baselines3.common.distributions import Distribution, kl_divergence, sum_independent_dims
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import PyTorchObs
from torch.distributions import Distribution as TorchDistribution


def action_distribution(policy: ActorCriticPolicy, observations: PyTorchObs) -> Distribution:
    """
    The policy's action distribution on a batch of observations, as an object of its own.

    SB3 policies return the same distribution object from every ``get_distribution`` call, so a
    distribution kept across calls must be copied.

    :param policy: an actor-critic policy
    :param observations: batch of observations (tensors)
    :return: the action distribution
    """
    return copy.copy(policy.get_distribution(observations))


def kl_per_state(p: Distribution | TorchDistribution, q: Distribution | TorchDistribution) -> th.Tensor:
    """
    KL(p(.|s) || q(.|s)) of each state of a batch, analytic, shape (n,); SB3 or torch distributions.

    SB3's ``kl_divergence`` returns a diagonal Gaussian's KL per action dimension; the KL of the
    distribution is their sum.
    """
    kl = th.distributions.kl_divergence(p, q) if isinstance(p, TorchDistribution) else kl_divergence(p, q)
    return sum_independent_dims(kl) if kl.dim() > 1 else kl


def mean_kl(p: Distribution, q: Distribution) -> th.Tensor:
    """E_s KL(p(.|s) || q(.|s)) over a batch."""
    return kl_per_state(p, q).mean()


class PairwiseKLPenalty:
    """
    The DnC penalty of local policy pi_i (paper, Eq. 5, the terms of Eq. 4 that depend on pi_i)::

        alpha * rho_i * sum_{j != i} rho_j * ( E_{s ~ D_i} KL(pi_i || pi_j) + E_{s ~ D_j} KL(pi_j || pi_i) )

    The first term constrains pi_i on its own context, the second makes pi_i mimic pi_j on context j.

    :param context: index i of the penalized local policy
    :param policies: all local policies (pi_j for j != i are fixed targets)
    :param observations: per context j, the states D_j of its latest batch
    :param weights: context weights rho
    :param alpha: penalty coefficient
    """

    def __init__(
        self,
        context: int,
        policies: Sequence[ActorCriticPolicy],
        observations: Sequence[PyTorchObs],
        weights: np.ndarray,
        alpha: float,
    ) -> None:
        self.context = context
        self.others = [j for j in range(len(policies)) if j != context]
        self.observations = observations
        self.weights = [float(w) for w in weights]
        self.alpha = alpha
        with th.no_grad():
            # pi_j on D_i (own context) and pi_j on D_j (theirs), fixed during the update of pi_i
            self.targets_on_own = {j: action_distribution(policies[j], observations[context]) for j in self.others}
            self.targets_on_theirs = {j: action_distribution(policies[j], observations[j]) for j in self.others}

    def __call__(self, policy: ActorCriticPolicy) -> th.Tensor:
        own = action_distribution(policy, self.observations[self.context])
        total = th.zeros((), device=policy.device)
        for j in self.others:
            on_theirs = action_distribution(policy, self.observations[j])
            own_context = mean_kl(own, self.targets_on_own[j])
            other_context = mean_kl(self.targets_on_theirs[j], on_theirs)
            total = total + self.weights[j] * (own_context + other_context)
        return self.alpha * self.weights[self.context] * total


class CentralKLPenalty:
    """
    The centralized DnC / Distral penalty of local policy pi_i: KL to the central policy on its own states::

        alpha * rho_i * E_{s ~ D_i} KL(pi_i || pi_c)

    This is the exact term of the paper's objective E_pi[KL(pi || pi_c)] that depends on pi_i.

    :param context: index i of the penalized local policy
    :param central: the central policy pi_c (a fixed target)
    :param observations: the states D_i of context i's latest batch
    :param weight: the context weight rho_i
    :param alpha: penalty coefficient
    """

    def __init__(
        self, context: int, central: ActorCriticPolicy, observations: PyTorchObs, weight: float, alpha: float
    ) -> None:
        self.context = context
        self.observations = observations
        self.scale = alpha * float(weight)
        with th.no_grad():
            self.target = action_distribution(central, observations)

    def __call__(self, policy: ActorCriticPolicy) -> th.Tensor:
        return self.scale * mean_kl(action_distribution(policy, self.observations), self.target)


def pairwise_kl_matrix(policies: Sequence[ActorCriticPolicy], observations: Sequence[PyTorchObs]) -> np.ndarray:
    """
    M[i, j] = E_{s ~ D_i} KL(pi_i || pi_j), the divergences the DnC penalty keeps small.

    :param policies: the local policies
    :param observations: per context, the states of its latest batch
    :return: (n, n) array with a zero diagonal
    """
    n = len(policies)
    matrix = np.zeros((n, n))
    with th.no_grad():
        for i in range(n):
            own = action_distribution(policies[i], observations[i])
            for j in range(n):
                if j != i:
                    matrix[i, j] = mean_kl(own, action_distribution(policies[j], observations[i])).item()
    return matrix
