"""Whole-experiment configurations: the paper's (Algorithm 1 and Eq. 5, as written) and the authors' released code's.

A configuration is the set of options that differ between the two readings of the experiment, for every method
at once: what DnC's variants are given, what every policy is given and what the task is given. The benchmark
grid takes one (``--configuration``); ``sb3_dnc/hyperparams/authors/`` holds the same settings as hyperparameter
files for ``train.py``. Every row is explained in ``docs/algorithm.rst`` ("The paper and the authors' code").
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any

from sb3_dnc.dnc.central_rl import central_min_steps, whole_episode_steps
from sb3_dnc.dnc.penalty import PairwiseKLPenalty
from sb3_dnc.methods import method_parts

#: the wrapper rl-zoo3 puts around each env for ``time_feature`` (``env_wrapper``)
TIME_FEATURE_WRAPPER = "sb3_contrib.common.wrappers.TimeFeatureWrapper"
#: the keys of a DnC entry whose values are one collaborator's settings: options merge into them key by key
NESTED = ("local_kwargs", "distillation_kwargs")


def merge_options(*parts: dict[str, Any]) -> dict[str, Any]:
    """
    Hyperparameters from several sources, later ones winning; ``local_kwargs`` and ``distillation_kwargs`` merge key
    by key, so an option of a learner's joins the entry's own instead of replacing them.

    :param parts: the sources, in increasing priority
    """
    out: dict[str, Any] = {}
    for part in parts:
        for key, value in part.items():
            out[key] = {**out.get(key, {}), **value} if key in NESTED else value
    return out


@dataclass(frozen=True)
class Configuration:
    """
    The options of one reading of the experiment.

    :param name: the configuration's name
    :param dnc_kwargs: DnC constructor options of every variant that trains its central policy
    :param pairwise_kwargs: further DnC options of the variants with the pairwise penalty (its form)
    :param learner_kwargs: options of every step of a learner, by learner name (a key of
        :data:`sb3_dnc.methods.LEARNERS`): DnC's local learners get them in ``local_kwargs``, the learner's baseline
        as its own arguments
    :param local_learner_kwargs: further options of DnC's local learners only, by learner name (sb3-contrib's TRPO has
        no ``kl_direction``)
    :param algorithm_kwargs: options of every method
    :param task_algorithm_kwargs: options of every method on one task, by Gymnasium id
    :param policy_kwargs: policy options of every method (DnC's policies and the baselines')
    :param env_kwargs: task options (the project's tasks; other envs get none)
    :param normalize: VecNormalize on the training envs (None: as the grid says)
    :param horizon_termination: the project's tasks end every episode at their time limit as a termination
        (their ``horizon`` option: rllab's paths, no value bootstrapped after the last step)
    :param time_feature: the project's tasks' observations carry the remaining time (sb3-contrib's
        ``TimeFeatureWrapper``; the batched VecEnv's ``time_feature``), so that the critics can value the time left,
        as rllab's ``LinearFeatureBaseline`` with its time features could
    """

    name: str
    dnc_kwargs: dict[str, Any] = field(default_factory=dict)
    pairwise_kwargs: dict[str, Any] = field(default_factory=dict)
    learner_kwargs: dict[str, dict[str, Any]] = field(default_factory=dict)
    local_learner_kwargs: dict[str, dict[str, Any]] = field(default_factory=dict)
    algorithm_kwargs: dict[str, Any] = field(default_factory=dict)
    task_algorithm_kwargs: dict[str, dict[str, Any]] = field(default_factory=dict)
    policy_kwargs: dict[str, Any] = field(default_factory=dict)
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    normalize: bool | None = None
    horizon_termination: bool = False
    time_feature: bool = False

    def method_options(self, method: str, task: str) -> dict[str, Any]:
        """
        The constructor options (policy options aside) a method gets on a task in this configuration.

        :param method: a key of :data:`sb3_dnc.methods.METHODS` (a DnC variant or a baseline)
        :param task: the task's Gymnasium id
        """
        variant, learner = method_parts(method)
        options = {**self.algorithm_kwargs, **self.task_algorithm_kwargs.get(task, {})}
        own = self.learner_kwargs.get(learner.name, {})
        if variant is None:
            return {**options, **own}
        dnc = dict(self.dnc_kwargs) if variant.distils else {}
        if variant.penalty is PairwiseKLPenalty:
            dnc.update(self.pairwise_kwargs)
        local_kwargs = {**own, **self.local_learner_kwargs.get(learner.name, {})}
        return merge_options(options, dnc, {"local_kwargs": local_kwargs} if local_kwargs else {})


CONFIGURATIONS: dict[str, Configuration] = {
    "paper": Configuration("paper"),
    # The authors' code (dnc/algos/npo.py, examples/*.py, rllab's defaults): the central policy's own TRPO step
    # every iteration, the first distillation and reset at iteration 0, their kl_on_others; rllab's TRPO
    # (KL(old || new), 10 conjugate-gradient and 15 line-search steps), GAE lambda 1, no observation or reward
    # normalization, a std floor of 0.01, the pick script's discount 1, and rllab's horizon (the last step of a
    # path ends it)
    "authors": Configuration(
        "authors",
        dnc_kwargs=dict(central_rl=True,
                        distillation_kwargs=dict(first_distillation="authors", between_distillations="authors")),
        pairwise_kwargs=dict(penalty_form="authors"),
        learner_kwargs={"trpo": dict(cg_max_steps=10, line_search_max_iter=15)},
        local_learner_kwargs={"trpo": dict(kl_direction="old_new")},
        algorithm_kwargs=dict(gae_lambda=1.0),
        task_algorithm_kwargs={"Picking-v0": dict(gamma=1.0)},
        policy_kwargs=dict(min_std=0.01),
        normalize=False,
        horizon_termination=True,
        time_feature=True,
    ),
}


def single_options(base: Configuration, other: Configuration) -> dict[str, Configuration]:
    """
    ``other``'s options one at a time on ``base``: per field of :class:`Configuration` where the two differ, the
    configuration ``"<other>_<field>"`` that is ``base`` with that field alone taken from ``other`` (the ablation of
    which option of a reading of the experiment changes the outcome).

    :param base: the configuration the options are turned on in
    :param other: the configuration whose options are turned on one at a time
    :return: the configurations by name
    """
    names = [field.name for field in fields(Configuration) if field.name != "name"]
    return {f"{other.name}_{name}": replace(base, name=f"{other.name}_{name}", **{name: getattr(other, name)})
            for name in names if getattr(other, name) != getattr(base, name)}


CONFIGURATIONS.update(single_options(CONFIGURATIONS["paper"], CONFIGURATIONS["authors"]))


def get_configuration(name: str) -> Configuration:
    """A configuration by name, or a ValueError listing the names."""
    if name not in CONFIGURATIONS:
        raise ValueError(f"Unknown configuration {name!r}; expected one of {sorted(CONFIGURATIONS)}")
    return CONFIGURATIONS[name]


def hyperparameter_entry(configuration: Configuration, method: str, entry: dict[str, Any], task: str | None,
                         max_episode_steps: int | None = None) -> dict[str, Any]:
    """
    A method's hyperparameter entry (the paper's, :func:`sb3_dnc.shipped.method_entries`) under a configuration:
    how ``sb3_dnc/hyperparams/authors/`` is written, and what a test checks it against.

    :param configuration: the configuration
    :param method: the method's name (a key of :data:`sb3_dnc.methods.METHODS`)
    :param entry: the paper configuration's entry of one task (or ``default``)
    :param task: the task's Gymnasium id (None: the ``default`` entry)
    :param max_episode_steps: the task's time limit, its horizon where the configuration ends episodes there
    :return: the entry; ``n_timesteps`` keeps the paper's iterations where the central policy's own rollouts
        add samples, and a pairwise penalty is converted to the authors' form's units (4 equal contexts: x 0.375)
    """
    out = merge_options(entry, configuration.method_options(method, task or ""))
    policy_kwargs = ", ".join(f"{key}={value!r}" for key, value in configuration.policy_kwargs.items())
    if policy_kwargs:
        out["policy_kwargs"] = entry["policy_kwargs"][:-1] + f", {policy_kwargs})"
    if configuration.normalize is not None:
        out["normalize"] = configuration.normalize
    if task is not None and configuration.horizon_termination:
        out["env_kwargs"] = {**entry.get("env_kwargs", {}), **configuration.env_kwargs, "horizon": max_episode_steps}
    if task is not None and configuration.time_feature:  # rl-zoo3 wraps each env; the batched env carries it on
        out["env_wrapper"] = TIME_FEATURE_WRAPPER
    if out.get("central_rl"):
        n_contexts, n_steps, n_envs = entry["n_contexts"], entry["n_steps"], entry["n_envs"]
        iterations = entry["n_timesteps"] // (n_envs * n_steps)
        central = central_min_steps(n_steps, n_contexts)
        if max_episode_steps is not None:  # whole episodes; the default entry's task, and its time limit, are unknown
            central = whole_episode_steps(central, max_episode_steps)
        out["n_timesteps"] = iterations * n_envs * (n_steps + central)
    if out.get("penalty_form") == "authors" and "penalty" in entry:
        k = entry["n_contexts"]
        out["penalty"] = round(entry["penalty"] * 2 * (k - 1) / k**2, 10)
    return out
