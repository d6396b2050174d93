"""The paper's comparison methods (Section 5) as settings of one algorithm, with the behaviour they select."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from sb3_dnc.dnc.local_learner import PenaltyCallback
from sb3_dnc.dnc.penalty import CentralKLPenalty, Iteration, PairwiseKLPenalty


@dataclass(frozen=True)
class Variant:
    """
    How a DnC variant constrains the local policies and uses the central one.

    :param method: the name of the method in the training commands and hyperparameter files
    :param penalty: the penalty of a local policy: :class:`PairwiseKLPenalty` (KL between local policies,
        Eq. 5), :class:`CentralKLPenalty` (KL to the central policy on each local's own states) or None
    :param distillation: "periodic" (every ``distillation_period`` iterations), "every_iteration" or "never"
    :param reset_locals: whether the local actors are reset to the central policy after a distillation
    """

    method: str
    penalty: type[PairwiseKLPenalty] | type[CentralKLPenalty] | None
    distillation: Literal["periodic", "every_iteration", "never"]
    reset_locals: bool

    def penalty_for(self, context: int, iteration: Iteration, alpha: float) -> PenaltyCallback | None:
        """
        The penalty callback of local policy ``context`` in an iteration (None: none).

        :param context: the index of the local policy
        :param iteration: the policies, states and context weights of the iteration
        :param alpha: the penalty coefficient
        """
        if self.penalty is None or alpha == 0:
            return None
        return self.penalty.for_context(context, iteration, alpha)

    @property
    def distils(self) -> bool:
        """Whether the central policy is trained at all."""
        return self.distillation != "never"

    def distils_at(self, iteration: int, period: int) -> bool:
        """
        Whether the full distillation (and the reset, if any) is due after an iteration.

        :param iteration: the number of iterations done, this one included (1, 2, ...)
        :param period: R, the distillation period
        """
        if self.distillation == "periodic":
            return iteration % period == 0
        return self.distillation == "every_iteration"


VARIANTS: dict[str, Variant] = {
    "dnc": Variant("dnc", PairwiseKLPenalty, distillation="periodic", reset_locals=True),
    "centralized": Variant("centralized_dnc", CentralKLPenalty, distillation="periodic", reset_locals=True),
    "distral": Variant("distral", CentralKLPenalty, distillation="every_iteration", reset_locals=False),
    "unconstrained": Variant("unconstrained_dnc", None, distillation="periodic", reset_locals=True),
    "no_distillation": Variant("dnc_no_distillation", PairwiseKLPenalty, distillation="never", reset_locals=False),
}


def get_variant(name: str) -> Variant:
    """The settings of a variant by name, or a ValueError listing the valid names."""
    if name not in VARIANTS:
        raise ValueError(f"Unknown DnC variant {name!r}; expected one of {sorted(VARIANTS)}")
    return VARIANTS[name]
