"""Optuna samplers for DnC and its variants, in rl-zoo3's sampler signature.

What is tuned follows the paper (Appendix A and C): the penalty alpha on a log scale, the distillation period
R, the TRPO step size D_KL (``target_kl``, the paper's grid, summed over the action dimensions as the paper's)
and the number of contexts (2, 4 or 8). ``trpo`` keeps rl-zoo3's own sampler; the method hands its sampled
``target_kl``, read as the paper's D_KL, to sb3-contrib's TRPO divided by |A| (``sb3_dnc.methods.PaperTRPO``). The
number of environments is fixed by the hyperparameter file and DnC needs it to be a multiple of
``n_contexts``, so only the context counts that divide ``n_envs`` are offered (all three when ``n_envs`` is a
multiple of 8, as in the shipped files). With a fixed ``n_envs * n_steps`` the samples per iteration stay
constant whatever the number of contexts, as in the paper's comparison of 2, 4 and 8 contexts.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import optuna

CONTEXT_CHOICES = (2, 4, 8)
TARGET_KL_CHOICES = (0.0025, 0.005, 0.01, 0.02, 0.04)  # the paper's TRPO step-size grid (Appendix A)
DISTILLATION_PERIOD_CHOICES = (5, 10, 25, 50, 100)
PENALTY_RANGE = (1e-4, 1.0)

Sampler = Callable[[optuna.Trial, int, int, dict], dict[str, Any]]


def context_choices(n_envs: int) -> list[int]:
    """
    The numbers of contexts that can share ``n_envs`` slots equally.

    :param n_envs: number of environments of the trial (rl-zoo3's ``n_envs``)
    :return: the divisors of ``n_envs`` among 2, 4 and 8
    """
    choices = [n for n in CONTEXT_CHOICES if n_envs % n == 0]
    if not choices:
        raise ValueError(
            f"n_envs={n_envs} is not a multiple of any number of contexts in {CONTEXT_CHOICES}: "
            "set n_envs to a multiple of 8 in the hyperparameter file (or with -params n_envs:8) to tune DnC"
        )
    return choices


def sample_dnc_params(
    trial: optuna.Trial,
    n_actions: int,
    n_envs: int,
    additional_args: dict,
    tune_penalty: bool = True,
    tune_distillation_period: bool = True,
) -> dict[str, Any]:
    """
    Sample DnC hyperparameters.

    :param trial: the Optuna trial
    :param n_actions: action dimension (unused, part of rl-zoo3's signature)
    :param n_envs: number of environments of the trial
    :param additional_args: rl-zoo3's extra arguments (unused)
    :param tune_penalty: sample the penalty (False for variants without one)
    :param tune_distillation_period: sample the period (False for variants that do not use it)
    :return: keyword arguments of the algorithm
    """
    params: dict[str, Any] = {
        "target_kl": trial.suggest_categorical("target_kl", list(TARGET_KL_CHOICES)),
        "n_contexts": trial.suggest_categorical("n_contexts", context_choices(n_envs)),
    }
    if tune_penalty:
        params["penalty"] = trial.suggest_float("penalty", *PENALTY_RANGE, log=True)
    if tune_distillation_period:
        params["distillation_period"] = trial.suggest_categorical(
            "distillation_period", list(DISTILLATION_PERIOD_CHOICES)
        )
    return params


def convert_dnc_params(sampled_params: dict[str, Any]) -> dict[str, Any]:
    """
    Convert the parameters of a stored trial to algorithm arguments (rl-zoo3's ``--trial-id``).

    The samplers use the argument names directly, so this is a copy.

    :param sampled_params: ``trial.params``
    :return: keyword arguments of the algorithm
    """
    return dict(sampled_params)


def _sampler(tune_penalty: bool, tune_distillation_period: bool) -> Sampler:
    def sample(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
        return sample_dnc_params(trial, n_actions, n_envs, additional_args, tune_penalty, tune_distillation_period)

    return sample


#: sampler of each DnC method of :data:`sb3_dnc.methods.METHODS`
DNC_SAMPLERS: dict[str, Sampler] = {
    "dnc": sample_dnc_params,
    "centralized_dnc": sample_dnc_params,
    "distral": _sampler(tune_penalty=True, tune_distillation_period=False),  # distils every iteration
    "unconstrained_dnc": _sampler(tune_penalty=False, tune_distillation_period=True),  # no penalty
    "dnc_no_distillation": _sampler(tune_penalty=True, tune_distillation_period=False),  # never distils
}
