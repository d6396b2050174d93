"""Distillation of the local policies into the central policy (paper, Eq. 6) and the reset of the locals."""

from __future__ import annotations

import warnings
from collections import deque
from collections.abc import Sequence

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import PyTorchObs
from torch.distributions import Categorical, Normal
from torch.distributions import Distribution as TorchDistribution

from sb3_dnc.dnc.penalty import action_distribution, kl_per_state, mean_kl

DISTILLATION_LOSSES = ("kl", "nll")


def actor_parameters(policy: ActorCriticPolicy) -> list[th.nn.Parameter]:
    """The actor's parameters (mean network and log-std); by SB3 convention critic names contain "value"."""
    return [param for name, param in policy.named_parameters() if "value" not in name]


def reset_actor(local: ActorCriticPolicy, central: ActorCriticPolicy) -> None:
    """Set a local actor (mean network and log-std) to the central one; the local critic is kept."""
    with th.no_grad():
        for target, source in zip(actor_parameters(local), actor_parameters(central), strict=True):
            target.copy_(source)


def concat_observations(parts: Sequence[PyTorchObs]) -> PyTorchObs:
    """Concatenate batches of observations (tensors or dicts of tensors) along the batch axis."""
    if isinstance(parts[0], dict):
        return {key: th.cat([part[key] for part in parts]) for key in parts[0]}
    return th.cat(list(parts))


def index_observations(observations: PyTorchObs, rows: th.Tensor) -> PyTorchObs:
    """Rows of a batch of observations (tensors or dicts of tensors)."""
    if isinstance(observations, dict):
        return {key: value[rows] for key, value in observations.items()}
    return observations[rows]


