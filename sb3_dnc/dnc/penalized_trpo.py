"""The local learner: sb3-contrib's TRPO with a penalty callback in its objective."""

from __future__ import annotations

import copy
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial

import torch as th
from gymnasium import spaces
from sb3_contrib import TRPO
from sb3_contrib.common.utils import conjugate_gradient_solver
from stable_baselines3.common.distributions import Distribution, kl_divergence
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.type_aliases import PyTorchObs, RolloutBufferSamples
from stable_baselines3.common.utils import explained_variance
from torch.nn import functional as F
from torch.nn.utils import parameters_to_vector, vector_to_parameters

PenaltyCallback = Callable[[ActorCriticPolicy], th.Tensor]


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
    kl: th.Tensor  # trust-region KL(pi || pi_old) on the learner's own states

    def is_finite(self) -> bool:
        return bool(th.isfinite(self.value) and th.isfinite(self.kl))


class PenalizedTRPO(TRPO):
    """
    TRPO whose objective is the surrogate minus a penalty callback (paper, Eq. 5).

    :meth:`objective` is the one place the objective is formed; the conjugate-gradient direction and the
    line search both use it, and the line search accepts a step only if the *penalized* objective improves and
    the trust-region KL stays below ``target_kl``. A non-finite objective, penalty or step is rejected with a
    warning and the parameters stay as they were. All constructor arguments are those of
    :class:`sb3_contrib.TRPO`, plus:

    :param penalty_fn: callable ``policy -> penalty`` (differentiable) or None for plain TRPO; DnC sets it
        before every update
    """

    def __init__(self, *args, penalty_fn: PenaltyCallback | None = None, **kwargs) -> None:
        self.penalty_fn = penalty_fn
        super().__init__(*args, **kwargs)

    def objective(self, batch: ActorBatch) -> Objective:
        """
        The penalized surrogate ``E_{D_i}[A * pi/pi_old] - penalty(pi)``, with the trust-region KL.

        :param batch: the update's rollout data
        :return: objective value and parts
        """
        distribution = copy.copy(self.policy.get_distribution(batch.observations))
        ratio = th.exp(distribution.log_prob(batch.actions) - batch.old_log_prob)
        surrogate = (batch.advantages * ratio).mean()
        # sb3-contrib's trust-region measure (KL averaged over states and action dimensions), so target_kl
        # means the same for the local learners as for the TRPO baseline
        kl = kl_divergence(distribution, batch.old_distribution).mean()
        penalty = self.penalty_fn(self.policy) if self.penalty_fn is not None else th.zeros_like(surrogate)
        return Objective(surrogate - penalty, surrogate, penalty, kl)

    def train(self) -> None:
        """One TRPO update of the actor with the penalized objective, then the critic updates."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        rollout = next(self.rollout_buffer.get(batch_size=None))
        objective, accepted = self._update_actor(self._actor_batch(rollout))
        value_loss = self._update_critic()
        self._n_updates += 1
        self._record(objective, accepted, value_loss)

    def _actor_batch(self, rollout: RolloutBufferSamples) -> ActorBatch:
        step = self.sub_sampling_factor
        observations = rollout.observations
        if isinstance(observations, dict):
            observations = {key: value[::step] for key, value in observations.items()}
        else:
            observations = observations[::step]
        actions = rollout.actions[::step]
        if isinstance(self.action_space, spaces.Discrete):
            actions = actions.long().flatten()
        advantages = rollout.advantages[::step]
        if self.normalize_advantage:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
        with th.no_grad():
            old_distribution = copy.copy(self.policy.get_distribution(observations))
        return ActorBatch(observations, actions, advantages, rollout.old_log_prob[::step], old_distribution)

    def _update_actor(self, batch: ActorBatch) -> tuple[Objective, bool]:
        """Natural-gradient direction of the penalized objective, then a backtracking line search on it."""
        start = self.objective(batch)
        if not start.is_finite():
            self._warn_nonfinite("objective or penalty")
            return start, False
        self.policy.optimizer.zero_grad()
        params, objective_grad, kl_grad, _ = self._compute_actor_grad(start.kl, start.value)
        fisher_product = partial(self.hessian_vector_product, params, kl_grad)
        direction = conjugate_gradient_solver(fisher_product, objective_grad, max_iter=self.cg_max_steps)
        curvature = th.dot(direction, fisher_product(direction, retain_graph=False))
        max_step = th.sqrt(2 * self.target_kl / curvature)
        if not (th.isfinite(max_step) and th.isfinite(direction).all()):
            self._warn_nonfinite("search direction")
            return start, False

        original = parameters_to_vector(params).detach().clone()
        with th.no_grad():
            coefficient = 1.0
            for _ in range(self.line_search_max_iter):
                vector_to_parameters(original + coefficient * max_step * direction, params)
                candidate = self.objective(batch)
                if candidate.is_finite() and candidate.kl < self.target_kl and candidate.value > start.value:
                    return candidate, True
                coefficient *= self.line_search_shrinking_factor
            vector_to_parameters(original, params)
        return start, False

    def _update_critic(self) -> float:
        """Regress the value function on the returns; non-finite losses are skipped, not applied."""
        actor_params = [param for name, param in self.policy.named_parameters() if "value" not in name]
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

    def _record(self, objective: Objective, accepted: bool, value_loss: float) -> None:
        values, returns = self.rollout_buffer.values.flatten(), self.rollout_buffer.returns.flatten()
        self.logger.record("train/policy_objective", objective.value.item())
        self.logger.record("train/surrogate", objective.surrogate.item())
        self.logger.record("train/penalty", objective.penalty.item())
        self.logger.record("train/kl_divergence_loss", objective.kl.item() if accepted else 0.0)
        self.logger.record("train/is_line_search_success", float(accepted))
        self.logger.record("train/value_loss", value_loss)
        self.logger.record("train/explained_variance", explained_variance(values, returns))
        if hasattr(self.policy, "log_std"):
            self.logger.record("train/std", th.exp(self.policy.log_std).mean().item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
