"""The local learner: sb3-contrib's TRPO with a penalty callback in its objective."""

from __future__ import annotations

import copy
import warnings
from dataclasses import dataclass
from functools import partial
from typing import Any

import torch as th
from gymnasium import spaces
from sb3_contrib import TRPO
from sb3_contrib.common.utils import conjugate_gradient_solver
from stable_baselines3.common.distributions import Distribution
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.type_aliases import PyTorchObs, RolloutBufferSamples
from stable_baselines3.common.utils import explained_variance
from torch import nn
from torch.nn import functional as F
from torch.nn.utils import parameters_to_vector, vector_to_parameters

from sb3_dnc.dnc.local_learner import LocalLearner, PenaltyCallback, register_local_learner
from sb3_dnc.dnc.observations import index_observations
from sb3_dnc.dnc.penalty import distribution_rows, mean_kl
from sb3_dnc.dnc.policies import actor_parameters, gaussian_log_std

# the directions of the trust-region KL: KL(new || old) as sb3-contrib's TRPO, KL(old || new) as rllab's
KL_DIRECTIONS = ("new_old", "old_new")


def per_dimension(target_kl: float, action_space: spaces.Space) -> float:
    """
    The paper's step size D_KL in sb3-contrib's convention (averaged over the action dimensions): the one place
    the two meet.

    :param target_kl: the paper's D_KL (summed over the action dimensions)
    :param action_space: the action space
    :return: ``D_KL / |A|`` (Box, MultiBinary), ``D_KL`` (Discrete, MultiDiscrete)
    """
    return target_kl / averaged_action_dims(action_space)


def averaged_action_dims(action_space: spaces.Space) -> int:
    """
    The number of action dimensions sb3-contrib's TRPO averages its KL over: those of a diagonal Gaussian
    (Box) or of independent Bernoullis (MultiBinary); a categorical's KL (Discrete, MultiDiscrete) is already
    that of the whole distribution.

    :param action_space: the action space
    :return: |A| for Box and MultiBinary, 1 otherwise
    """
    return get_action_dim(action_space) if isinstance(action_space, spaces.Box | spaces.MultiBinary) else 1


@dataclass
class ActorBatch:
    """What one policy update needs of a rollout: states, actions, normalized advantages, the old policy."""

    observations: PyTorchObs
    actions: th.Tensor
    advantages: th.Tensor
    old_log_prob: th.Tensor
    old_distribution: Distribution


@dataclass
class Objective:
    """The penalized objective (maximized) and its parts."""

    value: th.Tensor  # surrogate - penalty
    surrogate: th.Tensor
    penalty: th.Tensor
    kl: th.Tensor  # trust-region KL (in the learner's kl_direction) on its own states, summed over action dimensions

    def is_finite(self) -> bool:
        return bool(th.isfinite(self.value) and th.isfinite(self.kl))


