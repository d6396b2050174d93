"""``distillation_kwargs=dict(reset_optimizer=True)``: a reset also clears the moments the locals' optimizers keep for
their actors, and only those; by default they stay."""

import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_dnc import DnC
from sb3_dnc.dnc.policies import actor_parameters
from tests.point_env import PointGoalEnv


def trained(reset_optimizer: bool | None) -> DnC:
    distillation = dict(n_epochs=1) if reset_optimizer is None else dict(n_epochs=1, reset_optimizer=reset_optimizer)
    model = DnC("MlpPolicy", make_vec_env(PointGoalEnv, n_envs=4, seed=0), local_learner="ppo", n_steps=32,
                local_kwargs=dict(n_epochs=1, batch_size=32), distillation_period=2, distillation_kwargs=distillation,
                n_partition_samples=200, policy_kwargs=dict(net_arch=[8]), seed=0)
    model.learn(2 * model.samples_per_iteration)  # the reset after iteration 2 is the run's last act
    return model


def test_a_reset_clears_the_actors_moments_and_keeps_the_critics():
    cleared = trained(True)
    for local in cleared.local_policies:
        actor = {id(param) for param in actor_parameters(local)}
        critic = [param for param in local.parameters() if id(param) not in actor]
        assert not any(param in local.optimizer.state for param in actor_parameters(local))
        assert all(float(local.optimizer.state[param]["step"]) == 2 for param in critic)  # one step per iteration
    kept = trained(None)  # the default keeps every moment
    for local in kept.local_policies:
        assert all(float(local.optimizer.state[param]["step"]) == 2 for param in local.parameters())
    # the reset itself is the same: every local actor equals the central one
    for local in cleared.local_policies:
        assert all(th.equal(a, b) for a, b in zip(actor_parameters(local), actor_parameters(cleared.policy)))


def test_reset_optimizer_must_be_a_bool():
    with pytest.raises(ValueError, match="reset_optimizer must be True or False"):
        DnC("MlpPolicy", make_vec_env(PointGoalEnv, n_envs=4, seed=0), distillation_kwargs=dict(reset_optimizer=1))
