"""KL penalties handed to the local learners as penalty callbacks.

A penalty callback is called with the learner's current policy and returns a differentiable scalar that the
learner subtracts from its surrogate objective. The other policies are fixed targets for the duration of
one update, so their distributions are computed once, when the callback is built.

Both penalties can also be evaluated on a random part of their states (``subsample``): a minibatch learner
(PPO) takes a fresh, unbiased estimate of the penalty at every minibatch step instead of the whole batch.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch as th
from stable_baselines3.common.distributions import Distribution, sum_independent_dims
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import PyTorchObs
from torch.distributions import Categorical, Normal
from torch.distributions import Distribution as TorchDistribution

from sb3_dnc.dnc.observations import concat_observations, index_observations, n_observations, observations_device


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

    torch's ``kl_divergence`` of a diagonal Gaussian is per action dimension; the KL of the distribution is
    their sum.
    """
    kl = th.distributions.kl_divergence(_torch_distribution(p), _torch_distribution(q))
    return sum_independent_dims(kl) if kl.dim() > 1 else kl


def _torch_distribution(distribution: Distribution | TorchDistribution) -> TorchDistribution:
    return distribution.distribution if isinstance(distribution, Distribution) else distribution


def mean_kl(p: Distribution, q: Distribution) -> th.Tensor:
    """E_s KL(p(.|s) || q(.|s)) over a batch."""
    return kl_per_state(p, q).mean()


@dataclass(frozen=True)
class Iteration:
    """
    What the penalties of one DnC iteration are built from.

    :param local_policies: the local policies, as they are when a penalty is built
    :param central: the central policy
    :param observations: per context, the states of this iteration's batch
    :param weights: the context weights rho
    """

    local_policies: Sequence[ActorCriticPolicy]
    central: ActorCriticPolicy
    observations: Sequence[PyTorchObs]
    weights: np.ndarray


def distribution_rows(distribution: TorchDistribution, rows: slice | th.Tensor) -> TorchDistribution:
    """The rows of a batch of Normal or Categorical distributions (torch), as a distribution of their own."""
    if isinstance(distribution, Normal):
        return Normal(distribution.loc[rows], distribution.scale[rows], validate_args=False)
    return Categorical(logits=distribution.logits[rows], validate_args=False)


def concat_distributions(parts: Sequence[Distribution | TorchDistribution]) -> TorchDistribution:
    """Batches of Normal or Categorical distributions (SB3 or torch) joined into one batch (torch)."""
    parts = [_torch_distribution(part) for part in parts]
    if isinstance(parts[0], Normal):
        return Normal(th.cat([p.loc for p in parts]), th.cat([p.scale for p in parts]), validate_args=False)
    return Categorical(logits=th.cat([p.logits for p in parts]), validate_args=False)


def means_by_part(values: th.Tensor, sizes: Sequence[int]) -> th.Tensor:
    """The mean of each consecutive part of ``values`` (parts of the given sizes)."""
    return th.stack([part.mean() for part in values.split(list(sizes))])


def sample_rows(sizes: Sequence[int], fraction: float, device: th.device | str = "cpu") -> list[th.Tensor]:
    """
    A uniform random subset of the rows of each consecutive part of a batch, without replacement.

    :param sizes: the sizes of the parts
    :param fraction: the share of each part's rows to keep, in (0, 1]; at least one row per part
    :param device: where the indices are made (that of the batch they index)
    :return: per part, the kept rows as indices into the whole batch (sorted)
    """
    if not 0 < fraction <= 1:
        raise ValueError(f"The subsampled fraction of a penalty's states must be in (0, 1], got {fraction!r}")
    offsets = np.cumsum([0, *sizes[:-1]]).tolist()
    return [offset + th.randperm(size, device=device)[: max(1, round(fraction * size))].sort().values
            for offset, size in zip(offsets, sizes)]