class PenalizedTRPO(LocalLearner, TRPO):
    """
    TRPO whose objective is the surrogate minus a penalty callback (paper, Eq. 5), as a DnC local learner.

    :meth:`objective` is the one place the objective is formed; the conjugate-gradient direction and the
    line search both use it, and the line search accepts a step only if the *penalized* objective improves and
    the trust-region KL stays below ``target_kl``. A non-finite objective, penalty or step is rejected with a
    warning and the parameters stay as they were.

    ``target_kl`` is the paper's step size D_KL: the KL of the full action distribution (summed over the action
    dimensions), averaged over the states. sb3-contrib's ``TRPO`` averages over the action dimensions too, so
    without a penalty this learner takes exactly the step of ``TRPO(target_kl=target_kl / |A|)`` with the same
    ``cg_damping`` (the conjugate gradient runs in sb3-contrib's per-dimension scale, where the damping means
    what it means there).

    The critic's regression (:meth:`fit_critic`) is separate from the policy step; ``train`` runs it after the
    step unless ``fit_critic_in_train`` is False, which DnC sets to fit all contexts' critics together
    (:class:`~sb3_dnc.dnc.stacked.StackedCritics`).

    ``kl_direction`` chooses the trust region's KL: ``"new_old"`` constrains KL(pi || pi_old), as sb3-contrib's
    ``TRPO``; ``"old_new"`` constrains KL(pi_old || pi), as rllab's TRPO (the authors' code). Both have the same
    Fisher matrix at pi = pi_old, so the search direction is the same; they differ at third order in the step,
    in the KL the line search accepts.

    The other constructor arguments are those of :class:`sb3_contrib.TRPO`. Not carried over: gSDE (``use_sde``),
    rollout buffer classes other than SB3's ``RolloutBuffer`` and ``DictRolloutBuffer``, and action spaces
    other than ``Box`` and ``Discrete`` (``MultiDiscrete``, ``MultiBinary``); each raises a ``ValueError``
    (:class:`~sb3_dnc.dnc.local_learner.LocalLearner` checks them for every learner).

    :param args: the positional arguments of :class:`sb3_contrib.TRPO` (policy, env)
    :param kl_direction: "new_old" (KL(pi || pi_old), the default) or "old_new" (KL(pi_old || pi))
    :param fisher_sub_sampling_factor: the Fisher-vector products of the conjugate gradient on every k-th state of
        the batch (OpenAI Baselines' TRPO uses 5); 1, the default, is the paper's and sb3-contrib's: all of them.
        The gradient, the line search and its KL test keep every state
    :param kwargs: the keyword arguments of :class:`sb3_contrib.TRPO`
    """

    separate_critic = True

    @property
    def critic_epochs(self) -> int:
        """Critic epochs per update (``n_critic_updates``)."""
        return self.n_critic_updates

    @property
    def critic_batch_size(self) -> int:
        """Minibatch size of the critic's regression."""
        return self.batch_size

    @property
    def per_dim_target_kl(self) -> float:
        """``target_kl`` (the paper's D_KL) in sb3-contrib's per-dimension convention, which its CG step uses."""
        return per_dimension(self.target_kl, self.action_space)

    def __init__(self, *args: Any, kl_direction: str = "new_old", fisher_sub_sampling_factor: int = 1,
                 **kwargs: Any) -> None:
        if kl_direction not in KL_DIRECTIONS:
            raise ValueError(f"Unknown kl_direction {kl_direction!r}; expected \"new_old\" (KL(new || old), as "
                             "sb3-contrib's TRPO) or \"old_new\" (KL(old || new), as rllab's TRPO)")
        if isinstance(fisher_sub_sampling_factor, bool) or not isinstance(fisher_sub_sampling_factor, int) \
                or fisher_sub_sampling_factor < 1:
            raise ValueError(f"fisher_sub_sampling_factor must be an integer >= 1 (every k-th state for the "
                             f"Fisher-vector products), got {fisher_sub_sampling_factor!r}")
        self.kl_direction = kl_direction
        self.fisher_sub_sampling_factor = fisher_sub_sampling_factor
        super().__init__(*args, **kwargs)

    def objective(self, batch: ActorBatch, penalty: PenaltyCallback | None = None) -> Objective:
        """
        The penalized surrogate ``E_{D_i}[A * pi/pi_old] - penalty(pi)``, with the trust-region KL.

        :param batch: the update's rollout data
        :param penalty: the penalty callback (None: none)
        :return: objective value and parts
        """
        distribution = copy.copy(self.policy.get_distribution(batch.observations))
        ratio = th.exp(distribution.log_prob(batch.actions) - batch.old_log_prob)
        surrogate = (batch.advantages * ratio).mean()
        kl = self.trust_region_kl(distribution, batch.old_distribution)  # the CG's Fisher and the line search's test
        value = penalty(self.policy) if penalty is not None else th.zeros_like(surrogate)
        return Objective(surrogate - value, surrogate, value, kl)

    def _fisher_kl(self, batch: ActorBatch) -> th.Tensor:
        """The trust-region KL on every ``fisher_sub_sampling_factor``-th state: its Hessian is the products' Fisher."""
        rows = slice(None, None, self.fisher_sub_sampling_factor)
        distribution = copy.copy(self.policy.get_distribution(index_observations(batch.observations, rows)))
        return self.trust_region_kl(distribution, distribution_rows(batch.old_distribution.distribution, rows))

    def trust_region_kl(self, distribution: Distribution, old_distribution: Distribution) -> th.Tensor:
        """
        The trust region's KL in ``kl_direction``: the paper's D_KL, summed over action dimensions, averaged over
        states.

        :param distribution: the current policy's action distribution
        :param old_distribution: the policy's distribution before the update (on the same states)
        :return: KL(new || old) for "new_old", KL(old || new) for "old_new"
        """
        if self.kl_direction == "old_new":
            return mean_kl(old_distribution, distribution)
        return mean_kl(distribution, old_distribution)

    def _update(self, rollout: RolloutBufferSamples, penalty: PenaltyCallback | None) -> None:
        """One TRPO update of the actor with the penalized objective, then the critic updates."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        objective, accepted = self._update_actor(self._actor_batch(rollout), penalty)
        value_loss = self.fit_critic() if self.fit_critic_in_train else None
        self._n_updates += 1
        self._record(objective, accepted, value_loss)

    def _actor_batch(self, rollout: RolloutBufferSamples) -> ActorBatch:
        step = self.sub_sampling_factor
        observations = index_observations(rollout.observations, slice(None, None, step))
        actions = rollout.actions[::step]
        if isinstance(self.action_space, spaces.Discrete):
            actions = actions.long().flatten()
        advantages = rollout.advantages[::step]
        if self.normalize_advantage:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        with th.no_grad():
            old_distribution = copy.copy(self.policy.get_distribution(observations))
        return ActorBatch(observations, actions, advantages, rollout.old_log_prob[::step], old_distribution)

    def _update_actor(self, batch: ActorBatch, penalty: PenaltyCallback | None) -> tuple[Objective, bool]:
        """Natural-gradient direction of the penalized objective, then a backtracking line search on it."""
        start = self.objective(batch, penalty)
        if not start.is_finite():
            self._warn_nonfinite("objective or penalty")
            return start, False
        self.policy.optimizer.zero_grad()
        # sb3-contrib's scale: the KL averaged over action dimensions too, and the step size with it
        dims = averaged_action_dims(self.action_space)
        fisher_kl = start.kl if self.fisher_sub_sampling_factor == 1 else self._fisher_kl(batch)
        params, objective_grad, kl_grad, _ = self._compute_actor_grad(fisher_kl / dims, start.value)
        fisher_product = partial(self.hessian_vector_product, params, kl_grad)
        direction = conjugate_gradient_solver(fisher_product, objective_grad, max_iter=self.cg_max_steps)
        curvature = th.dot(direction, fisher_product(direction, retain_graph=False))
        max_step = th.sqrt(2 * self.per_dim_target_kl / curvature)
        if not (th.isfinite(max_step) and th.isfinite(direction).all()):
            self._warn_nonfinite("search direction")
            return start, False

        original = parameters_to_vector(params).detach().clone()
        with th.no_grad():
            coefficient = 1.0
            for _ in range(self.line_search_max_iter):
                vector_to_parameters(original + coefficient * max_step * direction, params)
                candidate = self.objective(batch, penalty)
                if candidate.is_finite() and candidate.kl < self.target_kl and candidate.value > start.value:
                    return candidate, True
                coefficient *= self.line_search_shrinking_factor
            vector_to_parameters(original, params)
        return start, False

    def _compute_actor_grad(
        self, kl_div: th.Tensor, policy_objective: th.Tensor
    ) -> tuple[list[nn.Parameter], th.Tensor, th.Tensor, list[tuple[int, ...]]]:
        """
        The gradients of the trust-region KL (with its graph, for the Fisher-vector products) and of the
        objective with respect to the actor's parameters, as sb3-contrib's method returns them.

        sb3-contrib differentiates one parameter at a time, which runs the backward pass once per parameter;
        through the penalty (the policy on every context's states) that cost dominates, so here each gradient
        is one backward pass over all actor parameters.
        """
        candidates = actor_parameters(self.policy)
        kl_grads = th.autograd.grad(kl_div, candidates, create_graph=True, retain_graph=True, allow_unused=True)
        params = [param for param, grad in zip(candidates, kl_grads) if grad is not None]
        kl_grads = [grad for grad in kl_grads if grad is not None]
        objective_grads = th.autograd.grad(policy_objective, params, retain_graph=True)
        return (
            params,
            th.cat([grad.reshape(-1) for grad in objective_grads]),
            th.cat([grad.reshape(-1) for grad in kl_grads]),
            [grad.shape for grad in kl_grads],
        )

    def fit_critic(self) -> float:
        """
        Regress the value function on the buffer's returns (``n_critic_updates`` epochs in minibatches of
        ``batch_size``); non-finite losses are skipped, not applied.

        :return: the mean minibatch loss (NaN if every step was skipped)
        """
        actor_params = actor_parameters(self.policy)
        losses = []
        for _ in range(self.n_critic_updates):
            for rollout in self.rollout_buffer.get(self.batch_size):
                value_loss = F.mse_loss(rollout.returns, self.policy.predict_values(rollout.observations).flatten())
                if not th.isfinite(value_loss):
                    self._warn_nonfinite("value loss")
                    continue
                self.policy.optimizer.zero_grad()
                value_loss.backward()
                for param in actor_params:  # only the critic moves here: the actor is bound by the trust region
                    param.grad = None
                self.policy.optimizer.step()
                losses.append(value_loss.detach())
        return th.stack(losses).mean().item() if losses else float("nan")

    def _warn_nonfinite(self, what: str) -> None:
        message = f"Non-finite {what} in the TRPO update: step rejected, parameters unchanged"
        warnings.warn(message, RuntimeWarning, stacklevel=2)
        self.logger.record("train/nonfinite_rejections", 1)

    def _record(self, objective: Objective, accepted: bool, value_loss: float | None) -> None:
        """Log the update; ``value_loss`` is None where the critic is fitted elsewhere (which logs it)."""
        values, returns = self.rollout_buffer.values.flatten(), self.rollout_buffer.returns.flatten()
        self.logger.record("train/policy_objective", objective.value.item())
        self.logger.record("train/surrogate", objective.surrogate.item())
        self.logger.record("train/penalty", objective.penalty.item())
        self.logger.record("train/kl_divergence_loss", objective.kl.item() if accepted else 0.0)
        self.logger.record("train/is_line_search_success", float(accepted))
        if value_loss is not None:
            self.logger.record("train/value_loss", value_loss)
        self.logger.record("train/explained_variance", explained_variance(values, returns))
        if hasattr(self.policy, "log_std"):  # the std the distribution uses (floored where the policy has a min_std)
            self.logger.record("train/std", th.exp(gaussian_log_std(self.policy)).mean().item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")


register_local_learner("trpo", PenalizedTRPO)
