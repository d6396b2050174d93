"""A local learner built on SB3's PPO: the penalty callback joins PPO's loss at every minibatch step."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterable
from typing import Any

import torch as th
from stable_baselines3 import PPO
from stable_baselines3.common.type_aliases import RolloutBufferSamples

from sb3_dnc.dnc.local_learner import LocalLearner, PenaltyCallback, SubsampledPenalty
from sb3_dnc.dnc.policies import gaussian_log_std


class PenalizedSteps:
    """
    The policy's optimizer for the duration of one PPO update, as PPO's ``train`` uses it.

    PPO calls ``zero_grad()``, then backpropagates its loss and clips the gradient norm, then ``step()``.
    ``zero_grad`` here also backpropagates the penalty of the current parameters, so PPO's backward
    accumulates its loss on top: the step follows the gradient of ``loss + penalty``, clipped as a whole. A
    step whose gradient is not finite (loss or penalty) is skipped, so a NaN never reaches the weights.

    :param optimizer: the policy's optimizer
    :param penalty: the penalty at the current parameters, a fresh estimate per call (None: none)
    """

    def __init__(self, optimizer: th.optim.Optimizer, penalty: Callable[[], th.Tensor] | None) -> None:
        self.optimizer = optimizer
        self.penalty = penalty
        self.penalties: list[th.Tensor] = []
        self.skipped = 0

    @property
    def param_groups(self) -> list[dict[str, Any]]:
        """The optimizer's parameter groups (SB3 sets the learning rate of the schedule in them)."""
        return self.optimizer.param_groups

    def zero_grad(self, set_to_none: bool = True) -> None:
        self.optimizer.zero_grad(set_to_none=set_to_none)
        if self.penalty is not None:
            value = self.penalty()
            value.backward()
            self.penalties.append(value.detach())

    def step(self) -> None:
        if all_finite(param.grad for group in self.param_groups for param in group["params"]):
            self.optimizer.step()
            return
        self.optimizer.zero_grad()
        self.skipped += 1
        warnings.warn("Non-finite gradient in a PPO minibatch step (loss or penalty): step skipped, parameters "
                      "unchanged", RuntimeWarning, stacklevel=2)


def all_finite(gradients: Iterable[th.Tensor | None]) -> bool:
    """Whether every entry of the given gradients is finite (None: no gradient, nothing to check)."""
    checks = [grad.isfinite().all() for grad in gradients if grad is not None]
    return bool(th.stack(checks).all()) if checks else True


class PenalizedPPO(LocalLearner, PPO):
    """
    SB3's PPO whose loss is PPO's clipped-surrogate loss plus a penalty callback (paper, Eq. 5), as a DnC local
    learner. Without a penalty an update is exactly ``PPO.train``.

    The loss is SB3's own: during an update the policy's optimizer is wrapped by :class:`PenalizedSteps`, which
    adds the penalty's gradient at every minibatch step (before PPO's gradient clipping) and skips steps with
    a non-finite gradient. A penalty that can be subsampled (DnC's can) is evaluated at each minibatch step on
    a fresh random ``penalty_fraction`` of every context's states, an unbiased estimate of the whole penalty;
    any other callable on all of its states.

    :param policy: the policy model, as for ``PPO``
    :param env: the environment, as for ``PPO`` (None for a DnC context)
    :param penalty_fraction: the share of each context's states that the penalty is evaluated on at each
        minibatch step, in (0, 1]; None: the minibatch's share of the learner's own batch
        (``batch_size / (n_steps * n_envs)``), so that an epoch visits every context's states about once, as it
        visits the learner's own states for the surrogate
    :param kwargs: the other arguments of :class:`stable_baselines3.PPO`
    """

    uses_whole_batch = False  # PPO draws its minibatches from the buffer

    def __init__(self, policy: Any, env: Any = None, penalty_fraction: float | None = None, **kwargs: Any) -> None:
        if penalty_fraction is not None and not 0 < penalty_fraction <= 1:
            raise ValueError(f"penalty_fraction must be in (0, 1] or None (the minibatch's share of the batch), "
                             f"got {penalty_fraction!r}")
        self.penalty_fraction = penalty_fraction
        super().__init__(policy, env, **kwargs)

    @property
    def minibatch_fraction(self) -> float:
        """The share of each context's states the penalty is evaluated on at each minibatch step."""
        if self.penalty_fraction is not None:
            return self.penalty_fraction
        return min(1.0, self.batch_size / (self.n_steps * self.n_envs))

    def _update(self, rollout: RolloutBufferSamples | None, penalty: PenaltyCallback | None) -> None:
        """SB3's ``PPO.train`` on the buffer, with the penalty in every minibatch step's gradient."""
        optimizer = self.policy.optimizer
        steps = PenalizedSteps(optimizer, self._penalty_estimate(penalty))
        self.policy.optimizer = steps  # type: ignore[assignment]  # what PPO.train calls, for this update only
        try:
            PPO.train(self)
        finally:
            self.policy.optimizer = optimizer
        self._record(steps)

    def _penalty_estimate(self, penalty: PenaltyCallback | None) -> Callable[[], th.Tensor] | None:
        """The penalty of the current policy, re-estimated on fresh states at every call (None: none)."""
        if penalty is None:
            return None
        if isinstance(penalty, SubsampledPenalty) and self.minibatch_fraction < 1:
            return lambda: penalty.subsample(self.minibatch_fraction)(self.policy)
        return lambda: penalty(self.policy)

    def _record(self, steps: PenalizedSteps) -> None:
        penalty = th.stack(steps.penalties).mean().item() if steps.penalties else 0.0
        self.logger.record("train/penalty", penalty)  # the mean of the minibatch steps' estimates
        if hasattr(self.policy, "log_std"):  # PPO.train logged the parameter; the Gaussian uses the floored one
            self.logger.record("train/std", th.exp(gaussian_log_std(self.policy)).mean().item())
        if steps.skipped:
            self.logger.record("train/nonfinite_rejections", steps.skipped)