class Distiller:
    """
    Fits the central policy to the local ones by supervised learning with Adam::

        L_center(pi_c) = sum_i rho_i E_{s ~ D_i} KL(pi_i(.|s) || pi_c(.|s))     (loss="kl": analytic, mean and std)
        L_center(pi_c) = sum_i rho_i E_{(s, a) ~ D_i} [-log pi_c(a|s)]          (loss="nll": paper, Eq. 6)

    D_i holds the states (and sampled actions) of the ``history`` most recent batches of context i, recorded
    with :meth:`add`. The targets pi_i are the local policies at distillation time.

    :param central: the central policy pi_c
    :param learning_rate: Adam learning rate
    :param batch_size: minibatch size
    :param n_epochs: passes over the recorded states per distillation
    :param history: how many recent iterations of states are kept per context
    :param loss: "kl" or "nll"
    """

    def __init__(
        self,
        central: ActorCriticPolicy,
        learning_rate: float = 1e-3,
        batch_size: int = 1000,
        n_epochs: int = 30,
        history: int = 5,
        loss: str = "kl",
    ) -> None:
        if loss not in DISTILLATION_LOSSES:
            raise ValueError(f"Unknown distillation loss {loss!r}; expected one of {DISTILLATION_LOSSES}")
        for name, value in (("learning_rate", learning_rate), ("batch_size", batch_size), ("n_epochs", n_epochs)):
            if value <= 0:
                raise ValueError(f"distillation {name} must be > 0, got {value}")
        if history < 1:
            raise ValueError(f"distillation history must be >= 1 iteration, got {history}")
        self.central = central
        self.batch_size = batch_size
        self.n_epochs = n_epochs
        self.history = history
        self.loss = loss
        self.optimizer = th.optim.Adam(actor_parameters(central), lr=learning_rate)
        self.samples: dict[int, deque[tuple[PyTorchObs, th.Tensor]]] = {}

    def add(self, context: int, observations: PyTorchObs, actions: th.Tensor) -> None:
        """Record the latest batch of a context; batches older than ``history`` iterations are dropped."""
        self.samples.setdefault(context, deque(maxlen=self.history)).append((observations, actions))

    def distill(self, locals_: Sequence[ActorCriticPolicy], weights: np.ndarray) -> dict[str, float]:
        """
        Minimise L_center over the recorded states; a non-finite minibatch loss is skipped, not applied.

        :param locals_: the local policies pi_i (targets)
        :param weights: context weights rho
        :return: ``loss_before``, ``loss_after`` and, per context i, ``kl_to_central_i`` = E_{D_i} KL(pi_i || pi_c)
        """
        observations, actions, context, sample_weight = self._dataset(len(locals_), weights)
        with th.no_grad():  # the targets pi_i(.|s) are fixed during the distillation
            targets = self._targets(locals_, observations, context)
        data = (observations, actions, targets, sample_weight)
        everything = th.arange(len(actions))
        stats = {"loss_before": self._mean_loss(data, everything)}
        self.central.set_training_mode(True)
        for _ in range(self.n_epochs):
            for rows in th.randperm(len(actions)).split(self.batch_size):
                self._step(data, rows)
        self.central.set_training_mode(False)
        stats["loss_after"] = self._mean_loss(data, everything)
        with th.no_grad():
            for i, local in enumerate(locals_):
                own = index_observations(observations, th.nonzero(context == i).flatten())
                kl = mean_kl(action_distribution(local, own), action_distribution(self.central, own))
                stats[f"kl_to_central_{i}"] = kl.item()
        return stats

    def _dataset(self, n_contexts: int, weights: np.ndarray):
        """All recorded states, actions, context ids and per-sample weights rho_i / |D_i|, context by context."""
        missing = [i for i in range(n_contexts) if i not in self.samples]
        if missing:
            raise RuntimeError(f"No states recorded for context(s) {missing}; collect a rollout before distilling")
        per_context = [list(self.samples[i]) for i in range(n_contexts)]
        observations = concat_observations([obs for batches in per_context for obs, _ in batches])
        actions = th.cat([acts for batches in per_context for _, acts in batches])
        sizes = th.tensor([sum(len(acts) for _, acts in batches) for batches in per_context])
        context = th.repeat_interleave(th.arange(n_contexts), sizes)
        sample_weight = (th.as_tensor(weights, dtype=th.float32) / sizes)[context]
        if isinstance(self.central.action_space, spaces.Discrete):
            actions = actions.long().flatten()
        return observations, actions, context, sample_weight

    @staticmethod
    def _targets(locals_, observations: PyTorchObs, context: th.Tensor) -> TorchDistribution:
        """pi_i(.|s) of every recorded state s of context i, as one distribution over all rows."""
        parts = [
            local.get_distribution(index_observations(observations, th.nonzero(context == i).flatten())).distribution
            for i, local in enumerate(locals_)
        ]
        if isinstance(parts[0], Normal):
            return Normal(th.cat([p.loc for p in parts]), th.cat([p.scale for p in parts]), validate_args=False)
        return Categorical(logits=th.cat([p.logits for p in parts]), validate_args=False)

    def _weighted_loss(self, data, rows: th.Tensor) -> th.Tensor:
        """The rho-weighted distillation loss of a minibatch (one forward of the central policy)."""
        observations, actions, targets, sample_weight = data
        central = self.central.get_distribution(index_observations(observations, rows)).distribution
        if self.loss == "kl":
            losses = kl_per_state(_rows(targets, rows), central)
        else:
            log_prob = central.log_prob(actions[rows])
            losses = -(log_prob.sum(-1) if log_prob.dim() > 1 else log_prob)
        weight = sample_weight[rows]
        return (losses * weight).sum() / weight.sum()

    def _mean_loss(self, data, rows: th.Tensor) -> float:
        with th.no_grad():
            return self._weighted_loss(data, rows).item()

    def _step(self, data, rows: th.Tensor) -> None:
        loss = self._weighted_loss(data, rows)
        if not th.isfinite(loss):
            warnings.warn("Non-finite distillation loss: minibatch skipped, weights unchanged", RuntimeWarning, stacklevel=2)
            return
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()


def _rows(distribution: TorchDistribution, rows: th.Tensor) -> TorchDistribution:
    """The rows of a batch of Normal or Categorical distributions."""
    if isinstance(distribution, Normal):
        return Normal(distribution.loc[rows], distribution.scale[rows], validate_args=False)
    return Categorical(logits=distribution.logits[rows], validate_args=False)
