"""The paper's comparison methods (Section 5) as settings of one algorithm."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal


@dataclass(frozen=True)
class Variant:
    """
    How a DnC variant constrains the local policies and uses the central one.

    :param penalty: "pairwise" (KL between local policies, Eq. 5), "central" (KL to the central policy on each
        local's own states) or "none" (alpha = 0)
    :param distillation: "periodic" (every ``distillation_period`` iterations), "every_iteration" or "never"
    :param reset_locals: whether the local actors are reset to the central policy after a distillation
    """

    penalty: Literal["pairwise", "central", "none"]
    distillation: Literal["periodic", "every_iteration", "never"]
    reset_locals: bool


VARIANTS: dict[str, Variant] = {
    "dnc": Variant(penalty="pairwise", distillation="periodic", reset_locals=True),
    "centralized": Variant(penalty="central", distillation="periodic", reset_locals=True),
    "distral": Variant(penalty="central", distillation="every_iteration", reset_locals=False),
    "unconstrained": Variant(penalty="none", distillation="periodic", reset_locals=True),
    "no_distillation": Variant(penalty="pairwise", distillation="never", reset_locals=False),
}


def get_variant(name: str) -> Variant:
    """The settings of a variant by name, or a ValueError listing the valid names."""
    if name not in VARIANTS:
        raise ValueError(f"Unknown DnC variant {name!r}; expected one of {sorted(VARIANTS)}")
    return VARIANTS[name]
