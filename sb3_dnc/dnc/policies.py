"""sb3-contrib TRPO's policies with a floor on the Gaussian's standard deviation, as the authors' rllab policies
have (``GaussianMLPPolicy(min_std=1e-2)``)."""

from __future__ import annotations

import math
from numbers import Real
from typing import Any

import torch as th
from stable_baselines3.common.distributions import DiagGaussianDistribution, Distribution
from stable_baselines3.common.policies import ActorCriticCnnPolicy, ActorCriticPolicy, MultiInputActorCriticPolicy


def check_min_std(min_std: float | None) -> None:
    """
    Refuse a std floor that is not a positive finite number (None: no floor).

    :param min_std: the floor on the Gaussian's standard deviation
    """
    if min_std is None:
        return
    if isinstance(min_std, bool) or not isinstance(min_std, Real) or not (math.isfinite(min_std) and min_std > 0):
        raise ValueError(f"min_std must be a positive finite number or None, got {min_std!r}")


def named_actor_parameters(policy: ActorCriticPolicy) -> list[tuple[str, th.nn.Parameter]]:
    """The actor's parameters by name (mean network and log-std); by SB3's convention critic names contain "value"."""
    return [(name, param) for name, param in policy.named_parameters() if "value" not in name]


def actor_parameters(policy: ActorCriticPolicy) -> list[th.nn.Parameter]:
    """The actor's parameters (mean network and log-std), without the critic's."""
    return [param for _, param in named_actor_parameters(policy)]


def gaussian_log_std(policy: ActorCriticPolicy) -> th.Tensor:
    """
    The log-std a policy's diagonal Gaussian uses: the floored one of a :class:`MinStdActorCriticPolicy`, the
    ``log_std`` parameter of any other actor-critic policy. Read it instead of ``policy.log_std``.

    :param policy: an actor-critic policy with a Gaussian action distribution
    :return: the log-std, shape (action dimensions,), differentiable with respect to ``policy.log_std``
    """
    if isinstance(policy, MinStdActorCriticPolicy):
        return policy.floored_log_std
    return policy.log_std


class MinStdActorCriticPolicy(ActorCriticPolicy):
    """
    SB3's actor-critic policy (sb3-contrib TRPO's ``MlpPolicy``) with an optional floor on the std of its diagonal
    Gaussian: the distribution uses ``max(log_std, log(min_std))``. The ``log_std`` parameter itself is not
    clipped; below the floor its gradient through the distribution is zero, as in rllab's ``GaussianMLPPolicy``.

    :param args: the positional arguments of the extended policy (observation space, action space, lr schedule)
    :param min_std: the floor on the standard deviation, a positive number (None: no floor); only for
        Gaussian actions (a Box action space without gSDE)
    :param kwargs: the keyword arguments of the extended policy
    """

    def __init__(self, *args: Any, min_std: float | None = None, **kwargs: Any) -> None:
        check_min_std(min_std)
        super().__init__(*args, **kwargs)
        if min_std is not None and not isinstance(self.action_dist, DiagGaussianDistribution):
            raise ValueError(f"min_std applies to a diagonal Gaussian action distribution (a Box action space "
                             f"without gSDE), got {type(self.action_dist).__name__} for {self.action_space}; "
                             "expected min_std=None")
        self.min_std = None if min_std is None else float(min_std)

    @property
    def floored_log_std(self) -> th.Tensor:
        """The log-std the Gaussian uses: ``max(log_std, log(min_std))`` (``log_std`` without a floor)."""
        if self.min_std is None:
            return self.log_std
        return th.clamp(self.log_std, min=math.log(self.min_std))

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "min_std": self.min_std}

    def _get_action_dist_from_latent(self, latent_pi: th.Tensor) -> Distribution:
        if self.min_std is None:
            return super()._get_action_dist_from_latent(latent_pi)
        # only a diagonal Gaussian can have a floor (checked at construction)
        return self.action_dist.proba_distribution(self.action_net(latent_pi), self.floored_log_std)


class MinStdActorCriticCnnPolicy(MinStdActorCriticPolicy, ActorCriticCnnPolicy):
    """
    sb3-contrib TRPO's ``CnnPolicy`` with the std floor of :class:`MinStdActorCriticPolicy`.

    :param args: the positional arguments of ``ActorCriticCnnPolicy``
    :param min_std: the floor on the standard deviation (None: no floor)
    :param kwargs: the keyword arguments of ``ActorCriticCnnPolicy``
    """


class MinStdMultiInputActorCriticPolicy(MinStdActorCriticPolicy, MultiInputActorCriticPolicy):
    """
    sb3-contrib TRPO's ``MultiInputPolicy`` with the std floor of :class:`MinStdActorCriticPolicy`.

    :param args: the positional arguments of ``MultiInputActorCriticPolicy``
    :param min_std: the floor on the standard deviation (None: no floor)
    :param kwargs: the keyword arguments of ``MultiInputActorCriticPolicy``
    """


# the names sb3-contrib's TRPO gives its policies (sb3_contrib.trpo.policies)
MlpPolicy = MinStdActorCriticPolicy
CnnPolicy = MinStdActorCriticCnnPolicy
MultiInputPolicy = MinStdMultiInputActorCriticPolicy
