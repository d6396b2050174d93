"""A local learner built on SB3's A2C: the penalty joins A2C's loss in its gradient step."""

from __future__ import annotations

from stable_baselines3 import A2C

from sb3_dnc.dnc.local_learner import register_local_learner
from sb3_dnc.dnc.penalized_gradient import PenalizedGradientLearner


class PenalizedA2C(PenalizedGradientLearner, A2C):
    """
    SB3's A2C whose loss is A2C's (policy gradient, value and entropy terms) plus a penalty callback (paper,
    Eq. 5), as a DnC local learner. Without a penalty an update is exactly ``A2C.train``.

    A2C takes one gradient step per iteration on the whole batch, so the penalty is evaluated on all of every
    context's states; the policy's optimizer (RMSprop by default) is wrapped by
    :class:`~sb3_dnc.dnc.penalized_gradient.PenalizedSteps` for that step, which adds the penalty's gradient
    before A2C's gradient clipping and skips a step with a non-finite gradient.

    All constructor arguments are those of :class:`stable_baselines3.A2C` (``env=None`` for a DnC context).
    """

    algorithm = A2C


register_local_learner("a2c", PenalizedA2C)
