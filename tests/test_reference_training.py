"""The collaborators' layout (local_kwargs, distillation_kwargs, StackedCriticFit, CentralRL, CentralSchedule) trains
what the flat-argument layout trained: the parameters after 3 iterations equal those that layout's code computed
(``tests/data/reference_parameters.npz``, made at commit 16d1edf by ``tests/data/make_reference.py``), but for the
central policy's own RL step, whose rollouts are whole episodes since; and the models it saved load and continue."""

from pathlib import Path

import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env

from sb3_dnc import DnC
from sb3_dnc.methods import Distral
from tests.point_env import PointGoalEnv

DATA = Path(__file__).parent / "data"
COMMON = dict(n_steps=32, n_partition_samples=400, distillation_period=2, policy_kwargs=dict(net_arch=[16, 16]),
              seed=3)
DISTILLATION = dict(n_epochs=2, batch_size=64)
TRPO = dict(n_critic_updates=2, batch_size=32, target_kl=0.02)
# each case as the flat layout's make_reference.py gave it, in the current arguments
CASES = {
    "trpo": (DnC, dict(local_kwargs=TRPO, distillation_kwargs=DISTILLATION), False),
    "trpo_concurrent": (DnC, dict(local_kwargs=TRPO, distillation_kwargs=DISTILLATION), True),
    "ppo": (DnC, dict(local_learner="ppo", local_kwargs=dict(n_epochs=2, batch_size=32), learning_rate=3e-4,
                      distillation_kwargs=DISTILLATION), None),
    "a2c": (DnC, dict(local_learner="a2c", distillation_kwargs=DISTILLATION), None),
    "trpo_authors": (DnC, dict(local_kwargs=dict(TRPO, kl_direction="old_new", cg_max_steps=5), central_rl=True,
                               penalty_form="authors",
                               distillation_kwargs=dict(DISTILLATION, between_distillations="authors",
                                                        first_distillation="authors", history=2, loss="kl")), False),
    "ppo_central_rl": (DnC, dict(local_learner="ppo", local_kwargs=dict(n_epochs=2, batch_size=32),
                                 central_rl=dict(n_steps=8), distillation_kwargs=DISTILLATION), None),
    "distral": (Distral, dict(local_kwargs=TRPO, distillation_kwargs=dict(DISTILLATION, learning_rate=5e-4)), False),
}


@pytest.fixture(scope="module")
def reference():
    return np.load(DATA / "reference_parameters.npz")


def parameters(model: DnC) -> dict[str, np.ndarray]:
    out = {f"central/{key}": value.numpy() for key, value in model.policy.state_dict().items()}
    for i, local in enumerate(model.local_policies):
        out |= {f"local{i}/{key}": value.numpy() for key, value in local.state_dict().items()}
    return out


def assert_reference(model: DnC, name: str, reference) -> None:
    expected = {key[len(name) + 1:]: reference[key] for key in reference.files if key.startswith(name + "/")}
    assert int(expected.pop("num_timesteps")) == model.num_timesteps
    got = parameters(model)
    assert sorted(got) == sorted(expected)
    for key, value in expected.items():  # float32 arithmetic in the same order: equal to the bit
        np.testing.assert_array_equal(got[key], value, err_msg=f"{name}: {key}")


# trained otherwise since: the central policy's rollouts are whole episodes (issue 31; tests/test_central_rl.py), where
# the flat layout's were cut at n_steps per slot; their saved models still load as they were (below)
CHANGED_SINCE = {"trpo_authors", "ppo_central_rl"}


@pytest.mark.parametrize("name", sorted(set(CASES) - CHANGED_SINCE))
def test_three_iterations_give_the_flat_layouts_parameters(name, reference):
    cls, kwargs, concurrent = CASES[name]
    model = cls("MlpPolicy", make_vec_env(PointGoalEnv, n_envs=4, seed=0), **COMMON, **kwargs)
    model.critic_fit.concurrent = concurrent
    model.learn(3 * model.samples_per_iteration)
    assert model._n_updates == 3
    assert_reference(model, name, reference)


@pytest.mark.parametrize("name", ["trpo", "trpo_authors", "ppo"])
def test_a_model_saved_with_the_flat_layout_loads_into_the_current_one(name, reference):
    cls, kwargs, _ = CASES[name]
    loaded = DnC.load(DATA / f"dnc_flat_layout_{name}.zip", env=make_vec_env(PointGoalEnv, n_envs=4, seed=1))
    assert_reference(loaded, name, reference)  # every weight as saved
    assert loaded.local_learner == kwargs.get("local_learner", "trpo")
    assert loaded.local_kwargs == kwargs["local_kwargs"] and loaded.central_rl == kwargs.get("central_rl", False)
    # the flat layout saved every distillation setting; those the case set are among them
    assert kwargs["distillation_kwargs"].items() <= loaded.distillation_kwargs.items()
    assert not hasattr(loaded, "target_kl") and not hasattr(loaded, "distillation_epochs")
    before = loaded.num_timesteps
    loaded.learn(loaded.samples_per_iteration, reset_num_timesteps=False)  # and learning continues
    assert loaded.num_timesteps == before + loaded.samples_per_iteration
