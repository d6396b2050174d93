"""The algorithm package (``sb3_dnc.dnc``) imports no task package: DnC works on any VecEnv."""

import ast
from pathlib import Path

import gymnasium as gym
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_dnc
from sb3_dnc.dnc.vec_env_factory import make_env_vec_env, register_vec_env_factory

CORE = Path(sb3_dnc.__file__).parent / "dnc"


def imported_modules(path: Path) -> set[str]:
    """The top-level names of every module a file imports (at module level or inside functions)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module.split(".")[0])
    return names


@pytest.mark.parametrize("path", sorted(CORE.glob("*.py")), ids=lambda path: path.name)
def test_the_algorithm_package_imports_no_task_package_and_no_simulator(path):
    assert not imported_modules(path) & {"dnc_envs", "mujoco", "mujoco_warp", "dm_control"}


def test_a_task_package_registers_its_factory_and_other_ids_get_make_vec_env():
    made = []

    def factory(spec, n_envs, seed):
        made.append((spec.id, n_envs, seed))
        return DummyVecEnv([lambda: gym.make(spec)] * n_envs)

    gym.register("FactoryProbe-v0", entry_point="gymnasium.envs.classic_control:PendulumEnv", max_episode_steps=5)
    try:
        register_vec_env_factory(["FactoryProbe-v0"], factory)
        venv = make_env_vec_env("FactoryProbe-v0", 3, seed=7)
        assert made == [("FactoryProbe-v0", 3, 7)] and venv.num_envs == 3
        other = make_env_vec_env("Pendulum-v1", 2, seed=0)
        assert isinstance(other, DummyVecEnv) and other.num_envs == 2 and len(made) == 1
    finally:
        gym.registry.pop("FactoryProbe-v0")


def test_the_project_tasks_get_the_batched_vec_env():
    from dnc_envs.batched import BatchedVecEnv

    venv = make_env_vec_env("Catching-v0", 2, seed=0)
    assert isinstance(venv.venv, BatchedVecEnv)  # under VecMonitor
    venv.close()
