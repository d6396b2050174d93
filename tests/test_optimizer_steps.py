"""The local learners' and the distiller's optimizers step every tensor in one foreach call (torch's default on CPU is
a loop over them), with the same arithmetic to the bit, and a user's own choice is kept."""

import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_dnc import DnC
from tests.point_env import PointGoalEnv

SMALL = dict(n_steps=32, n_partition_samples=200, distillation_period=1, policy_kwargs=dict(net_arch=[16, 16]),
             seed=1)


def model(learner: str, **policy_kwargs) -> DnC:
    kwargs = dict(SMALL, policy_kwargs=dict(SMALL["policy_kwargs"], **policy_kwargs))
    local_kwargs = dict(n_epochs=2, batch_size=16) if learner == "ppo" else {}
    return DnC("MlpPolicy", make_vec_env(PointGoalEnv, n_envs=4, seed=0), local_learner=learner,
               local_kwargs=local_kwargs, **kwargs)


def foreach(optimizer: th.optim.Optimizer) -> set:
    return {group.get("foreach") for group in optimizer.param_groups}


@pytest.mark.parametrize("learner", ["trpo", "ppo"])  # A2C's RMSpropTFLike has no such option
def test_the_optimizers_step_in_one_call_and_train_to_the_same_bits(learner):
    default = model(learner)
    assert all(foreach(local.optimizer) == {True} for local in default.local_policies)
    assert foreach(default.distiller.optimizer) == {True}
    default.learn(3 * default.samples_per_iteration)  # built and trained before the next is built: the same RNG draws
    # the per-tensor loop, with SB3's own Adam settings (eps 1e-5, which it sets only without optimizer_kwargs)
    loop = model(learner, optimizer_kwargs=dict(eps=1e-5, foreach=False))
    assert all(foreach(local.optimizer) == {False} for local in loop.local_policies)  # the user's choice stays
    loop.distiller.optimizer.param_groups[0]["foreach"] = False
    loop.learn(3 * loop.samples_per_iteration)
    for a, b in zip(default.local_policies.parameters(), loop.local_policies.parameters(), strict=True):
        assert th.equal(a, b)
    assert all(th.equal(a, b) for a, b in zip(default.policy.parameters(), loop.policy.parameters(), strict=True))
