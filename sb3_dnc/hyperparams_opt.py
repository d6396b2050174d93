"""Optuna samplers for DnC and its variants, in rl-zoo3's sampler signature.

What is tuned follows the paper (Appendix A and C): the penalty alpha on a log scale, the distillation period
R, the TRPO step size D_KL (``target_kl``, the paper's grid, summed over the action dimensions as the paper's)
and the number of contexts (2, 4 or 8). ``trpo`` keeps rl-zoo3's own sampler; the method hands its sampled
``target_kl``, read as the paper's D_KL, to sb3-contrib's TRPO divided by |A| (``sb3_dnc.methods.PaperTRPO``). The
number of environments is fixed by the hyperparameter file and DnC needs it to be a multiple of
``n_contexts``, so only the context counts that divide ``n_envs`` are offered (all three when ``n_envs`` is a
multiple of 8, as in the shipped files). With a fixed ``n_envs * n_steps`` the samples per iteration stay
constant whatever the number of contexts, as in the paper's comparison of 2, 4 and 8 contexts.

The variants with PPO learners (``dnc_ppo``, ...) tune the same DnC hyperparameters, and PPO's step instead of
TRPO's: the learning rate (log scale), the epochs and the clip range, from rl-zoo3's PPO sampler's ranges. The
learner's own sampled hyperparameters (TRPO's ``target_kl``, PPO's epochs and clip range) go in ``local_kwargs``,
which the project's experiment manager merges into the file's (:class:`sb3_dnc.zoo.ProjectExperimentManager`: rl-zoo3
alone would replace it whole). ``ppo`` keeps rl-zoo3's own PPO sampler. The variants with A2C
learners tune A2C's learning rate and the DnC hyperparameters. Each learner's entry in the registry of methods
(:mod:`sb3_dnc.methods`) names its sampler; :func:`variant_sampler` gives each variant the part it uses.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import optuna

CONTEXT_CHOICES = (2, 4, 8)
TARGET_KL_CHOICES = (0.0025, 0.005, 0.01, 0.02, 0.04)  # the paper's TRPO step-size grid (Appendix A)
DISTILLATION_PERIOD_CHOICES = (5, 10, 25, 50, 100)
PENALTY_RANGE = (1e-4, 1.0)
PPO_LEARNING_RATE_RANGE = (1e-5, 2e-3)  # rl-zoo3's PPO sampler's
PPO_EPOCH_CHOICES = (5, 10, 20)
PPO_CLIP_RANGE_CHOICES = (0.1, 0.2, 0.3)
PPO_LOCAL_KWARGS = ("n_epochs", "clip_range")  # the PPO learner's own: DnC passes them on in local_kwargs
A2C_LEARNING_RATE_RANGE = (1e-5, 1e-2)  # about rl-zoo3's A2C sampler's (log scale)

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


def learner_sampler(
    sample_own: Callable[[optuna.Trial], dict[str, Any]],
    convert: Callable[[dict[str, Any]], dict[str, Any]] | None = None,
) -> Callable[..., dict[str, Any]]:
    """
    The sampler of a learner's DnC methods, in rl-zoo3's signature with the two flags of :func:`variant_sampler`:
    the learner's own hyperparameters, then what every variant shares (:func:`sample_context_params`).

    :param sample_own: samples the learner's own hyperparameters from a trial
    :param convert: turns the sampled parameters into the algorithm's arguments (None: as they are)
    :return: ``sample(trial, n_actions, n_envs, additional_args, tune_penalty=True, tune_distillation_period=True)``
    """

    def sample(
        trial: optuna.Trial,
        n_actions: int,
        n_envs: int,
        additional_args: dict,
        tune_penalty: bool = True,
        tune_distillation_period: bool = True,
    ) -> dict[str, Any]:
        sampled = {**sample_own(trial), **sample_context_params(trial, n_envs, tune_penalty, tune_distillation_period)}
        return convert(sampled) if convert is not None else sampled

    return sample


def sample_context_params(
    trial: optuna.Trial, n_envs: int, tune_penalty: bool = True, tune_distillation_period: bool = True
) -> dict[str, Any]:
    """
    Sample what every DnC variant shares, whatever its learner: the contexts, the penalty, the period.

    :param trial: the Optuna trial
    :param n_envs: number of environments of the trial
    :param tune_penalty: sample the penalty
    :param tune_distillation_period: sample the period
    :return: keyword arguments of the algorithm
    """
    params: dict[str, Any] = {"n_contexts": trial.suggest_categorical("n_contexts", context_choices(n_envs))}
    if tune_penalty:
        params["penalty"] = trial.suggest_float("penalty", *PENALTY_RANGE, log=True)
    if tune_distillation_period:
        params["distillation_period"] = trial.suggest_categorical(
            "distillation_period", list(DISTILLATION_PERIOD_CHOICES)
        )
    return params


def into_local_kwargs(names: tuple[str, ...]) -> Callable[[dict[str, Any]], dict[str, Any]]:
    """
    The converter of a learner's sampled (or stored trial's) parameters to DnC's arguments: the learner's own
    hyperparameters ``names`` into ``local_kwargs``, the others as they are.

    :param names: the learner's own hyperparameters among the sampled ones
    """

    def convert(sampled_params: dict[str, Any]) -> dict[str, Any]:
        params = {key: value for key, value in sampled_params.items() if key not in names}
        own = {key: sampled_params[key] for key in names if key in sampled_params}
        return {**params, "local_kwargs": own} if own else params

    return convert


#: TRPO learners' own: the step size D_KL
TRPO_LOCAL_KWARGS = ("target_kl",)
#: stored trials of TRPO-learner (and A2C-learner) variants (rl-zoo3's ``--trial-id``)
convert_dnc_params = into_local_kwargs(TRPO_LOCAL_KWARGS)
#: stored trials of PPO-learner variants
convert_dnc_ppo_params = into_local_kwargs(PPO_LOCAL_KWARGS)


#: TRPO learners: the paper's step-size grid
sample_dnc_params = learner_sampler(
    lambda trial: {"target_kl": trial.suggest_categorical("target_kl", list(TARGET_KL_CHOICES))},
    convert=convert_dnc_params)
#: PPO learners: the learning rate (log scale), the epochs and the clip range, the last two in ``local_kwargs``
sample_dnc_ppo_params = learner_sampler(
    lambda trial: {
        "learning_rate": trial.suggest_float("learning_rate", *PPO_LEARNING_RATE_RANGE, log=True),
        "n_epochs": trial.suggest_categorical("n_epochs", list(PPO_EPOCH_CHOICES)),
        "clip_range": trial.suggest_categorical("clip_range", list(PPO_CLIP_RANGE_CHOICES)),
    },
    convert=convert_dnc_ppo_params,
)
#: A2C learners: the learning rate (log scale)
sample_dnc_a2c_params = learner_sampler(
    lambda trial: {"learning_rate": trial.suggest_float("learning_rate", *A2C_LEARNING_RATE_RANGE, log=True)})


def variant_sampler(sampler: Sampler, tune_penalty: bool, tune_distillation_period: bool) -> Sampler:
    """
    A learner's sampler for one variant, in rl-zoo3's signature: it samples only what the variant uses.

    :param sampler: the learner's sampler (with the ``tune_penalty`` and ``tune_distillation_period`` arguments)
    :param tune_penalty: sample the penalty
    :param tune_distillation_period: sample the period
    """

    if tune_penalty and tune_distillation_period:
        return sampler

    def sample(trial: optuna.Trial, n_actions: int, n_envs: int, additional_args: dict) -> dict[str, Any]:
        return sampler(trial, n_actions, n_envs, additional_args, tune_penalty, tune_distillation_period)

    return sample
