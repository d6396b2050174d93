"""The layers run one way: core (``sb3_dnc.dnc``) <- registry (``methods``) <- shipped hyperparameters <- zoo <- command
lines. Read statically from every import of every module (function-level ones included), so a lazy import inside a
function cannot hide a dependency or a circle."""

import ast
import graphlib
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import pytest
from stable_baselines3.common.vec_env import DummyVecEnv

import sb3_dnc
from sb3_dnc.dnc.vec_env_factory import make_env_vec_env, register_vec_env_factory

PACKAGE = Path(sb3_dnc.__file__).parent
#: what the core may never import, at any level
FORBIDDEN_IN_CORE = {"dnc_envs", "mujoco", "mujoco_warp", "warp", "dm_control", "rl_zoo3", "optuna", "ray"}
#: the layers, lowest first: a module may import its own layer's and lower layers' modules only
LAYERS = [["sb3_dnc.dnc"], ["sb3_dnc.hyperparams_opt", "sb3_dnc.methods"], ["sb3_dnc.configurations", "sb3_dnc.shipped"],
          ["sb3_dnc.zoo"], ["sb3_dnc.train", "sb3_dnc.enjoy", "sb3_dnc.benchmark"]]


def module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path) -> set[str]:
    """The full names of every module a file imports, relative imports resolved, at any depth of the file."""
    name = module_name(path)
    return imports_of(path.read_text(), name if path.name == "__init__.py" else name.rpartition(".")[0])


def imports_of(source: str, package: str) -> set[str]:
    """The full names of every module a source imports; relative imports resolved from ``package``."""
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                base = f"{anchor}.{base}" if base else anchor
            submodules = {f"{base}.{alias.name}" for alias in node.names} & set(MODULES)
            found |= submodules  # `from pkg import module` imports the module (its package's __init__ runs anyway)
            if len(submodules) < len(node.names):
                found.add(base)
    return found


MODULES = {module_name(path): path for path in sorted(PACKAGE.rglob("*.py"))}


def project_imports(module: str) -> set[str]:
    """The project modules a module imports (a package's name stands for its __init__)."""
    return {name for name in imports(MODULES[module]) if name in MODULES and name != module}


def layer_of(module: str) -> int:
    for rank, prefixes in enumerate(LAYERS):
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return rank
    raise AssertionError(f"{module} is in no layer of LAYERS: add it")


def test_the_import_reader_resolves_relative_and_function_level_imports():
    source = ("import os\n\ndef f():\n    from sb3_dnc import methods\n    from . import contexts\n"
              "    from ..shipped import task_id\n    import rl_zoo3.train\n")
    found = imports_of(source, "sb3_dnc.dnc")
    assert {"os", "sb3_dnc.methods", "sb3_dnc.dnc.contexts", "sb3_dnc.shipped", "rl_zoo3.train"} <= found


@pytest.mark.parametrize("module", sorted(m for m in MODULES if m.startswith("sb3_dnc.dnc")))
def test_the_core_imports_nothing_outside_itself_at_any_level(module):
    names = imports(MODULES[module])
    outside = sorted(n for n in names if n.startswith("sb3_dnc") and not n.startswith("sb3_dnc.dnc"))
    assert not outside, f"{module} imports {outside}"
    assert not {n.split(".")[0] for n in names} & FORBIDDEN_IN_CORE


@pytest.mark.parametrize("module", sorted(m for m in MODULES if m != "sb3_dnc"))
def test_every_module_imports_its_own_layer_or_lower_ones(module):
    higher = sorted(n for n in project_imports(module) if n != "sb3_dnc" and layer_of(n) > layer_of(module))
    assert not higher, f"{module} (layer {layer_of(module)}) imports higher layers: {higher}"


def test_there_is_no_import_circle_in_the_package():
    graph = {module: project_imports(module) for module in MODULES}
    tuple(graphlib.TopologicalSorter(graph).static_order())  # raises CycleError naming the circle


def test_the_built_in_learners_resolve_with_the_core_alone():
    """DnC's default learner is registered by the core itself: no registry of methods, zoo or task is imported."""
    code = "\n".join([
        "import sys",  # sb3_dnc as a bare package: its __init__ (the plugin layer) does not run
        "sys.modules['sb3_dnc'] = type(sys)('sb3_dnc')",
        f"sys.modules['sb3_dnc'].__path__ = [{str(PACKAGE)!r}]",
        "from sb3_dnc.dnc import LOCAL_LEARNERS, DnC",
        "assert sorted(LOCAL_LEARNERS) == ['a2c', 'ppo', 'trpo'], LOCAL_LEARNERS",
        "assert DnC.default_local_learner in LOCAL_LEARNERS",
        "loaded = {m.split('.')[0] for m in sys.modules}",
        f"print(sorted(loaded & {FORBIDDEN_IN_CORE!r}), 'sb3_dnc.methods' in sys.modules)",
    ])
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[] False"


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
