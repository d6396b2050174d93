"""The local algorithms DnC can give its contexts (``DnC(local_algorithm=...)``), by name.

The table is filled by the registry of methods (:func:`sb3_dnc.methods.register_learner`), which owns every
learner's entry; DnC only reads it.
"""

from __future__ import annotations

from dataclasses import dataclass

from sb3_dnc.dnc.local_learner import LocalLearner

# DnC's constructor arguments that are hyperparameters of some learners only; None where not set
TRPO_ARGUMENTS = ("target_kl", "kl_direction", "cg_max_steps", "cg_damping", "line_search_shrinking_factor",
                  "line_search_max_iter", "n_critic_updates", "sub_sampling_factor", "batch_size")
PPO_ARGUMENTS = ("batch_size",)
LEARNER_ARGUMENTS = TRPO_ARGUMENTS  # every one of them (TRPO takes them all)


@dataclass(frozen=True)
class LocalAlgorithm:
    """
    A local learner and how DnC configures it.

    :param learner_class: the learner of each context
    :param dnc_arguments: the DnC constructor arguments (of :data:`LEARNER_ARGUMENTS`) that are hyperparameters
        of this learner (passed on when set); its other hyperparameters go in ``local_kwargs``
    :param method_suffix: what the learner adds to a variant's method name (``dnc`` + ``_ppo``), which names
        the shipped hyperparameter file; None: the learner has no shipped files
    """

    learner_class: type[LocalLearner]
    dnc_arguments: tuple[str, ...] = ()
    method_suffix: str | None = None

    def method(self, variant_method: str) -> str | None:
        """The method name of a variant with this learner (None: no shipped hyperparameters)."""
        return None if self.method_suffix is None else variant_method + self.method_suffix


LOCAL_ALGORITHMS: dict[str, LocalAlgorithm] = {}


def register_local_algorithm(name: str, algorithm: LocalAlgorithm) -> None:
    """
    Make ``DnC(local_algorithm=name)`` build ``algorithm``'s learners (the registry of methods calls it).

    :param name: the learner's name
    :param algorithm: the learner and the DnC arguments it takes
    """
    unknown = sorted(set(algorithm.dnc_arguments) - set(LEARNER_ARGUMENTS))
    if unknown:
        raise ValueError(f"{', '.join(unknown)}: not DnC arguments; expected some of {LEARNER_ARGUMENTS} (the "
                         "learner's other hyperparameters go in local_kwargs)")
    LOCAL_ALGORITHMS[name] = algorithm


def get_local_algorithm(spec: str | type[LocalLearner]) -> LocalAlgorithm:
    """
    The local algorithm of a name of :data:`LOCAL_ALGORITHMS` or of a :class:`LocalLearner` subclass.

    :param spec: a registered name ("trpo", "ppo", "a2c", ...), or a learner class (a class of the table gets
        the table's settings)
    :return: the local algorithm
    """
    if isinstance(spec, type) and issubclass(spec, LocalLearner):
        known = [algorithm for algorithm in LOCAL_ALGORITHMS.values() if algorithm.learner_class is spec]
        return known[0] if known else LocalAlgorithm(spec)
    if isinstance(spec, str) and spec in LOCAL_ALGORITHMS:
        return LOCAL_ALGORITHMS[spec]
    raise ValueError(f"Unknown local algorithm {spec!r}; expected one of {sorted(LOCAL_ALGORITHMS)} "
                     "or a subclass of sb3_dnc.dnc.local_learner.LocalLearner")
