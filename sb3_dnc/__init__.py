"""sb3-dnc: Divide-and-Conquer Reinforcement Learning as a Stable-Baselines3 plugin.

The plugin layer: it registers the paper's tasks with Gymnasium, makes their VecEnv the batched one (MuJoCo's
threads), installs their shipped budgets as ``DnC.learn()``'s default, and exports the algorithm
(:mod:`sb3_dnc.dnc`) with the registry of methods (:mod:`sb3_dnc.methods`).
"""

import dnc_envs  # registers the paper's tasks with Gymnasium

from sb3_dnc import dnc, shipped  # noqa: F401  (shipped installs the tasks' budgets as learn()'s default)
from sb3_dnc.dnc import *  # noqa: F403  (the public API is the algorithm package's)
from sb3_dnc.dnc.vec_env_factory import register_vec_env_factory
from sb3_dnc.methods import LEARNERS, METHODS, LearnerEntry, register_learner


def _make_task_vec_env(spec, n_envs: int, seed: int | None):
    """The project's tasks step in one batched VecEnv (MuJoCo's threads), so DnC("Picking-v0") makes that."""
    return dnc_envs.make_batched_vec_env(spec, n_envs, seed=seed)


register_vec_env_factory(dnc_envs.TASKS, _make_task_vec_env)

__version__ = "0.1.0"

__all__ = [*dnc.__all__, "LEARNERS", "METHODS", "LearnerEntry", "__version__", "register_learner"]
