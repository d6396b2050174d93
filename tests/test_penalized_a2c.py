"""The penalized A2C learner: equal to SB3's A2C without a penalty; the penalty's gradient joins A2C's step
(checked in closed form with plain SGD); a non-finite step is skipped."""

import copy

import numpy as np
import pytest
import torch as th
from stable_baselines3 import A2C
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from torch.nn.utils import parameters_to_vector

from sb3_dnc.dnc.penalized_a2c import PenalizedA2C
from tests.point_env import PointGoalEnv

N_ENVS, N_STEPS = 2, 16
HYPERPARAMETERS = dict(n_steps=N_STEPS, policy_kwargs=dict(net_arch=[32, 32]))
# plain SGD and no clipping: an update moves every parameter by -lr * its gradient
SGD = dict(learning_rate=0.01, max_grad_norm=1e9,
           policy_kwargs=dict(net_arch=[32, 32], optimizer_class=th.optim.SGD, optimizer_kwargs={}))


class CollectOnly(A2C):
    """SB3's A2C whose ``learn`` fills the rollout buffer and makes no update."""

    def train(self) -> None:
        pass


def collected(seed: int = 0, discrete: bool = False, **settings):
    env = make_vec_env(PointGoalEnv, n_envs=N_ENVS, seed=seed, env_kwargs=dict(discrete=discrete))
    source = CollectOnly("MlpPolicy", env, seed=seed, **{**HYPERPARAMETERS, **settings})
    source.learn(N_ENVS * N_STEPS)
    return env, source.rollout_buffer


def pair(discrete: bool = False, **settings) -> tuple[A2C, PenalizedA2C]:
    """SB3's A2C and the penalized learner, from the same seed, each with a copy of the same rollout."""
    env, buffer = collected(0, discrete, **settings)
    a2c = A2C("MlpPolicy", env, seed=0, **{**HYPERPARAMETERS, **settings})
    learner = PenalizedA2C.for_context("MlpPolicy", env.observation_space, env.action_space, N_ENVS, seed=0,
                                       **{**HYPERPARAMETERS, **settings})
    for model in (a2c, learner):
        model.rollout_buffer = copy.deepcopy(buffer)
        model.set_logger(configure(None, []))
    return a2c, learner


def parameters(model) -> th.Tensor:
    return parameters_to_vector(model.policy.parameters()).detach().clone()


@pytest.mark.parametrize("discrete", [False, True])
def test_without_penalty_one_update_equals_sb3_a2c(discrete):
    a2c, learner = pair(discrete)
    assert th.equal(parameters(a2c), parameters(learner))
    for model in (a2c, learner):
        np.random.seed(1)  # the order the buffer hands the batch in (a permutation)
        model.train()
    assert th.equal(parameters(a2c), parameters(learner))
    assert not th.equal(parameters(a2c), parameters(pair(discrete)[0]))  # a real step


def test_the_penalty_gradient_joins_the_step():
    weight = 3.0
    plain, penalized = pair(**SGD)
    log_std_before = penalized.policy.log_std.detach().clone()
    np.random.seed(1)
    plain.train()
    np.random.seed(1)
    # d/d(log_std) of weight * sum(log_std) is weight in every dimension; nothing else depends on it
    penalized.train(penalty=lambda policy: weight * policy.log_std.sum())
    expected = plain.policy.log_std.detach() - SGD["learning_rate"] * weight
    np.testing.assert_allclose(penalized.policy.log_std.detach(), expected, rtol=0, atol=1e-6)
    assert not th.allclose(penalized.policy.log_std.detach(), log_std_before)
    others = [name for name, _ in penalized.policy.named_parameters() if name != "log_std"]
    for name in others:
        assert th.equal(dict(plain.policy.named_parameters())[name], dict(penalized.policy.named_parameters())[name])
    assert penalized.logger.name_to_value["train/penalty"] == pytest.approx(weight * log_std_before.sum().item())


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_a_nonfinite_penalty_skips_the_step_and_parameters_stay(bad):
    _, learner = pair()
    before = parameters(learner)
    with pytest.warns(RuntimeWarning, match="Non-finite gradient"):
        learner.train(penalty=lambda policy: bad * policy.log_std.sum())
    assert th.equal(parameters(learner), before)
    assert learner.logger.name_to_value["train/nonfinite_rejections"] == 1
