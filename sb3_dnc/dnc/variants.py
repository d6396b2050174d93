"""The paper's comparison methods (Section 5) as settings of one algorithm, with the behaviour they select."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from sb3_dnc.dnc.local_learner import PenaltyCallback
from sb3_dnc.dnc.penalty import CentralKLPenalty, Iteration, KLOnOthersPenalty, PairwiseKLPenalty

#: the forms of the pairwise penalty: Eq. 5 of the paper, or the authors' code's ``kl_on_others``
PENALTY_FORMS: dict[str, type[PairwiseKLPenalty] | type[KLOnOthersPenalty]] = {
    "paper": PairwiseKLPenalty,
    "authors": KLOnOthersPenalty,
}


@dataclass(frozen=True)
class Variant:
    """
    How a DnC variant constrains the local policies and uses the central one.

    :param method: the name of the method in the training commands and hyperparameter files
    :param penalty: the penalty of a local policy: :class:`PairwiseKLPenalty` (KL between local policies,
        Eq. 5), :class:`CentralKLPenalty` (KL to the central policy on each local's own states) or None
    :param distillation: "periodic" (every ``distillation_period`` iterations), "every_iteration" or "never"
    :param reset_locals: whether the local actors are reset to the central policy after a distillation
    :param label: its name in the report, ``{}`` standing for a learner's (``"Distral{}"``: ``Distral-PPO``)
    """

    method: str
    penalty: type[PairwiseKLPenalty] | type[CentralKLPenalty] | None
    distillation: Literal["periodic", "every_iteration", "never"]
    reset_locals: bool
    label: str

    def penalty_for(
        self, context: int, iteration: Iteration, alpha: float, form: str = "paper"
    ) -> PenaltyCallback | None:
        """
        The penalty callback of local policy ``context`` in an iteration (None: none).

        :param context: the index of the local policy
        :param iteration: the policies, states and context weights of the iteration
        :param alpha: the penalty coefficient
        :param form: the form of a pairwise penalty (a key of :data:`PENALTY_FORMS`)
        """
        penalty = self.penalty_class(form)
        if penalty is None or alpha == 0:
            return None
        return penalty.for_context(context, iteration, alpha)

    def penalty_class(self, form: str) -> type[PairwiseKLPenalty | KLOnOthersPenalty | CentralKLPenalty] | None:
        """
        The penalty this variant uses in a penalty form, or a ValueError if the form does not apply to it.

        :param form: "paper" (Eq. 5) or "authors" (their ``kl_on_others``; pairwise variants only)
        """
        if form not in PENALTY_FORMS:
            raise ValueError(f"Unknown penalty_form {form!r}; expected one of {sorted(PENALTY_FORMS)}")
        if self.penalty is not PairwiseKLPenalty:
            if form != "paper":
                raise ValueError(f"penalty_form={form!r} is a form of the pairwise penalty; the {self.method} variant "
                                 f"has {'no penalty' if self.penalty is None else 'the central-KL penalty'}: "
                                 "expected penalty_form='paper'")
            return self.penalty
        return PENALTY_FORMS[form]

    @property
    def tunes_penalty(self) -> bool:
        """Whether the penalty coefficient acts (and a tuner samples it)."""
        return self.penalty is not None

    @property
    def tunes_distillation_period(self) -> bool:
        """Whether the distillation period acts (and a tuner samples it)."""
        return self.distillation == "periodic"

    @property
    def distils(self) -> bool:
        """Whether the central policy is trained at all."""
        return self.distillation != "never"

    def distils_at(self, iteration: int, period: int, first: int | None = None) -> bool:
        """
        Whether the full distillation (and the reset, if any) is due after an iteration.

        :param iteration: the number of iterations done, this one included (1, 2, ...)
        :param period: R, the distillation period
        :param first: the iteration of the first periodic distillation (None: R, Algorithm 1; 1: the authors' code,
            which distils and resets at its iterations 0, R, 2R, ... counted from 0)
        """
        if self.distillation == "periodic":
            first = period if first is None else first
            return iteration >= first and (iteration - first) % period == 0
        return self.distillation == "every_iteration"


#: the variant of ``DnC`` itself (its subclasses of sb3_dnc.methods declare theirs)
DEFAULT_VARIANT = "dnc"

VARIANTS: dict[str, Variant] = {
    "dnc": Variant("dnc", PairwiseKLPenalty, distillation="periodic", reset_locals=True, label="DnC{}"),
    "centralized": Variant("centralized_dnc", CentralKLPenalty, distillation="periodic", reset_locals=True,
                           label="Centralized DnC{}"),
    "distral": Variant("distral", CentralKLPenalty, distillation="every_iteration", reset_locals=False,
                       label="Distral{}"),
    "unconstrained": Variant("unconstrained_dnc", None, distillation="periodic", reset_locals=True,
                             label="Unconstrained{}"),
    "no_distillation": Variant("dnc_no_distillation", PairwiseKLPenalty, distillation="never", reset_locals=False,
                               label="DnC{} without distillation"),
}


def get_variant(name: str) -> Variant:
    """The settings of a variant by name, or a ValueError listing the valid names."""
    if name not in VARIANTS:
        raise ValueError(f"Unknown DnC variant {name!r}; expected one of {sorted(VARIANTS)}")
    return VARIANTS[name]
