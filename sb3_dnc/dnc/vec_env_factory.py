"""How DnC makes its VecEnv from an env id: a factory that a task package registers, else SB3's ``make_vec_env``.

The algorithm knows no task. A package whose tasks have a faster VecEnv than a DummyVecEnv of Gymnasium envs
(the project's ``dnc_envs``, whose tasks step in one batched VecEnv) registers a factory for its ids; every
other id gets ``make_vec_env``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from functools import partial
from typing import Any

import gymnasium as gym
from gymnasium.envs.registration import EnvSpec
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv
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


def make_env_vec_env(env: GymEnv | str | EnvSpec, n_envs: int, seed: int | None = None) -> GymEnv:
    """
    The VecEnv of an id, a spec or an Env made from one: its registered factory's, else SB3's ``make_vec_env`` (a
    DummyVecEnv); any other env (a VecEnv, an Env without a spec) is returned as given.

    :param env: a Gymnasium id (``"module:Id"`` imports the module), ``EnvSpec`` or Env, or a VecEnv
    :param n_envs: number of environments
    :param seed: seed of the first environment (the others get seed + k)
    :return: the VecEnv
    """
    if isinstance(env, gym.Env):
        if env.spec is None:
            return env
        env = env.spec
    if not isinstance(env, str | EnvSpec):
        return env
    env_id = env.split(":")[-1] if isinstance(env, str) else env.id
    factory = _FACTORIES.get(env_id)
    if factory is not None:
        return factory(gym.spec(env_id) if isinstance(env, str) else env, n_envs, seed)
    return make_vec_env(env if isinstance(env, str) else partial(gym.make, env), n_envs=n_envs, seed=seed)


def is_policy(policy: Any, aliases: dict[str, type[BasePolicy]]) -> bool:
    """Whether an algorithm's first argument names a policy (an alias or a class) rather than an env."""
    return (isinstance(policy, str) and policy in aliases) or (isinstance(policy, type) and issubclass(policy, BasePolicy))
