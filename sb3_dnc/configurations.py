"""Whole-experiment configurations: the paper's (Algorithm 1 and Eq. 5, as written) and the authors' released code's.

A configuration is the set of options that differ between the two readings of the experiment, for every method
at once: what DnC's variants are given, what every policy is given and what the task is given. The benchmark
grid takes one (``--configuration``); ``sb3_dnc/hyperparams/authors/`` holds the same settings as hyperparameter
files for ``train.py``. Every row is explained in ``docs/algorithm.rst`` ("The paper and the authors' code").
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from sb3_dnc.dnc.local_learner import LocalLearner
from sb3_dnc.dnc.penalized_trpo import PenalizedTRPO
from sb3_dnc.dnc.penalty import PairwiseKLPenalty
from sb3_dnc.dnc.variants import Variant


@dataclass(frozen=True)
class Configuration:
    """
    The options of one reading of the experiment.

    :param name: the configuration's name
    :param dnc_kwargs: DnC constructor options of every variant that trains its central policy
    :param pairwise_kwargs: further DnC options of the variants with the pairwise penalty (its form)
    :param trpo_learner_kwargs: further DnC options where the local learners are TRPO's (the trust region's KL)
    :param policy_kwargs: policy options of every method (DnC's policies and the baselines')
    :param env_kwargs: task options (the project's tasks; other envs get none)
    """

    name: str
    dnc_kwargs: dict[str, Any] = field(default_factory=dict)
    pairwise_kwargs: dict[str, Any] = field(default_factory=dict)
    trpo_learner_kwargs: dict[str, Any] = field(default_factory=dict)
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)

    def dnc_options(self, variant: Variant, learner: type[LocalLearner] = PenalizedTRPO) -> dict[str, Any]:
        """
        The DnC options a variant with a local learner gets in this configuration.

        :param variant: the variant's settings
        :param learner: the local learner's class
        """
        options = dict(self.dnc_kwargs) if variant.distils else {}
        if variant.penalty is PairwiseKLPenalty:
            options.update(self.pairwise_kwargs)
        if issubclass(learner, PenalizedTRPO):
            options.update(self.trpo_learner_kwargs)
        return options


CONFIGURATIONS: dict[str, Configuration] = {
    "paper": Configuration("paper"),
    # dnc/algos/npo.py and examples/*.py of the authors' code: the central policy's own TRPO step every
    # iteration, the first distillation and reset at iteration 0, their kl_on_others, rllab's KL(old || new)
    # trust region (DnC's TRPO learners; sb3-contrib's TRPO baseline has no such option), a std floor of 0.01
    "authors": Configuration(
        "authors",
        dnc_kwargs=dict(central_rl=True, reset_schedule="authors", distillation_schedule="authors"),
        pairwise_kwargs=dict(penalty_form="authors"),
        trpo_learner_kwargs=dict(kl_direction="old_new"),
        policy_kwargs=dict(min_std=0.01),
    ),
}


def get_configuration(name: str) -> Configuration:
    """A configuration by name, or a ValueError listing the names."""
    if name not in CONFIGURATIONS:
        raise ValueError(f"Unknown configuration {name!r}; expected one of {sorted(CONFIGURATIONS)}")
    return CONFIGURATIONS[name]
