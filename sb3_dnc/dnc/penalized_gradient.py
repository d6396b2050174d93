"""Local learners built on SB3's gradient algorithms (PPO, A2C): the penalty joins the loss at every step."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterable
from typing import Any, ClassVar

import torch as th
from stable_baselines3.common.on_policy_algorithm import OnPolicyAlgorithm
from stable_baselines3.common.type_aliases import RolloutBufferSamples

from sb3_dnc.dnc.local_learner import LocalLearner, PenaltyCallback, SubsampledPenalty
from sb3_dnc.dnc.policies import gaussian_log_std


class PenalizedSteps:
    """
    The policy's optimizer for the duration of one update, as SB3's gradient algorithms (PPO, A2C) use it.

    Their ``train`` calls ``zero_grad()``, then backpropagates its loss and clips the gradient norm, then
    ``step()``. ``zero_grad`` here also backpropagates the penalty of the current parameters, so the algorithm's
    backward accumulates its loss on top: the step follows the gradient of ``loss + penalty``, clipped as a whole. A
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
        warnings.warn("Non-finite gradient in a gradient step (loss or penalty): step skipped, parameters "
                      "unchanged", RuntimeWarning, stacklevel=2)


def all_finite(gradients: Iterable[th.Tensor | None]) -> bool:
    """Whether every entry of the given gradients is finite (None: no gradient, nothing to check)."""
    checks = [grad.isfinite().all() for grad in gradients if grad is not None]
    return bool(th.stack(checks).all()) if checks else True


class PenalizedGradientLearner(LocalLearner):
    """
    A local learner whose update is its SB3 algorithm's own ``train`` (the class attribute ``algorithm``), with
    the penalty's gradient added at every gradient step through :class:`PenalizedSteps`. Without a penalty an
    update is exactly the algorithm's.

    A penalty that can be subsampled (DnC's can) is evaluated at each step on a fresh random
    :attr:`minibatch_fraction` of every context's states, an unbiased estimate of the whole penalty; any other
    callable on all of its states.
    """

    #: the SB3 algorithm whose ``train`` makes the update (PPO, A2C)
    algorithm: ClassVar[type[OnPolicyAlgorithm]]
    uses_whole_batch = False  # the algorithm draws its (mini)batches from the buffer itself

    @property
    def minibatch_fraction(self) -> float:
        """The share of each context's states the penalty is evaluated on at each gradient step (1: all)."""
        return 1.0

    def _update(self, rollout: RolloutBufferSamples | None, penalty: PenaltyCallback | None) -> None:
        """The algorithm's own ``train`` on the buffer, with the penalty in every gradient step."""
        optimizer = self.policy.optimizer
        steps = PenalizedSteps(optimizer, self._penalty_estimate(penalty))
        self.policy.optimizer = steps  # type: ignore[assignment]  # what train calls, for this update only
        try:
            self.algorithm.train(self)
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
        if hasattr(self.policy, "log_std"):  # train logged the parameter; the Gaussian uses the floored one
            self.logger.record("train/std", th.exp(gaussian_log_std(self.policy)).mean().item())
        if steps.skipped:
            self.logger.record("train/nonfinite_rejections", steps.skipped)

