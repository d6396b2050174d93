"""The registry of methods: every method is a DnC variant (Section 5) times a local learner, or a learner's baseline.

A learner entry (:class:`LearnerEntry`) owns everything that differs per learner: the local learner class (registered
in the core where it lives, :data:`sb3_dnc.dnc.local_learner.LOCAL_LEARNERS`), the suffix of its methods' names, its
Optuna sampler, its hyperparameter file, its baseline, what the benchmark grid gives its methods and what each
configuration gives it (:mod:`sb3_dnc.configurations`). :data:`METHODS` (the names of the training commands, rl-zoo3's
``--algo``), the samplers, the grid's methods and the report's rows are derived from the entries and the
variants (:data:`sb3_dnc.dnc.variants.VARIANTS`). :func:`register_learner` adds one, with all of that::

    register_learner(LearnerEntry("mylearner", MyPenalizedLearner, MyBaseline, label="Mine", method_suffix="_mine",
                                  sampler=..., grid_settings=lambda target_kl: {}))

Each variant with the paper's learner (TRPO) is a class of its own here (``CentralizedDnC``, ``Distral``, ...)
that declares its variant; with another learner the class is derived from it (``DnCPPO``, ``DistralA2C``, ...)
and declares its learner, so tools that look algorithms up by name create and load it, and read what it is
from the class.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, ClassVar

from sb3_contrib import TRPO
from stable_baselines3 import A2C, PPO
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_dnc import hyperparams_opt
from sb3_dnc.dnc import DnC
from sb3_dnc.dnc.local_learner import LOCAL_LEARNERS, LocalLearner, constructor_parameters, register_local_learner
from sb3_dnc.dnc.penalized_a2c import PenalizedA2C
from sb3_dnc.dnc.penalized_ppo import PenalizedPPO
from sb3_dnc.dnc.penalized_trpo import PenalizedTRPO, averaged_action_dims, per_dimension
from sb3_dnc.dnc.policies import CnnPolicy, MlpPolicy, MultiInputPolicy
from sb3_dnc.dnc.variants import VARIANTS, Variant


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


#: the class of each variant with the paper's learner, by variant name
VARIANT_CLASSES: dict[str, type[DnC]] = {
    cls.default_variant: cls for cls in (DnC, CentralizedDnC, Distral, UnconstrainedDnC, DnCNoDistillation)
}


class PaperTRPO(TRPO):
    """
    sb3-contrib's TRPO, unchanged, with the step size given as the paper's D_KL.

    The paper (rllab's TRPO) bounds the KL of the full action distribution, summed over the action dimensions
    and averaged over states; sb3-contrib's ``target_kl`` averages over the action dimensions too.
    ``model.target_kl`` is the paper's D_KL, as on every class of this package; for sb3-contrib's update it
    reads ``per_dim_target_kl = D_KL / |A|``, the same constraint in its convention, so the baseline steps as
    far as the paper's TRPO and as DnC's local learners. A model saved before the two were told apart (its
    ``target_kl`` was the per-dimension value) is converted when it loads.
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

    def __init__(self, policy: Any, env: Any, target_kl: float = 0.01, _init_setup_model: bool = True,
                 **kwargs: Any) -> None:
        if _init_setup_model:  # else a load, which restores the saved convention (none: a per-dimension value)
            self.target_kl_convention = "paper"
        super().__init__(policy, env, target_kl=target_kl, _init_setup_model=_init_setup_model, **kwargs)

    @property
    def per_dim_target_kl(self) -> float:
        """``target_kl`` (the paper's D_KL) in sb3-contrib's convention, the step its ``train`` takes."""
        return per_dimension(self.target_kl, self.action_space)

    def _setup_model(self) -> None:
        super()._setup_model()
        if getattr(self, "target_kl_convention", None) != "paper":  # saved by an older version: per dimension
            self.target_kl *= averaged_action_dims(self.action_space)
            self.target_kl_convention = "paper"

    def train(self) -> None:
        """sb3-contrib's update, which reads ``target_kl`` in its own convention for its duration."""
        d_kl = self.target_kl
        self.target_kl = self.per_dim_target_kl
        try:
            super().train()
        finally:
            self.target_kl = d_kl


@dataclass(frozen=True)
class LearnerEntry:
    """
    A local learner of DnC and everything the tools need of it.

    :param name: its name: ``DnC(local_learner=name)``, and the method name of its baseline
    :param learner_class: the local learner of each context
    :param baseline: the algorithm the learner's DnC methods are compared against (the method ``name``)
    :param label: its name in the report (the baseline's row, and ``DnC-<label>`` for its DnC methods)
    :param method_suffix: what it adds to a variant's method name (``dnc`` + ``_ppo``); "" for the paper's
        learner, whose methods are the variants' own names
    :param sampler: the Optuna sampler of its DnC methods, ``sampler(trial, n_actions, n_envs, additional_args,
        tune_penalty, tune_distillation_period)`` (None: rl-zoo3 cannot tune them)
    :param converter: turns a stored trial's parameters into the algorithm's arguments (rl-zoo3's ``--trial-id``)
    :param grid_settings: what the benchmark grid gives every method of the learner, from the budget's TRPO step
        size D_KL (the same samples per iteration are given to all), as the baseline takes them (a DnC method
        gets the learner's own in ``local_kwargs``, :func:`arrange_kwargs`)
    :param hyperparameters: the name of its hyperparameter file under ``sb3_dnc/hyperparams/`` (the pairwise
        DnC's entries per task; the other variants' and the baseline's are derived from it), None: none
    """

    name: str
    learner_class: type[LocalLearner]
    baseline: type[BaseAlgorithm]
    label: str
    method_suffix: str
    sampler: Callable[..., dict[str, Any]] | None = None
    converter: Callable[[dict[str, Any]], dict[str, Any]] = hyperparams_opt.convert_dnc_params
    grid_settings: Callable[[float], dict[str, Any]] = lambda target_kl: {}
    hyperparameters: str | None = None

    def method(self, variant: Variant) -> str:
        """The method name of a variant with this learner."""
        return variant.method + self.method_suffix

    def label_of(self, variant: Variant) -> str:
        """The report's name of a variant with this learner."""
        return variant.label.format("-" + self.label if self.method_suffix else "")


#: the learners, by name; the first is the paper's (its DnC methods are the variant classes themselves)
LEARNERS: dict[str, LearnerEntry] = {}
#: every method by its name in the training commands: each variant with each learner, and each baseline
METHODS: dict[str, type[BaseAlgorithm]] = {}
#: which (variant, learner) each DnC method is, and which learner each baseline is (variant None)
METHOD_PARTS: dict[str, tuple[Variant | None, LearnerEntry]] = {}
#: Table 1's methods, in the paper's order: the paper learner's baseline and four variants
TABLE1_VARIANTS = ("distral", "unconstrained", "centralized", "dnc")
#: the variant whose partitions Appendix C compares, and the oracle ablations of Appendix D
#: (ablation: variant trained, policy evaluated)
PARTITIONED_VARIANT = "dnc"
ABLATIONS: dict[str, tuple[str, str]] = {
    "final_local": ("dnc", "local_ensemble"),
    "no_distillation": ("no_distillation", "local_ensemble"),
}


def register_learner(learner: LearnerEntry) -> None:
    """
    Add a learner: DnC accepts ``local_learner=learner.name``, and every variant with it becomes a method
    (training commands, rl-zoo3's ``--algo`` and ``-optimize``, the grid and its report), beside its baseline.

    :param learner: the entry
    """
    if learner.name in LEARNERS:
        raise ValueError(f"A learner named {learner.name!r} is registered already")
    if not LEARNERS and learner.method_suffix:
        raise ValueError("the first learner is the paper's: its methods are the variants' own names "
                         "(method_suffix='')")
    known = LOCAL_LEARNERS.get(learner.name)
    if known is not None and known is not learner.learner_class:
        raise ValueError(f"The local learner {learner.name!r} is {known.__name__} in the core, not "
                         f"{learner.learner_class.__name__}")
    register_local_learner(learner.name, learner.learner_class)  # a learner of the user's, for DnC(local_learner=...)
    LEARNERS[learner.name] = learner
    for name, variant in VARIANTS.items():
        method = learner.method(variant)
        METHODS[method] = _variant_class(VARIANT_CLASSES[name], learner)
        METHOD_PARTS[method] = (variant, learner)
    METHODS[learner.name] = learner.baseline
    METHOD_PARTS[learner.name] = (None, learner)


def _variant_class(variant_class: type[DnC], learner: LearnerEntry) -> type[DnC]:
    """The class of a variant with a learner: the variant's own for the paper's learner, else derived from it."""
    if not learner.method_suffix:
        return variant_class
    name = variant_class.__name__ + learner.label
    derived = type(name, (variant_class,), {
        "__doc__": f"{variant_class.__name__} with {learner.label} local learners "
                   f"(:class:`{learner.learner_class.__module__}.{learner.learner_class.__name__}`).",
        "__module__": __name__,
        "default_local_learner": learner.name,
    })
    globals()[name] = derived  # importable as sb3_dnc.methods.<name>, as the variant classes are
    return derived


def method_parts(method: str) -> tuple[Variant | None, LearnerEntry]:
    """The (variant, learner) of a method (variant None for a baseline), or a ValueError listing the methods."""
    if method not in METHOD_PARTS:
        raise ValueError(f"Unknown method {method!r}; expected one of {sorted(METHODS)}")
    return METHOD_PARTS[method]


def is_dnc(method: str) -> bool:
    """Whether a method is a DnC variant (has contexts and local policies)."""
    return method_parts(method)[0] is not None


def uses_penalty(method: str) -> bool:
    """Whether a method has a KL penalty to sweep (DnC variants other than the unconstrained one)."""
    variant, _ = method_parts(method)
    return variant is not None and variant.penalty is not None


def learner_of(method: str) -> LearnerEntry:
    """The learner that makes a method's policy steps: its local learner, or the baseline's own."""
    return method_parts(method)[1]


def method_label(method: str) -> str:
    """The report's name of a method: ``DnC``, ``Distral-PPO``, ``TRPO``, ... (the name itself if unknown)."""
    if method not in METHOD_PARTS:
        return method
    variant, learner = METHOD_PARTS[method]
    return learner.label if variant is None else learner.label_of(variant)


def method_name(variant: str, learner: str | None) -> str:
    """The method of a variant (a key of VARIANTS) with a learner (a key of LEARNERS), or a ValueError."""
    if learner not in LEARNERS:
        raise ValueError(f"The local learner {learner!r} has no methods (registered: {sorted(LEARNERS)}): "
                         "register_learner(LearnerEntry(...)) adds them")
    return LEARNERS[learner].method(VARIANTS[variant])


def arrange_kwargs(method: str, kwargs: dict[str, Any]) -> dict[str, Any]:
    """
    A method's constructor arguments from flat hyperparameters: a DnC method takes those of its constructor
    itself and hands the others (its learner's own) to the learner in ``local_kwargs``; a baseline takes all.

    :param method: a key of :data:`METHODS`
    :param kwargs: flat hyperparameters (a ``local_kwargs`` among them is merged under the flat ones)
    :return: the arguments
    """
    if not is_dnc(method):
        return dict(kwargs)
    own = constructor_parameters(METHODS[method])
    local_kwargs = {**kwargs.get("local_kwargs", {}), **{k: v for k, v in kwargs.items() if k not in own}}
    arranged = {k: v for k, v in kwargs.items() if k in own and k != "local_kwargs"}
    return {**arranged, "local_kwargs": local_kwargs} if local_kwargs else arranged


def paper_learner() -> LearnerEntry:
    """The paper's learner (TRPO): the first registered."""
    return next(iter(LEARNERS.values()))


def table1_methods(learner: str | None = None) -> list[str]:
    """Table 1's methods with a learner (None: the paper's): its baseline, then the variants in the paper's order."""
    entry = LEARNERS[learner] if learner is not None else paper_learner()
    return [entry.name, *(entry.method(VARIANTS[name]) for name in TABLE1_VARIANTS)]


register_learner(LearnerEntry(
    "trpo", PenalizedTRPO, PaperTRPO, label="TRPO", method_suffix="",
    sampler=hyperparams_opt.sample_dnc_params,
    grid_settings=lambda target_kl: dict(target_kl=target_kl),
    hyperparameters="dnc.yml",
))
# SB3's PPO defaults, rl-zoo3's entry for the MuJoCo tasks (10 epochs, clip 0.2), with the learning rate and
# minibatch given in the grid since DnC's defaults are its TRPO critic's
register_learner(LearnerEntry(
    "ppo", PenalizedPPO, PPO, label="PPO", method_suffix="_ppo",
    sampler=hyperparams_opt.sample_dnc_ppo_params, converter=hyperparams_opt.convert_dnc_ppo_params,
    grid_settings=lambda target_kl: dict(learning_rate=3e-4, batch_size=64),
    hyperparameters="dnc_ppo.yml",
))
# SB3's A2C: one gradient step per iteration on the whole batch, RMSprop at SB3's learning rate
register_learner(LearnerEntry(
    "a2c", PenalizedA2C, A2C, label="A2C", method_suffix="_a2c",
    sampler=hyperparams_opt.sample_dnc_a2c_params,
    grid_settings=lambda target_kl: dict(learning_rate=7e-4),
    hyperparameters="dnc_a2c.yml",
))
