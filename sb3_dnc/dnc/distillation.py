"""Distillation of the local policies into the central policy (paper, Eq. 6) and the reset of the locals."""

from __future__ import annotations

import inspect
import warnings
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import PyTorchObs
from torch.distributions import Distribution as TorchDistribution

from sb3_dnc.dnc.observations import concat_observations, index_observations
from sb3_dnc.dnc.penalty import action_distribution, concat_distributions, distribution_rows, kl_per_state
from sb3_dnc.dnc.policies import actor_parameters, named_actor_parameters
from sb3_dnc.dnc.variants import Variant

DISTILLATION_LOSSES = ("kl", "nll", "mean")


def reset_actor(local: ActorCriticPolicy, central: ActorCriticPolicy, log_std: bool = True) -> None:
    """
    Set a local actor to the central one; the local critic is kept.

    :param local: the local policy
    :param central: the central policy
    :param log_std: copy the log-std too (else the local keeps its own, as in the authors' code)
    """
    with th.no_grad():
        for (name, target), source in zip(named_actor_parameters(local), actor_parameters(central), strict=True):
            if log_std or name != "log_std":
                target.copy_(source)


def forget_actor_moments(local: ActorCriticPolicy) -> None:
    """Clear the state a local policy's optimizer keeps for its actor's parameters (its critic's stays)."""
    for param in actor_parameters(local):
        local.optimizer.state.pop(param, None)


#: ``first_distillation``: the iteration (counted from 1) of the first full distillation and reset: R (Algorithm 1,
#: None), or the first iteration (the authors' ``itr % R == 0`` from itr = 0: the locals start from a distilled
#: central policy)
FIRST_DISTILLATION: dict[str, int | None] = {"paper": None, "authors": 1}
#: ``between_distillations``: (distillation epochs on the current iteration's states after every iteration without a
#: full distillation, whether a reset copies the central log-std): nothing between and a whole copy (Algorithm 1),
#: or one epoch every iteration and a reset that keeps each local log-std (the authors' ``dnc/algos/npo.py``)
BETWEEN_DISTILLATIONS: dict[str, tuple[int, bool]] = {"paper": (0, True), "authors": (1, False)}
#: the keys of ``DnC(distillation_kwargs=...)`` the schedule takes; the others are the :class:`Distiller`'s
SCHEDULE_KEYS = ("first_distillation", "between_distillations", "reset_optimizer")
#: Appendix A's distillation period, the largest ``distillation_period="auto"`` chooses
PAPER_PERIOD = 100
#: fewer full distillations than this in a run with a given period and ``learn()`` warns
MIN_DISTILLATIONS = 3
#: ``distillation_period="auto"`` distils about this many times in a run (never fewer than 3 where it has 3 iterations)
AUTO_DISTILLATIONS = 10


