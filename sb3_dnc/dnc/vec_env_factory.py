"""How DnC makes its VecEnv from an env id: a factory that a task package registers, else SB3's ``make_vec_env``.

The algorithm knows no task. A package whose tasks have a faster VecEnv than a DummyVecEnv of Gymnasium envs
(the project's ``dnc_envs``, whose tasks step in one batched VecEnv) registers a factory for its ids; every
other id gets ``make_vec_env``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from functools import partial

import gymnasium as gym
from gymnasium.envs.registration import EnvSpec
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnv

#: (the env's spec, the number of envs, the seed of the first) -> the VecEnv
VecEnvFactory = Callable[[EnvSpec, int, "int | None"], VecEnv]

_FACTORIES: dict[str, VecEnvFactory] = {}


def register_vec_env_factory(env_ids: Iterable[str], factory: VecEnvFactory) -> None:
    """
    Make the VecEnv of these ids with ``factory`` (a later registration of an id replaces an earlier one).

    :param env_ids: Gymnasium ids
    :param factory: called as ``factory(spec, n_envs, seed)``; env ``k`` should start from ``seed + k``
    """
    for env_id in env_ids:
        _FACTORIES[env_id] = factory


def make_env_vec_env(env: str | EnvSpec, n_envs: int, seed: int | None = None) -> VecEnv:
    """
    The VecEnv of an id or spec: its registered factory's, else SB3's ``make_vec_env`` (a DummyVecEnv).

    :param env: a Gymnasium id or ``EnvSpec`` (with its keyword arguments)
    :param n_envs: number of environments
    :param seed: seed of the first environment (the others get seed + k)
    :return: the VecEnv
    """
    env_id = env.split(":")[-1] if isinstance(env, str) else env.id  # "module:Id" imports the module in gym.make
    factory = _FACTORIES.get(env_id)
    if factory is not None:
        return factory(gym.spec(env_id) if isinstance(env, str) else env, n_envs, seed)
    return make_vec_env(env if isinstance(env, str) else partial(gym.make, env), n_envs=n_envs, seed=seed)
