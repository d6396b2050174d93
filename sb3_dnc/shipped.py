"""The project's hyperparameter files for rl-zoo3 and ``DnC.learn()``: one shipped file per learner, the rest derived.

Each learner of the registry (:mod:`sb3_dnc.methods`) ships one file, ``sb3_dnc/hyperparams/<file>`` (the
pairwise DnC method's entries: ``dnc.yml`` for TRPO, ``dnc_ppo.yml`` for PPO, ...). Every other method's entries
follow from it and the variant (:func:`derive_entry`): a variant without a penalty drops ``penalty``, one that
does not distil periodically drops the period and schedule, Distral distils one epoch per iteration, and the
baseline keeps what its constructor takes, with the learner's ``local_kwargs`` as its own arguments.

Importing this module installs the shipped budgets as ``DnC.learn()``'s default (:func:`shipped_budget`).
"""

from __future__ import annotations

import tempfile
from importlib import resources
from pathlib import Path
from typing import Any

import yaml
from stable_baselines3.common.vec_env import VecEnv

from sb3_dnc.dnc.distillation import SCHEDULE_KEYS
from sb3_dnc.dnc.dnc import DnC
from sb3_dnc.dnc.hooks import register_default_budget
from sb3_dnc.dnc.local_learner import constructor_parameters, local_learner_name
from sb3_dnc.methods import METHODS, method_name, method_parts

# Distral distils every iteration, one epoch each time, as the authors' code did (30 would cost it about 1.7
# times DnC's time per sample)
DISTRAL_EPOCHS = 1
#: the keys rl-zoo3 consumes itself (``ExperimentManager._preprocess_hyperparams``) and the project's ``batched_env``
#: (:class:`sb3_dnc.zoo.ProjectExperimentManager`); the other keys of an entry go to the algorithm's constructor
ZOO_KEYS = frozenset({"n_envs", "n_timesteps", "normalize", "monitor_kwargs", "env_kwargs", "frame_stack",
                      "env_wrapper", "vec_env_wrapper", "callback", "noise_type", "noise_std", "batched_env"})


def shipped_file(name: str) -> Path:
    """A file of ``sb3_dnc/hyperparams/`` (package data)."""
    return Path(str(resources.files("sb3_dnc") / "hyperparams" / name))


def method_entries(method: str) -> dict[str, dict[str, Any]]:
    """
    A method's hyperparameter entries by task (and ``default``), from its learner's shipped file.

    :param method: a key of :data:`sb3_dnc.methods.METHODS`
    :return: the entries
    """
    variant, learner = method_parts(method)
    if learner.hyperparameters is None:
        raise ValueError(f"The {learner.name} learner ships no hyperparameter file: pass --conf-file (or "
                         "total_timesteps to learn())")
    entries = yaml.safe_load(shipped_file(learner.hyperparameters).read_text())
    return {task: derive_entry(entry, method) for task, entry in entries.items()}


def derive_entry(entry: dict[str, Any], method: str) -> dict[str, Any]:
    """
    A method's entry from its learner's (the pairwise DnC method's) entry of the same task.

    :param entry: the learner file's entry
    :param method: a key of :data:`sb3_dnc.methods.METHODS`
    :return: the method's entry
    """
    variant, _ = method_parts(method)
    if variant is None:  # the baseline: what its constructor takes, the learner's own arguments at top level
        accepted = constructor_parameters(METHODS[method]) | ZOO_KEYS
        own = entry.get("local_kwargs", {})
        return {**{key: value for key, value in entry.items() if key in accepted}, **own}
    out = dict(entry)
    distillation = dict(out.pop("distillation_kwargs", {}))
    if not variant.tunes_penalty:
        out.pop("penalty", None)
    if not variant.tunes_distillation_period:
        out.pop("distillation_period", None)
        distillation = {key: value for key, value in distillation.items() if key not in SCHEDULE_KEYS}
    if variant.distillation == "every_iteration":
        distillation["n_epochs"] = DISTRAL_EPOCHS
    if distillation:
        out["distillation_kwargs"] = distillation
    return out


def hyperparams_file(method: str) -> Path:
    """
    The hyperparameter file of a method for rl-zoo3's ``--conf-file``: its learner's shipped file for the
    pairwise DnC method, else its derived entries written to a temporary folder (rl-zoo3 copies the entries
    it used into each run's ``config.yml``).

    :param method: a key of :data:`sb3_dnc.methods.METHODS`
    :return: the path
    """
    _, learner = method_parts(method)
    if learner.hyperparameters == f"{method}.yml":
        return shipped_file(learner.hyperparameters)
    folder = Path(tempfile.gettempdir()) / "sb3_dnc_hyperparams"
    folder.mkdir(exist_ok=True)
    path = folder / f"{method}.yml"
    header = f"# {method}: derived from sb3_dnc/hyperparams/{learner.hyperparameters} (sb3_dnc.shipped.derive_entry)\n"
    path.write_text(header + yaml.safe_dump(method_entries(method), sort_keys=False))
    return path


def shipped_timesteps(method: str, env_id: str | None) -> int:
    """
    A task's shipped training budget: ``n_timesteps`` of its entry in the method's hyperparameters.

    :param method: the method's name
    :param env_id: the task's Gymnasium id (None: an env without a registered id)
    :return: the budget in environment steps
    """
    entries = method_entries(method)
    tasks = sorted(key for key in entries if key != "default")
    if env_id not in tasks:
        raise ValueError(
            f"learn() needs total_timesteps for {env_id or 'an environment without a registered id'}: only the "
            f"project's tasks ({', '.join(tasks)}) have a shipped budget (n_timesteps in "
            f"sb3_dnc/hyperparams/, method {method}); call learn(total_timesteps=...)"
        )
    return int(entries[env_id]["n_timesteps"])


def task_id(venv: VecEnv) -> str | None:
    """The Gymnasium id of the environments of a VecEnv (None where they were not made from a registered id)."""
    spec = venv.get_attr("spec", indices=[0])[0]
    return spec.id if spec is not None else None


def shipped_budget(model: DnC) -> int:
    """
    ``DnC.learn()``'s default budget: the shipped ``n_timesteps`` of the model's method (its variant with its local
    learner) on its task.

    :param model: a DnC model with an env
    :return: the budget in environment steps
    """
    return shipped_timesteps(method_name(model.variant, local_learner_name(model.local_learner)), task_id(model.env))


register_default_budget(shipped_budget)