def auto_period(iterations: int) -> int:
    """
    The distillation period ``distillation_period="auto"`` gives a run: about a tenth of its iterations, at least 1
    and at most the paper's 100, so that a run of 3 iterations or more distils and resets at least 3 times.

    :param iterations: the iterations of the run
    :return: R
    """
    return min(PAPER_PERIOD, max(1, iterations // AUTO_DISTILLATIONS))


@dataclass(frozen=True)
class CentralSchedule:
    """
    When the central policy is distilled from the local policies and the locals are reset to it.

    :param variant: the DnC variant (whether and how often it distils, whether it resets)
    :param period: R, the iterations between full distillations of a periodically distilling variant
    :param first_distillation: when the first full distillation falls (a key of :data:`FIRST_DISTILLATION`)
    :param between_distillations: what happens between full distillations and what a reset copies (a key of
        :data:`BETWEEN_DISTILLATIONS`)
    :param reset_optimizer: a reset also clears the moments the locals' optimizers (Adam's, PPO's and A2C's) keep for
        their actors, so that a reset actor's first steps are a fresh optimizer's rather than scaled by the old
        actor's gradients (False, the default: the moments stay; TRPO's actor keeps none)
    """

    variant: Variant
    period: int
    first_distillation: str = "paper"
    between_distillations: str = "paper"
    reset_optimizer: bool = False

    def __post_init__(self) -> None:
        for name, table in (("first_distillation", FIRST_DISTILLATION), ("between_distillations", BETWEEN_DISTILLATIONS)):
            if getattr(self, name) not in table:
                raise ValueError(f"Unknown {name} {getattr(self, name)!r}; expected one of {sorted(table)}")
        if not isinstance(self.period, int | np.integer) or self.period < 1:
            raise ValueError(f"distillation_period must be an integer >= 1 iteration or 'auto', got {self.period!r}")
        if not isinstance(self.reset_optimizer, bool):
            raise ValueError(f"reset_optimizer must be True or False, got {self.reset_optimizer!r}")

    def full_at(self, iteration: int) -> bool:
        """Whether the full distillation (and the reset, if the variant resets) is due after an iteration (from 1)."""
        return self.variant.distils_at(iteration, self.period, FIRST_DISTILLATION[self.first_distillation])

    def count(self, iterations: int) -> int:
        """The full distillations of a run of ``iterations`` iterations."""
        return sum(self.full_at(i) for i in range(1, iterations + 1))

    @property
    def interim_epochs(self) -> int:
        """Distillation epochs on the iteration's states after an iteration without a full distillation."""
        return BETWEEN_DISTILLATIONS[self.between_distillations][0]

    @property
    def resets(self) -> bool:
        """Whether a full distillation resets the local actors to the central one."""
        return self.variant.reset_locals

    @property
    def reset_log_std(self) -> bool:
        """Whether a reset copies the central log-std into the local policies."""
        return BETWEEN_DISTILLATIONS[self.between_distillations][1]

    def warn_if_rare(self, total_timesteps: int, samples_per_iteration: int) -> None:
        """
        Warn when a run gives fewer than :data:`MIN_DISTILLATIONS` full distillations (and resets), naming a period that
        would give that many: the paper's R (100) assumes its budgets, a user's million samples may never reach one.

        :param total_timesteps: the run's budget
        :param samples_per_iteration: the samples of one iteration
        """
        iterations = -(-total_timesteps // samples_per_iteration)
        distillations = self.count(iterations)
        if distillations < MIN_DISTILLATIONS:
            remedy = (f"Set distillation_period={iterations // MIN_DISTILLATIONS} (or less, or 'auto') for at least "
                      f"{MIN_DISTILLATIONS}, or train longer" if iterations >= MIN_DISTILLATIONS
                      else f"Train for at least {MIN_DISTILLATIONS} iterations")
            warnings.warn(f"learn({total_timesteps}) runs {iterations} iterations of {samples_per_iteration} samples: "
                          f"with distillation_period={self.period} the local policies are distilled into the central "
                          f"policy and reset {distillations} time(s). {remedy}", UserWarning, stacklevel=3)

    def after_iteration(self, iteration: int, distiller: Distiller, locals_: Sequence[ActorCriticPolicy],
                        weights: np.ndarray, logger: Logger, rl_step: Callable[[], None] | None = None) -> bool:
        """
        Train the central policy after an iteration of the local updates, in the authors' order: the distillation
        due (full, or the interim epochs on this iteration's states), the central policy's own RL step if any, then
        the reset of the locals after a full distillation (they restart from the central policy its RL step improved).

        :param iteration: the iterations done, this one included (1, 2, ...)
        :param distiller: the distiller, this iteration's states already added
        :param locals_: the local policies
        :param weights: the contexts' weights rho
        :param logger: where the distillation statistics go
        :param rl_step: the central policy's RL step (None: none)
        :return: whether a full distillation took place
        """
        full = self.full_at(iteration)
        if full:
            record_distillation(logger, distiller.distill(locals_, weights))
        elif self.interim_epochs > 0:
            record_distillation(logger, distiller.distill(locals_, weights, n_epochs=self.interim_epochs, n_recent=1))
        if rl_step is not None:
            rl_step()
        if full:
            self.reset(locals_, distiller.central)
        return full

    def reset(self, locals_: Sequence[ActorCriticPolicy], central: ActorCriticPolicy) -> None:
        """Set the local actors to the central one, if the variant resets them (Algorithm 1: pi_i = pi_c)."""
        if self.resets:
            for local in locals_:
                reset_actor(local, central, log_std=self.reset_log_std)
                if self.reset_optimizer:
                    forget_actor_moments(local)


def _state_independent_std(policy: ActorCriticPolicy) -> bool:
    """Whether a Gaussian policy's std is one ``log_std`` parameter for all states (not gSDE's)."""
    return not getattr(policy, "use_sde", False) and isinstance(getattr(policy, "log_std", None), th.nn.Parameter)


class Distiller:
    """
    Fits the central policy to the local ones by supervised learning with Adam::

        L_center(pi_c) = sum_i rho_i E_{s ~ D_i} KL(pi_i(.|s) || pi_c(.|s))     (loss="kl": analytic, mean and std)
        L_center(pi_c) = sum_i rho_i E_{(s, a) ~ D_i} [-log pi_c(a|s)]          (loss="nll": paper, Eq. 6)
        L_center(pi_c) = sum_i rho_i E_{s ~ D_i} |mu_i(s) - mu_c(s)|^2           (loss="mean": the authors' code)

    With ``"mean"`` only the means are fitted (a categorical policy, which has no spread apart from its
    probabilities, is fitted by the KL) and the central std is then set to the locals' pooled one,
    std_c^2 = sum_i rho_i E_{D_i} std_i^2: the KL fit's std if the means matched. The KL fit (and the likelihood's)
    also widens std_c by the means' misfit, which costs a central policy acting with sampled actions.

    D_i holds the states (and sampled actions) of the ``history`` most recent batches of context i, recorded
    with :meth:`add`. The targets pi_i are the local policies at distillation time.

    :param central: the central policy pi_c
    :param learning_rate: Adam learning rate
    :param batch_size: minibatch size
    :param n_epochs: passes over the recorded states per distillation
    :param history: how many recent iterations of states are kept per context
    :param loss: "kl", "nll" or "mean" (Gaussian policies need a state-independent ``log_std`` for it)
    :param pool_std: with ``"mean"``, set the central std to the locals' pooled one (False: leave it to whatever
        else trains it, as the central policy's own RL step in the authors' code)
    """

    def __init__(
        self,
        central: ActorCriticPolicy,
        learning_rate: float = 1e-3,
        batch_size: int = 1000,
        n_epochs: int = 30,
        history: int = 1,
        loss: str = "mean",
        pool_std: bool = True,
    ) -> None:
        if loss not in DISTILLATION_LOSSES:
            raise ValueError(f"Unknown distillation loss {loss!r}; expected one of {DISTILLATION_LOSSES}")
        for name, value in (("learning_rate", learning_rate), ("batch_size", batch_size), ("n_epochs", n_epochs)):
            if value <= 0:
                raise ValueError(f"distillation {name} must be > 0, got {value}")
        if history < 1:
            raise ValueError(f"distillation history must be >= 1 iteration, got {history}")
        if loss == "mean" and self._gaussian(central) and not _state_independent_std(central):
            raise ValueError("distillation loss 'mean' sets the central policy's state-independent log_std, which this "
                             f"policy ({type(central).__name__}, gSDE or no log_std) does not have; use 'kl' or 'nll'")
        self.central = central
        self.batch_size = batch_size
        self.n_epochs = n_epochs
        self.history = history
        self.loss = loss
        self.pool_std = pool_std
        self.optimizer = th.optim.Adam(actor_parameters(central), lr=learning_rate, foreach=True)  # one call per step
        self.samples: dict[int, deque[tuple[PyTorchObs, th.Tensor]]] = {}

    def add(self, context: int, observations: PyTorchObs, actions: th.Tensor) -> None:
        """Record the latest batch of a context; batches older than ``history`` iterations are dropped."""
        self.samples.setdefault(context, deque(maxlen=self.history)).append((observations, actions))

    def distill(
        self,
        locals_: Sequence[ActorCriticPolicy],
        weights: np.ndarray,
        n_epochs: int | None = None,
        n_recent: int | None = None,
    ) -> dict[str, float]:
        """
        Minimise L_center over the recorded states; a non-finite minibatch loss is skipped, not applied.

        :param locals_: the local policies pi_i (targets)
        :param weights: context weights rho
        :param n_epochs: passes over the states (default: the distiller's ``n_epochs``)
        :param n_recent: use the states of the ``n_recent`` most recent iterations only (default: all recorded)
        :return: ``loss_before``, ``loss_after`` and, per context i, ``kl_to_central_i`` = E_{D_i} KL(pi_i || pi_c)
        """
        observations, actions, context, sample_weight = self._dataset(len(locals_), weights, n_recent)
        with th.no_grad():  # the targets pi_i(.|s) are fixed during the distillation
            targets = concat_distributions(
                [action_distribution(local, index_observations(observations, context == i)) for i, local in enumerate(locals_)]
            )
        data = (observations, actions, targets, sample_weight)
        everything = slice(None)
        stats = {"loss_before": self._mean_loss(data, everything)}
        self.central.set_training_mode(True)
        for _ in range(self.n_epochs if n_epochs is None else n_epochs):
            for rows in th.randperm(len(actions), device=actions.device).split(self.batch_size):
                self._step(data, rows)
        self.central.set_training_mode(False)
        if self._fits_means and self.pool_std:
            self._pool_std(targets, sample_weight)
        with th.no_grad():  # one forward of the central policy for both statistics
            central = self.central.get_distribution(observations).distribution
            stats["loss_after"] = self._weighted_loss(data, everything, central).item()
            kl = kl_per_state(targets, central)
        for i in range(len(locals_)):
            stats[f"kl_to_central_{i}"] = kl[context == i].mean().item()
        return stats

    def _dataset(self, n_contexts: int, weights: np.ndarray, n_recent: int | None):
        """The recorded states, actions, context ids and per-sample weights rho_i / |D_i|, context by context."""
        missing = [i for i in range(n_contexts) if i not in self.samples]
        if missing:
            raise RuntimeError(f"No states recorded for context(s) {missing}; collect a rollout before distilling")
        per_context = [list(self.samples[i])[-(n_recent or self.history):] for i in range(n_contexts)]
        observations = concat_observations([obs for batches in per_context for obs, _ in batches])
        actions = th.cat([acts for batches in per_context for _, acts in batches])
        # the ids and weights live with the states, so that indexing and weighting stay on the model's device
        device = actions.device
        sizes = th.tensor([sum(len(acts) for _, acts in batches) for batches in per_context], device=device)
        context = th.repeat_interleave(th.arange(n_contexts, device=device), sizes, output_size=len(actions))
        sample_weight = (th.as_tensor(weights, dtype=th.float32, device=device) / sizes)[context]
        if isinstance(self.central.action_space, spaces.Discrete):
            actions = actions.long().flatten()
        return observations, actions, context, sample_weight

    def _weighted_loss(self, data, rows: th.Tensor | slice, central: TorchDistribution | None = None) -> th.Tensor:
        """The rho-weighted distillation loss of some rows, from pi_c on them (default: one forward here)."""
        observations, actions, targets, sample_weight = data
        if central is None:
            central = self.central.get_distribution(index_observations(observations, rows)).distribution
        if self._fits_means:
            losses = (central.mean - targets.mean[rows]).pow(2).sum(-1)
        elif self.loss == "nll":
            log_prob = central.log_prob(actions[rows])
            losses = -(log_prob.sum(-1) if log_prob.dim() > 1 else log_prob)
        else:  # "kl", and "mean" on a categorical policy
            losses = kl_per_state(distribution_rows(targets, rows), central)
        weight = sample_weight[rows]
        return (losses * weight).sum() / weight.sum()

    @staticmethod
    def _gaussian(policy: ActorCriticPolicy) -> bool:
        return isinstance(policy.action_space, spaces.Box)

    @property
    def _fits_means(self) -> bool:
        """Whether the loss fits means only ("mean" on a Gaussian policy; a categorical one has no spread apart)."""
        return self.loss == "mean" and self._gaussian(self.central)

    def _pool_std(self, targets: TorchDistribution, sample_weight: th.Tensor) -> None:
        """Set the central log-std to the locals' pooled variance, sum_i rho_i E_{D_i} std_i^2, per action dimension."""
        variance = (targets.variance * sample_weight[:, None]).sum(0) / sample_weight.sum()
        with th.no_grad():
            self.central.log_std.copy_(0.5 * th.log(variance))

    def _mean_loss(self, data, rows: th.Tensor | slice) -> float:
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



def split_distillation_kwargs(kwargs: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """
    ``DnC(distillation_kwargs=...)`` as the schedule's and the distiller's arguments, checked by name.

    :param kwargs: the keys of :data:`SCHEDULE_KEYS` and the :class:`Distiller`'s (``learning_rate``, ``batch_size``,
        ``n_epochs``, ``history``, ``loss``)
    :return: (the :class:`CentralSchedule`'s, the :class:`Distiller`'s)
    """
    accepted = set(inspect.signature(Distiller).parameters) - {"central", "pool_std"} | set(SCHEDULE_KEYS)
    unknown = sorted(set(kwargs) - accepted)
    if unknown:
        raise ValueError(f"{', '.join(unknown)} in distillation_kwargs: expected some of {', '.join(sorted(accepted))}")
    schedule = {key: value for key, value in kwargs.items() if key in SCHEDULE_KEYS}
    return schedule, {key: value for key, value in kwargs.items() if key not in SCHEDULE_KEYS}


def record_distillation(logger: Logger, stats: dict[str, float]) -> None:
    """Log a distillation's losses and each context's KL to the central policy."""
    kl_to_central = [stats[key] for key in stats if key.startswith("kl_to_central_")]
    logger.record("distillation/loss_before", stats["loss_before"])
    logger.record("distillation/loss_after", stats["loss_after"])
    logger.record("distillation/kl_to_central_mean", float(np.mean(kl_to_central)))
    for i, kl in enumerate(kl_to_central):
        logger.record(f"context_{i}/kl_to_central", kl)
