"""rl-zoo3 integration: the project's methods, tasks, hyperparameter files and Optuna samplers.

rl-zoo3 looks algorithms up in the plain dict ``rl_zoo3.ALGOS`` and samplers in
``rl_zoo3.hyperparams_opt.HYPERPARAMS_SAMPLER``; :func:`register` fills both, so that rl-zoo3's own
``train()`` and ``enjoy()`` accept ``--algo dnc`` (and the other methods of :data:`sb3_dnc.methods.METHODS`).
:class:`ProjectExperimentManager` adds the hyperparameter ``batched_env``, which the project's ``train.py`` reads.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import dnc_envs  # noqa: F401  (registers Picking-v0, ... with Gymnasium)
import rl_zoo3.train
import yaml
from dnc_envs.backends import DEFAULT_BACKEND, check_backend
from dnc_envs.batched import batched_vec_env_cls, is_task
from gymnasium import spaces
from rl_zoo3 import ALGOS
from rl_zoo3.exp_manager import ExperimentManager
from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
from stable_baselines3.common.policies import ActorCriticPolicy

from sb3_dnc.dnc.policies import MlpPolicy, MultiInputPolicy
from sb3_dnc.hyperparams_opt import variant_sampler
from sb3_dnc.methods import METHOD_PARTS, METHODS


class AutoPolicy(ActorCriticPolicy):
    """
    An actor-critic policy that becomes ``MultiInputPolicy`` for Dict observations and ``MlpPolicy`` otherwise.

    rl-zoo3 always passes ``policy`` to the algorithm, so the ``default`` entries of the hyperparameter files
    name this class (``policy: sb3_dnc.zoo.AutoPolicy``) to train on any Gymnasium env, goal envs included,
    without a YAML entry. The object built is one of :mod:`sb3_dnc.dnc.policies` (sb3-contrib TRPO's, with
    ``min_std``), never an ``AutoPolicy``.

    :param observation_space: observation space
    :param args: the remaining positional arguments of ``ActorCriticPolicy``
    :param kwargs: the keyword arguments of ``ActorCriticPolicy``
    """

    def __new__(cls, observation_space: spaces.Space, *args: Any, **kwargs: Any) -> ActorCriticPolicy:  # type: ignore[misc]
        policy_class = MultiInputPolicy if isinstance(observation_space, spaces.Dict) else MlpPolicy
        # an instance of another class: Python does not call AutoPolicy.__init__ on it again
        return policy_class(observation_space, *args, **kwargs)


@contextmanager
def command_line(program: str, argv: Sequence[str]) -> Iterator[None]:
    """
    ``sys.argv`` set to ``[program, *argv]`` while an rl-zoo3 script parses it, restored afterwards.

    :param program: the program name the script's usage messages show
    :param argv: the arguments
    """
    saved = sys.argv
    sys.argv = [program, *argv]
    try:
        yield
    finally:
        sys.argv = saved


def register() -> None:
    """Register every method of METHODS in rl-zoo3, and the DnC samplers for ``-optimize`` (idempotent)."""
    ALGOS.update(METHODS)
    for method, (variant, learner) in METHOD_PARTS.items():
        if variant is not None and learner.sampler is not None:  # baselines keep rl-zoo3's own samplers
            HYPERPARAMS_SAMPLER[method] = variant_sampler(learner.sampler, variant.tunes_penalty,
                                                          variant.tunes_distillation_period)
            HYPERPARAMS_CONVERTER[method] = learner.converter


#: what ``batched_env`` may set besides ``true``: the arguments of ``dnc_envs.batched.batched_vec_env_cls``
BATCHED_ENV_OPTIONS = ("backend", "device", "n_threads")


def batched_env_class(options: bool | dict[str, Any], env_id: str) -> Callable[..., Any]:
    """
    The ``vec_env_class`` of the hyperparameter ``batched_env``, checked before anything is built or compiled.

    rl-zoo3 passes a VecEnv class no arguments of its own, so the backend travels in the hyperparameter:
    ``batched_env: true`` (MuJoCo C's batch) or e.g. ``batched_env: {backend: warp, device: cuda}`` (MuJoCo Warp;
    on the command line ``-params "batched_env:dict(backend='warp', device='cuda')"``); any backend of
    ``dnc_envs.backends.BACKENDS`` by its name.

    :param options: True, or a dict of :data:`BATCHED_ENV_OPTIONS`
    :param env_id: the ``--env`` (one of the project's tasks)
    :return: ``batched_vec_env_cls``, with the options bound
    :raises ValueError: for another env, another value or an unknown option, backend or device
    """
    if not is_task(env_id):
        raise ValueError(f"batched_env needs one of the project's tasks ({', '.join(dnc_envs.TASKS)}), got --env {env_id}")
    if options is True:
        return batched_vec_env_cls
    if not isinstance(options, dict) or set(options) - set(BATCHED_ENV_OPTIONS):
        raise ValueError(f"batched_env: expected true or a dict of {', '.join(BATCHED_ENV_OPTIONS)}, got {options!r}")
    check_backend(options.get("backend", DEFAULT_BACKEND), options.get("device"), options.get("n_threads"))
    return functools.partial(batched_vec_env_cls, **options)


class ProjectExperimentManager(ExperimentManager):
    """
    rl-zoo3's ``ExperimentManager`` with one more hyperparameter: ``batched_env: true`` makes the training and
    evaluation envs of one of the project's tasks one batched VecEnv stepped by MuJoCo's threads
    (``dnc_envs.batched.batched_vec_env_cls``) instead of the ``--vec-env`` class, and ``batched_env: {backend:
    warp, device: cuda}`` one on MuJoCo Warp (:func:`batched_env_class`). Its monitor file, VecNormalize and
    wrappers are rl-zoo3's as usual.
    """

    def objective(self, trial: Any) -> float:
        """rl-zoo3's Optuna objective, with a sampled ``local_kwargs`` merged into the entry's (rl-zoo3 would
        replace the entry's whole: a sampled ``target_kl`` would drop the file's ``n_critic_updates``)."""
        sampler, entry = HYPERPARAMS_SAMPLER.get(self.algo), self._hyperparams.get("local_kwargs") or {}
        if sampler is None or not entry:
            return super().objective(trial)

        def merged(*args: Any) -> dict[str, Any]:
            sampled = sampler(*args)
            return {**sampled, "local_kwargs": {**entry, **sampled["local_kwargs"]}} if "local_kwargs" in sampled else sampled

        HYPERPARAMS_SAMPLER[self.algo] = merged
        try:
            return super().objective(trial)
        finally:
            HYPERPARAMS_SAMPLER[self.algo] = sampler

    def read_hyperparameters(self) -> tuple[dict[str, Any], dict[str, Any]]:
        """
        rl-zoo3's, with the ``local_kwargs`` of a stored trial (``--trial-id``) and of ``-params`` merged into the
        entry's key by key, later ones winning (rl-zoo3 alone replaces the entry's whole: a tuned ``target_kl`` would
        drop the file's ``n_critic_updates``).
        """
        self._file_local_kwargs = self._entry().get("local_kwargs") or {}
        self._given_local_kwargs = (self.custom_hyperparams or {}).get("local_kwargs")
        self._merge_given_local_kwargs(self._file_local_kwargs)
        return super().read_hyperparameters()

    def load_trial(self, storage: str, study_name: str, trial_id: int | None = None, convert: bool = True) -> dict[str, Any]:
        params = super().load_trial(storage, study_name, trial_id, convert)
        if convert and "local_kwargs" in params:
            params = {**params, "local_kwargs": {**self._file_local_kwargs, **params["local_kwargs"]}}
            self._merge_given_local_kwargs(params["local_kwargs"])
        return params

    def _merge_given_local_kwargs(self, under: dict[str, Any]) -> None:
        if self._given_local_kwargs is not None:
            self.custom_hyperparams = {**self.custom_hyperparams, "local_kwargs": {**under, **self._given_local_kwargs}}

    def _entry(self) -> dict[str, Any]:
        """The hyperparameter file's entry rl-zoo3 reads for the env (YAML files; {} for others)."""
        if not str(self.config).endswith((".yml", ".yaml")):
            return {}
        entries = yaml.safe_load(Path(self.config).read_text()) or {}
        return dict(entries.get(self.env_name.gym_id, entries.get("default")) or {})

    def _preprocess_hyperparams(self, hyperparams: dict[str, Any]) -> tuple[Any, ...]:
        options = hyperparams.pop("batched_env", False)
        if options:
            self.vec_env_class = batched_env_class(options, self.env_name.gym_id)
        return super()._preprocess_hyperparams(hyperparams)


@contextmanager
def project_experiment_manager() -> Iterator[None]:
    """rl-zoo3's ``train()`` builds a :class:`ProjectExperimentManager` while in this context."""
    saved = rl_zoo3.train.ExperimentManager
    rl_zoo3.train.ExperimentManager = ProjectExperimentManager
    try:
        yield
    finally:
        rl_zoo3.train.ExperimentManager = saved
