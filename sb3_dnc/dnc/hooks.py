"""What a plugin layer installs into the algorithm, which knows no task: the budget ``DnC.learn()`` takes without
``total_timesteps`` (the project's :mod:`sb3_dnc.shipped` installs its tasks' shipped budgets)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

_budget_lookup: Callable[[Any], int] | None = None


def register_default_budget(lookup: Callable[[Any], int]) -> None:
    """
    Let ``learn()`` without ``total_timesteps`` train for ``lookup(model)`` steps; the lookup raises a
    ``ValueError`` for a model it has no budget for. A later registration replaces an earlier one.

    :param lookup: the model -> its budget in environment steps
    """
    global _budget_lookup
    _budget_lookup = lookup


def default_budget(model: Any) -> int:
    """
    The installed budget of a model (a ``ValueError`` when it has no env or none is installed).

    :param model: the DnC model
    :return: environment steps
    """
    if model.env is None:
        raise ValueError("learn() needs an environment: DnC.load(path, env=...) or set_env(env) first")
    if _budget_lookup is None:
        raise ValueError("learn() needs total_timesteps: no default budget is installed (import sb3_dnc installs the "
                         "shipped budgets of the project's tasks)")
    return _budget_lookup(model)
