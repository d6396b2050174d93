"""The local algorithms DnC can give its contexts (``DnC(local_algorithm=...)``), by name."""

from __future__ import annotations

from dataclasses import dataclass

from sb3_dnc.dnc.local_learner import LocalLearner
from sb3_dnc.dnc.penalized_ppo import PenalizedPPO
from sb3_dnc.dnc.penalized_trpo import PenalizedTRPO

# DnC's constructor arguments that configure one learner only (TRPO, the paper's method); None where not set
LEARNER_ARGUMENTS = ("target_kl", "kl_direction", "cg_max_steps", "cg_damping", "line_search_shrinking_factor",
                     "line_search_max_iter", "n_critic_updates", "sub_sampling_factor")


@dataclass(frozen=True)
class LocalAlgorithm:
    """
    A local learner and how DnC configures it.

    :param learner_class: the learner of each context
    :param dnc_arguments: the DnC constructor arguments that are hyperparameters of this learner (passed on
        when set); its other hyperparameters go in ``local_kwargs``
    :param method_suffix: what the learner adds to a variant's method name (``dnc`` + ``_ppo``), which names
        the shipped hyperparameter file; None: the learner has no shipped files
    """

    learner_class: type[LocalLearner]
    dnc_arguments: tuple[str, ...] = ()
    method_suffix: str | None = None

    def method(self, variant_method: str) -> str | None:
        """The method name of a variant with this learner (None: no shipped hyperparameters)."""
        return None if self.method_suffix is None else variant_method + self.method_suffix


LOCAL_ALGORITHMS: dict[str, LocalAlgorithm] = {
    "trpo": LocalAlgorithm(PenalizedTRPO, LEARNER_ARGUMENTS, method_suffix=""),
    "ppo": LocalAlgorithm(PenalizedPPO, method_suffix="_ppo"),
}


def get_local_algorithm(spec: str | type[LocalLearner]) -> LocalAlgorithm:
    """
    The local algorithm of a name of :data:`LOCAL_ALGORITHMS` or of a :class:`LocalLearner` subclass.

    :param spec: "trpo", "ppo", or a learner class (a class of the table gets the table's settings)
    :return: the local algorithm
    """
    if isinstance(spec, type) and issubclass(spec, LocalLearner):
        known = [algorithm for algorithm in LOCAL_ALGORITHMS.values() if algorithm.learner_class is spec]
        return known[0] if known else LocalAlgorithm(spec)
    if isinstance(spec, str) and spec in LOCAL_ALGORITHMS:
        return LOCAL_ALGORITHMS[spec]
    raise ValueError(f"Unknown local algorithm {spec!r}; expected one of {sorted(LOCAL_ALGORITHMS)} "
                     "or a subclass of sb3_dnc.dnc.local_learner.LocalLearner")
