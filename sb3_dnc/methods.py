"""The paper's comparison methods (Section 5) by the names the training commands use.

Each DnC variant is a subclass of :class:`DnC` that declares its variant, so tools that look algorithms up by
name (rl-zoo3's ``ALGOS``, the benchmark grid) create and load it, and read what it is from the class. The TRPO
baseline is sb3-contrib's ``TRPO``, given the paper's step size.

Every variant also exists with PPO local learners (``dnc_ppo``, ``centralized_dnc_ppo``, ...: the class
declares ``default_local_algorithm = "ppo"``), beside SB3's ``PPO`` as their baseline (``ppo``).
"""

from __future__ import annotations

from typing import Any, ClassVar

from sb3_contrib import TRPO
from stable_baselines3 import PPO
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_dnc.dnc import DnC
from sb3_dnc.dnc.penalized_trpo import averaged_action_dims
from sb3_dnc.dnc.policies import CnnPolicy, MlpPolicy, MultiInputPolicy


class CentralizedDnC(DnC):
    """Centralized DnC: each local policy is penalized by its KL to the central policy (see :class:`sb3_dnc.DnC`)."""

    default_variant = "centralized"


class Distral(DnC):
    """Distral: the central-KL penalty, distillation every iteration and no reset (see :class:`sb3_dnc.DnC`)."""

    default_variant = "distral"


class UnconstrainedDnC(DnC):
    """Unconstrained DnC: no penalty, periodic distillation and reset (see :class:`sb3_dnc.DnC`)."""

    default_variant = "unconstrained"


class DnCNoDistillation(DnC):
    """DnC without distillation: the pairwise penalty only; the central policy is never trained."""

    default_variant = "no_distillation"


class DnCPPO(DnC):
    """DnC with PPO local learners (see :class:`sb3_dnc.DnC` and :class:`sb3_dnc.PenalizedPPO`)."""

    default_local_algorithm = "ppo"


class CentralizedDnCPPO(CentralizedDnC):
    """Centralized DnC with PPO local learners (see :class:`sb3_dnc.DnC` and :class:`sb3_dnc.PenalizedPPO`)."""

    default_local_algorithm = "ppo"


class DistralPPO(Distral):
    """Distral with PPO local learners (see :class:`sb3_dnc.DnC` and :class:`sb3_dnc.PenalizedPPO`)."""

    default_local_algorithm = "ppo"


class UnconstrainedDnCPPO(UnconstrainedDnC):
    """Unconstrained DnC with PPO local learners (see :class:`sb3_dnc.DnC` and :class:`sb3_dnc.PenalizedPPO`)."""

    default_local_algorithm = "ppo"


class DnCNoDistillationPPO(DnCNoDistillation):
    """DnC without distillation, with PPO local learners (see :class:`sb3_dnc.DnC` and :class:`sb3_dnc.PenalizedPPO`)."""

    default_local_algorithm = "ppo"


class PaperTRPO(TRPO):
    """
    sb3-contrib's TRPO, unchanged, with the step size given as the paper's D_KL.

    The paper (rllab's TRPO) bounds the KL of the full action distribution, summed over the action dimensions
    and averaged over states; sb3-contrib's ``target_kl`` averages over the action dimensions too. This class
    passes ``target_kl = D_KL / |A|`` to it, the same constraint in its convention, so the baseline steps as
    far as the paper's TRPO and as DnC's local learners. ``model.target_kl`` is then sb3-contrib's value.
    Its policies are DnC's (:mod:`sb3_dnc.dnc.policies`: sb3-contrib's, with an optional ``min_std``).

    :param policy: the policy model, as for ``TRPO``
    :param env: the environment, as for ``TRPO``
    :param target_kl: the paper's step size D_KL
    :param kwargs: the other arguments of ``TRPO``
    """

    policy_aliases: ClassVar[dict[str, type]] = {
        "MlpPolicy": MlpPolicy,
        "CnnPolicy": CnnPolicy,
        "MultiInputPolicy": MultiInputPolicy,
    }

    def __init__(self, policy: Any, env: Any, target_kl: float = 0.01, **kwargs: Any) -> None:
        super().__init__(policy, env, target_kl=target_kl, **kwargs)
        if self.action_space is not None:  # None while loading: the saved (converted) value is restored then
            self.target_kl = target_kl / averaged_action_dims(self.action_space)


METHODS: dict[str, type[BaseAlgorithm]] = {
    "dnc": DnC,
    "centralized_dnc": CentralizedDnC,
    "distral": Distral,
    "unconstrained_dnc": UnconstrainedDnC,
    "dnc_no_distillation": DnCNoDistillation,
    "trpo": PaperTRPO,
    "dnc_ppo": DnCPPO,
    "centralized_dnc_ppo": CentralizedDnCPPO,
    "distral_ppo": DistralPPO,
    "unconstrained_dnc_ppo": UnconstrainedDnCPPO,
    "dnc_no_distillation_ppo": DnCNoDistillationPPO,
    "ppo": PPO,
}


def local_algorithm_of(method: str) -> str:
    """
    The algorithm that makes a method's policy steps: its learner for the DnC variants, the baseline itself otherwise.

    :param method: a key of :data:`METHODS`
    :return: "trpo" or "ppo" for the project's methods
    """
    algorithm = METHODS[method]
    return algorithm.default_local_algorithm if issubclass(algorithm, DnC) else method