class PairwiseKLPenalty:
    """
    The DnC penalty of local policy pi_i (paper, Eq. 5, the terms of Eq. 4 that depend on pi_i)::

        alpha * rho_i * sum_{j != i} rho_j * ( E_{s ~ D_i} KL(pi_i || pi_j) + E_{s ~ D_j} KL(pi_j || pi_i) )

    The first term constrains pi_i on its own context, the second makes pi_i mimic pi_j on context j.
    Each call evaluates pi_i in one forward over its own and the other contexts' states.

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
        others = [j for j in range(len(policies)) if j != context]
        self.n_own = n_observations(observations[context])
        self.their_sizes = [n_observations(observations[j]) for j in others]
        # D_i then every D_j: pi_i is evaluated on all of them at once
        self.observations = concat_observations([observations[context], *(observations[j] for j in others)])
        self.their_weights = th.as_tensor([float(weights[j]) for j in others],
                                          device=observations_device(self.observations))
        self.scale = alpha * float(weights[context])
        with th.no_grad():
            # pi_j on D_i (own context) and pi_j on D_j (theirs), fixed during the update of pi_i
            self.targets_on_own = [action_distribution(policies[j], observations[context]).distribution
                                   for j in others]
            self.targets_on_theirs = concat_distributions(
                [action_distribution(policies[j], observations[j]) for j in others]
            )

    @classmethod
    def for_context(cls, context: int, iteration: Iteration, alpha: float) -> PairwiseKLPenalty | None:
        """The penalty of local policy ``context`` in an iteration; None for a single context (no others)."""
        if len(iteration.local_policies) < 2:
            return None
        return cls(context, iteration.local_policies, iteration.observations, iteration.weights, alpha)

    def __call__(self, policy: ActorCriticPolicy) -> th.Tensor:
        distribution = policy.get_distribution(self.observations).distribution
        own = distribution_rows(distribution, slice(0, self.n_own))
        on_theirs = distribution_rows(distribution, slice(self.n_own, None))
        own_context = th.stack([kl_per_state(own, target).mean() for target in self.targets_on_own])
        other_context = means_by_part(kl_per_state(self.targets_on_theirs, on_theirs), self.their_sizes)
        return self.scale * (self.their_weights * (own_context + other_context)).sum()

    def subsample(self, fraction: float) -> PairwiseKLPenalty:
        """
        The same penalty on a uniform random ``fraction`` of D_i and of every D_j: an unbiased estimate of it.

        :param fraction: the share of each context's states to keep, in (0, 1]
        :return: a penalty of its own (this one is unchanged)
        """
        own, *theirs = sample_rows([self.n_own, *self.their_sizes], fraction, observations_device(self.observations))
        their_rows = th.cat(theirs) - self.n_own  # rows of targets_on_theirs, which has no D_i part
        sampled = copy.copy(self)
        sampled.observations = index_observations(self.observations, th.cat([own, *theirs]))
        sampled.n_own, sampled.their_sizes = len(own), [len(rows) for rows in theirs]
        sampled.targets_on_own = [distribution_rows(target, own) for target in self.targets_on_own]
        sampled.targets_on_theirs = distribution_rows(self.targets_on_theirs, their_rows)
        return sampled


class KLOnOthersPenalty:
    """
    The authors' form of the pairwise penalty of local policy pi_i (their ``kl_on_others``, dnc/algos/npo.py)::

        alpha / (K - 1) * sum_{j != i} 1/2 * ( E_{s ~ D_j} KL(pi_j || pi_i) + E_{s ~ D_j} KL(pi_i || pi_j) )

    Only the other contexts' states enter, each pair's KL symmetrised and averaged. With K contexts of equal
    weight rho = 1/K, Eq. 5 (:class:`PairwiseKLPenalty`) at a coefficient alpha' equals this one at
    ``alpha = 2 (K - 1) alpha' / K^2`` where the KLs are the same on every context's states (K = 4: 0.375 alpha').

    :param context: index i of the penalized local policy
    :param policies: all local policies (pi_j for j != i are fixed targets)
    :param observations: per context j, the states D_j of its latest batch
    :param alpha: penalty coefficient
    """

    def __init__(
        self, context: int, policies: Sequence[ActorCriticPolicy], observations: Sequence[PyTorchObs], alpha: float
    ) -> None:
        others = [j for j in range(len(policies)) if j != context]
        self.their_sizes = [n_observations(observations[j]) for j in others]
        self.observations = concat_observations([observations[j] for j in others])
        self.scale = alpha / len(others)
        with th.no_grad():
            self.targets = concat_distributions([action_distribution(policies[j], observations[j]) for j in others])

    @classmethod
    def for_context(cls, context: int, iteration: Iteration, alpha: float) -> KLOnOthersPenalty | None:
        """The penalty of local policy ``context`` in an iteration; None for a single context (no others)."""
        if len(iteration.local_policies) < 2:
            return None
        return cls(context, iteration.local_policies, iteration.observations, alpha)

    def __call__(self, policy: ActorCriticPolicy) -> th.Tensor:
        distribution = policy.get_distribution(self.observations).distribution
        symmetric = 0.5 * (kl_per_state(self.targets, distribution) + kl_per_state(distribution, self.targets))
        return self.scale * means_by_part(symmetric, self.their_sizes).sum()

    def subsample(self, fraction: float) -> KLOnOthersPenalty:
        """
        The same penalty on a uniform random ``fraction`` of every D_j: an unbiased estimate of it.

        :param fraction: the share of each context's states to keep, in (0, 1]
        :return: a penalty of its own (this one is unchanged)
        """
        rows = sample_rows(self.their_sizes, fraction, observations_device(self.observations))
        sampled = copy.copy(self)
        sampled.observations = index_observations(self.observations, th.cat(rows))
        sampled.their_sizes = [len(part) for part in rows]
        sampled.targets = distribution_rows(self.targets, th.cat(rows))
        return sampled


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
        self.observations = observations
        self.scale = alpha * float(weight)
        with th.no_grad():
            self.target = action_distribution(central, observations).distribution

    @classmethod
    def for_context(cls, context: int, iteration: Iteration, alpha: float) -> CentralKLPenalty:
        """The penalty of local policy ``context`` in an iteration (the other local policies are not involved)."""
        return cls(context, iteration.central, iteration.observations[context], iteration.weights[context], alpha)

    def __call__(self, policy: ActorCriticPolicy) -> th.Tensor:
        return self.scale * kl_per_state(policy.get_distribution(self.observations), self.target).mean()

    def subsample(self, fraction: float) -> CentralKLPenalty:
        """
        The same penalty on a uniform random ``fraction`` of D_i: an unbiased estimate of it.

        :param fraction: the share of the states to keep, in (0, 1]
        :return: a penalty of its own (this one is unchanged)
        """
        (rows,) = sample_rows([n_observations(self.observations)], fraction, observations_device(self.observations))
        sampled = copy.copy(self)
        sampled.observations = index_observations(self.observations, rows)
        sampled.target = distribution_rows(self.target, rows)
        return sampled


def pairwise_kl_matrix(policies: Sequence[ActorCriticPolicy], observations: Sequence[PyTorchObs]) -> np.ndarray:
    """
    M[i, j] = E_{s ~ D_i} KL(pi_i || pi_j), the divergences the DnC penalty keeps small.

    :param policies: the local policies
    :param observations: per context, the states of its latest batch
    :return: (n, n) array with a zero diagonal
    """
    n = len(policies)
    ends = np.cumsum([n_observations(obs) for obs in observations]).tolist()
    parts = [slice(start, end) for start, end in zip([0, *ends[:-1]], ends)]
    states = concat_observations(list(observations))
    matrix = np.zeros((n, n))
    with th.no_grad():
        # every policy on every context's states, one forward each
        distributions = [policy.get_distribution(states).distribution for policy in policies]
        for i, part in enumerate(parts):
            own = distribution_rows(distributions[i], part)
            for j in range(n):
                if j != i:
                    matrix[i, j] = kl_per_state(own, distribution_rows(distributions[j], part)).mean().item()
    return matrix
