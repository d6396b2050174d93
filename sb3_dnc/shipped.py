"""The project's shipped hyperparameter files (``sb3_dnc/hyperparams/<method>.yml``) as DnC reads them."""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

import yaml
from stable_baselines3.common.vec_env import VecEnv


def hyperparams_file(method: str) -> Path:
    """
    The shipped hyperparameter file of a method (package data).

    :param method: the method's name in the training commands (``dnc``, ``distral``, ..., ``trpo``)
    :return: the path of ``sb3_dnc/hyperparams/<method>.yml``
    """
    return Path(str(resources.files("sb3_dnc") / "hyperparams" / f"{method}.yml"))


def shipped_timesteps(method: str, env_id: str | None) -> int:
    """
    A task's shipped training budget: ``n_timesteps`` of its entry in the method's hyperparameter file.

    :param method: the method's name (the file's)
    :param env_id: the task's Gymnasium id (None: an env without a registered id)
    :return: the budget in environment steps
    """
    entries: dict[str, Any] = yaml.safe_load(hyperparams_file(method).read_text())
    tasks = sorted(key for key in entries if key != "default")
    if env_id not in tasks:
        raise ValueError(
            f"learn() needs total_timesteps for {env_id or 'an environment without a registered id'}: only the "
            f"project's tasks ({', '.join(tasks)}) have a shipped budget (n_timesteps in "
            f"sb3_dnc/hyperparams/{method}.yml); call learn(total_timesteps=...)"
        )
    return int(entries[env_id]["n_timesteps"])


def task_id(venv: VecEnv) -> str | None:
    """The Gymnasium id of the environments of a VecEnv (None where they were not made from a registered id)."""
    spec = venv.get_attr("spec", indices=[0])[0]
    return spec.id if spec is not None else None
