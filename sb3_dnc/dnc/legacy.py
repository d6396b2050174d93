"""The constructor arguments of DnC's flat layout (before ``local_kwargs`` and ``distillation_kwargs`` were its one
door for each collaborator's settings): refused with where they went, converted when a model saved with them loads."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

# the learner's hyperparameters DnC used to take as its own arguments (None: the learner's default)
_LEARNER_ARGUMENTS = ("target_kl", "kl_direction", "cg_max_steps", "cg_damping", "line_search_shrinking_factor",
                      "line_search_max_iter", "n_critic_updates", "sub_sampling_factor", "batch_size")
# the distiller's settings, by their old and new names
_DISTILLATION_ARGUMENTS = {"distillation_lr": "learning_rate", "distillation_batch_size": "batch_size",
                           "distillation_epochs": "n_epochs", "distillation_history": "history",
                           "distillation_loss": "loss", "reset_schedule": "first_distillation",
                           "distillation_schedule": "between_distillations"}

#: every argument of the flat layout that moved, and where it went
MOVED_ARGUMENTS: dict[str, str] = {
    **{name: f"local_kwargs={{'{name}': ...}}" for name in (*_LEARNER_ARGUMENTS, "normalize_advantage")},
    **{old: f"distillation_kwargs={{'{new}': ...}}" for old, new in _DISTILLATION_ARGUMENTS.items()},
    "local_algorithm": "local_learner",
    "central_n_steps": "central_rl={'n_steps': ...}",
    "concurrent_critics": "the attribute model.critic_fit.concurrent (it changes no number)",
}


def moved_argument_error(names: list[str]) -> TypeError:
    """The error for arguments of the flat layout, naming where each one went."""
    where = "; ".join(f"{name} -> {MOVED_ARGUMENTS[name]}" for name in sorted(names))
    return TypeError(f"DnC no longer takes {', '.join(sorted(names))} as its own argument(s): {where}")


def refuse_moved_arguments(init: Callable[..., None]) -> Callable[..., None]:
    """Wrap ``DnC.__init__`` so that an argument of the flat layout raises :func:`moved_argument_error`."""

    @functools.wraps(init)  # inspect.signature (and rl-zoo3's checks) still read the real parameters
    def wrapper(self: Any, *args: Any, **kwargs: Any) -> None:
        moved = [name for name in kwargs if name in MOVED_ARGUMENTS]
        if moved:
            raise moved_argument_error(moved)
        init(self, *args, **kwargs)

    return wrapper


def upgrade_flat_layout(attributes: dict[str, Any]) -> None:
    """
    Convert, in place, the attributes of a DnC model saved with the flat layout into the current ones (a no-op
    for a current model): the learner's hyperparameters into ``local_kwargs``, the distiller's and the
    schedules' into ``distillation_kwargs``, ``central_n_steps`` into ``central_rl``. The same training follows.

    :param attributes: the model's ``__dict__`` after ``load`` restored it
    """
    if not any(name in attributes for name in MOVED_ARGUMENTS):
        return
    local_kwargs = dict(attributes.get("local_kwargs") or {})
    for name in _LEARNER_ARGUMENTS:
        if attributes.get(name) is not None:
            local_kwargs[name] = attributes[name]
    if attributes.get("normalize_advantage", True) is not True:  # the flat layout passed it to every learner
        local_kwargs["normalize_advantage"] = attributes["normalize_advantage"]
    distillation_kwargs = {new: attributes[old] for old, new in _DISTILLATION_ARGUMENTS.items() if old in attributes}
    central_n_steps = attributes.get("central_n_steps")
    if attributes.get("central_rl") and central_n_steps is not None:
        attributes["central_rl"] = {"n_steps": central_n_steps}
    if "local_algorithm" in attributes:
        attributes["local_learner"] = attributes["local_algorithm"]
    for name in MOVED_ARGUMENTS:
        attributes.pop(name, None)
    attributes["local_kwargs"] = local_kwargs
    attributes["distillation_kwargs"] = distillation_kwargs
    attributes["resolved_distillation_period"] = attributes["distillation_period"]  # the flat layout's R was an int
