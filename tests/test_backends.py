"""The registry of physics backends (``dnc_envs.backends``): a backend registered there is one the batched VecEnv
builds and steps, the benchmark grid accepts and sizes its trials for, with nothing else to change."""

from __future__ import annotations

import re

import gymnasium as gym
import numpy as np
import pytest
from dnc_envs import make_batched_vec_env
from dnc_envs.backends import BACKENDS, Backend, check_backend, register_backend, unregister_backend
from dnc_envs.simulation import BatchSimulation

from sb3_dnc.benchmark.__main__ import run_parser
from sb3_dnc.benchmark.grid import GridSpec
from sb3_dnc.benchmark.trial import check_placement

TASK = "Catching-v0"


@pytest.fixture
def toy():
    """A backend "toy": MuJoCo C's batch on one thread under another name, recording the simulations it builds."""
    built = []

    def make_simulation(model, n, readout, *, n_threads, device):
        built.append((n, n_threads, device))
        return BatchSimulation(model, n, readout, 1)

    register_backend(Backend(name="toy", label="Toy", description="MuJoCo C on one thread, for tests",
                             make_simulation=make_simulation))
    try:
        yield built
    finally:
        unregister_backend("toy")


def test_a_registered_backend_builds_and_steps_the_batched_env(toy):
    venv = make_batched_vec_env(TASK, 3, seed=5, backend="toy")
    reference = make_batched_vec_env(TASK, 3, seed=5, n_threads=1)  # MuJoCo C, the same physics
    assert toy == [(3, None, None)]  # built once, for 3 slots; no thread count, no device
    assert venv.unwrapped.backend.name == "toy" and venv.unwrapped.n_threads is None
    start = venv.reset()
    np.testing.assert_array_equal(start, reference.reset())
    rng = np.random.default_rng(0)
    for _ in range(5):
        actions = rng.uniform(-1, 1, (3, *venv.action_space.shape))
        obs, rewards, dones, _ = venv.step(actions)
        expected_obs, expected_rewards, expected_dones, _ = reference.step(actions)
        np.testing.assert_array_equal(obs, expected_obs)
        np.testing.assert_array_equal(rewards, expected_rewards)
        np.testing.assert_array_equal(dones, expected_dones)
    assert not np.allclose(obs, start)  # the slots moved: the toy's simulation stepped them
    venv.close()
    reference.close()


def test_a_registered_backend_is_checked_from_its_entry(toy):
    with pytest.raises(ValueError, match=re.escape("n_threads=2 sets MuJoCo C's thread pool (backend='mujoco')")):
        check_backend("toy", None, 2)
    with pytest.raises(ValueError, match=re.escape("device='cuda' is a choice of backend='warp'; backend='toy' runs")):
        check_backend("toy", "cuda", None)
    assert check_backend("toy", "cpu", None) is None


def test_the_grid_accepts_a_registered_backend(toy):
    check_placement([TASK], "toy", "cpu")
    with pytest.raises(ValueError, match="--backend toy runs the project's tasks .* only, not Pendulum-v1"):
        check_placement(["Pendulum-v1", TASK], "toy", "cpu")
    spec = GridSpec(tasks=[TASK], methods=["dnc"], seeds=[0], budget="smoke", backend="toy")
    spec.validate()
    assert spec.resources == {"cpu": 1}
    args = run_parser().parse_args(["--tasks", TASK, "--backend", "toy", "--out", "unused"])
    assert args.backend == "toy"
    assert "toy: MuJoCo C on one thread, for tests" in " ".join(run_parser().format_help().split())


def test_unregistered_backends_are_unknown():
    register_backend(Backend(name="toy", label="Toy", description="", make_simulation=lambda *a, **k: None))
    with pytest.raises(ValueError, match="A backend named 'toy' is registered already"):
        register_backend(Backend(name="toy", label="Toy", description="", make_simulation=lambda *a, **k: None))
    unregister_backend("toy")
    assert list(BACKENDS) == ["mujoco", "warp"]
    with pytest.raises(ValueError, match="backend must be one of 'mujoco', 'warp', got 'toy'"):
        make_batched_vec_env(TASK, 2, backend="toy")
    with pytest.raises(ValueError, match="Unknown backend 'toy'"):
        check_placement([TASK], "toy", "cpu")
    with pytest.raises(ValueError, match="default backend 'mujoco' cannot be unregistered"):
        unregister_backend("mujoco")


def test_a_backend_on_a_device_adds_what_it_needs_to_a_trials_resources():
    """The trial's own needs (a core, a GPU for a CUDA model) and the backend's, each the larger of the two."""
    register_backend(Backend(
        name="chip", label="Chip", description="", make_simulation=lambda *a, **k: None,
        devices=re.compile(r"cpu|cuda"), resources=lambda device: {"gpu": 0.5, "chip": 2} if device == "cuda" else {},
    ))
    try:
        assert GridSpec(tasks=[TASK], backend="chip", device="cuda").resources == {"cpu": 1, "gpu": 1, "chip": 2}
        assert GridSpec(tasks=[TASK], backend="chip", device="cpu").resources == {"cpu": 1}
        # a backend without devices runs beside a CUDA model on the CPU: the model's GPU only
        assert GridSpec(tasks=[TASK], device="cuda").resources == {"cpu": 1, "gpu": 1}
    finally:
        unregister_backend("chip")


def test_the_gymnasium_envs_simulation_puts_its_slot_into_another_model_and_data():
    """``slot_model_and_data`` of the Gymnasium env's one-slot simulation: the staircase its episode drew (the model
    fields it set) and its state, into another env's model and data."""
    env, other = gym.make("Stairs-v0").unwrapped, gym.make("Stairs-v0").unwrapped
    env.reset(seed=0)
    other.reset(seed=1)  # another staircase and start
    assert not np.array_equal(env.model.geom_pos, other.model.geom_pos)
    assert not np.array_equal(env.data.qpos, other.data.qpos)
    env._episodes.sim.slot_model_and_data(0, other.model, other.data)
    for name in ("geom_pos", "geom_size", "geom_rbound", "geom_aabb", "bvh_aabb"):
        np.testing.assert_array_equal(getattr(other.model, name), getattr(env.model, name), err_msg=name)
    for name in ("qpos", "qvel", "xpos", "geom_xpos"):
        np.testing.assert_array_equal(getattr(other.data, name), getattr(env.data, name), err_msg=name)
    env.close()
    other.close()
