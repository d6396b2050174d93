"""A local learner built on SB3's PPO: the penalty joins PPO's loss at every minibatch step."""

from __future__ import annotations

from typing import Any

from stable_baselines3 import PPO

from sb3_dnc.dnc.local_learner import register_local_learner
from sb3_dnc.dnc.penalized_gradient import PenalizedGradientLearner


class PenalizedPPO(PenalizedGradientLearner, PPO):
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

    algorithm = PPO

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


register_local_learner("ppo", PenalizedPPO)
