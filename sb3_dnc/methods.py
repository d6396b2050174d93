"""The paper's comparison methods (Section 5) by the names the training commands use.

Each DnC variant is a subclass of :class:`DnC` whose only difference is the default of ``variant``, so tools
that look algorithms up by name (rl-zoo3's ``ALGOS``, the benchmark grid) can create and load them.
"""

from __future__ import annotations

from sb3_contrib import TRPO
from stable_baselines3.common.base_class import BaseAlgorithm

from sb3_dnc.dnc import DnC
from sb3_dnc.dnc.variants import get_variant


def variant_algorithm(name: str, variant: str) -> type[DnC]:
    """
    A subclass of DnC whose default ``variant`` is the given one.

    :param name: class name
    :param variant: one of :data:`sb3_dnc.dnc.variants.VARIANTS`
    :return: the class
    """
    get_variant(variant)

    def __init__(self, *args, variant: str = variant, **kwargs) -> None:
        DnC.__init__(self, *args, variant=variant, **kwargs)

    doc = f"DnC with ``variant={variant!r}`` by default (see :class:`sb3_dnc.DnC`)."
    return type(name, (DnC,), {"__init__": __init__, "__module__": __name__, "__qualname__": name, "__doc__": doc})


CentralizedDnC = variant_algorithm("CentralizedDnC", "centralized")
Distral = variant_algorithm("Distral", "distral")
UnconstrainedDnC = variant_algorithm("UnconstrainedDnC", "unconstrained")
DnCNoDistillation = variant_algorithm("DnCNoDistillation", "no_distillation")

METHODS: dict[str, type[BaseAlgorithm]] = {
    "dnc": DnC,
    "centralized_dnc": CentralizedDnC,
    "distral": Distral,
    "unconstrained_dnc": UnconstrainedDnC,
    "dnc_no_distillation": DnCNoDistillation,
    "trpo": TRPO,
}
