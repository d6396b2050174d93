"""The std floor of the TRPO policies (rllab's ``min_std``): the distribution's std is max(exp(log_std), min_std),
the parameter is not clipped and gets no gradient below the floor, the floor survives save/load, bad values raise."""

import math

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from sb3_contrib import TRPO
from sb3_contrib.trpo import policies as contrib_policies
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.policies import ActorCriticCnnPolicy, MultiInputActorCriticPolicy

from sb3_dnc.dnc.policies import CnnPolicy, MlpPolicy, MultiInputPolicy, gaussian_log_std
from tests.point_env import PointGoalEnv

OBS_SPACE, ACTION_SPACE = spaces.Box(-5, 5, (4,)), spaces.Box(-1, 1, (3,))
MEAN = np.array([0.5, -1.0, 2.0])
# log-stds below, above and below the floor 0.1 (exp: 0.01, 1.65, 0.05)
LOG_STD = np.log([0.01, 1.65, 0.05])


def constant_policy(min_std=0.1, log_std=LOG_STD, policy_class=MlpPolicy, **kwargs):
    """A policy whose action mean is MEAN on every state (no hidden layers, zero weights) with a log-std set by hand."""
    policy = policy_class(OBS_SPACE, ACTION_SPACE, lambda _: 1e-3, net_arch=[], min_std=min_std, **kwargs)
    with th.no_grad():
        policy.action_net.weight.zero_()
        policy.action_net.bias.copy_(th.as_tensor(MEAN))
        policy.log_std.copy_(th.as_tensor(log_std))
    return policy


def gaussian_log_density(actions, mean, std):
    """log N(actions; mean, diag(std^2)), by hand."""
    z = (actions - mean) / std
    return (-0.5 * z**2 - np.log(std) - 0.5 * math.log(2 * math.pi)).sum(-1)


def test_distribution_std_is_the_floored_std_elementwise():
    policy = constant_policy(min_std=0.1)
    obs = th.randn(5, 4)
    with th.no_grad():
        distribution = policy.get_distribution(obs).distribution
    np.testing.assert_allclose(distribution.stddev.numpy(), np.tile([0.1, 1.65, 0.1], (5, 1)), rtol=1e-6)
    np.testing.assert_allclose(distribution.mean.numpy(), np.tile(MEAN, (5, 1)), rtol=1e-6)
    np.testing.assert_allclose(policy.floored_log_std.detach().numpy(), np.log([0.1, 1.65, 0.1]), rtol=1e-6)
    np.testing.assert_allclose(policy.log_std.detach().numpy(), LOG_STD, rtol=1e-6)  # the parameter is not clipped


def test_every_path_to_the_distribution_is_floored():
    policy = constant_policy(min_std=0.1)
    obs = th.randn(4000, 4)
    actions = th.as_tensor(np.random.default_rng(0).normal(MEAN, 1.0, (6, 3)), dtype=th.float32)
    expected = gaussian_log_density(actions.numpy(), MEAN, np.array([0.1, 1.65, 0.1]))
    with th.no_grad():
        _, log_prob, _ = policy.evaluate_actions(obs[:6], actions)
        sampled, _, forward_log_prob = policy(obs)
    np.testing.assert_allclose(log_prob.numpy(), expected, rtol=1e-5)
    # the forward's own samples are spread by the floored std; their log-probs are the density at them
    np.testing.assert_allclose(sampled.std(0).numpy(), [0.1, 1.65, 0.1], rtol=0.05)
    np.testing.assert_allclose(forward_log_prob.numpy(),
                               gaussian_log_density(sampled.numpy(), MEAN, np.array([0.1, 1.65, 0.1])), rtol=1e-5,
                               atol=1e-5)


def test_log_prob_gradient_is_zero_below_the_floor():
    policy = constant_policy(min_std=0.1, log_std=np.log([0.01, 1.0, 1.0]))
    actions = np.array([[1.5, 0.0, 2.5], [0.0, -3.0, 2.0]])
    log_prob = policy.get_distribution(th.zeros(2, 4)).log_prob(th.as_tensor(actions, dtype=th.float32)).sum()
    (grad,) = th.autograd.grad(log_prob, policy.log_std)
    # d/d(log sigma) log N(a; mu, sigma) = ((a - mu) / sigma)^2 - 1, with sigma = 1 for the unfloored dimensions
    expected_unfloored = ((actions[:, 1:] - MEAN[1:]) ** 2 - 1).sum(0)
    assert grad[0].item() == 0.0
    np.testing.assert_allclose(grad[1:].numpy(), expected_unfloored, rtol=1e-5)
    assert abs(grad[1].item()) > 0.1


def test_without_a_floor_the_policy_is_sb3_contrib_s():
    policy = constant_policy(min_std=None)
    reference = contrib_policies.MlpPolicy(OBS_SPACE, ACTION_SPACE, lambda _: 1e-3, net_arch=[])
    with th.no_grad():
        reference.log_std.copy_(th.as_tensor(LOG_STD))
        std = policy.get_distribution(th.zeros(1, 4)).distribution.stddev
    np.testing.assert_allclose(std.numpy()[0], np.exp(LOG_STD), rtol=1e-6)
    th.testing.assert_close(gaussian_log_std(policy), policy.log_std)
    th.testing.assert_close(gaussian_log_std(reference), reference.log_std)  # any SB3 policy: its parameter


def test_gaussian_log_std_reads_the_floor():
    np.testing.assert_allclose(gaussian_log_std(constant_policy(min_std=0.1)).detach().numpy(),
                               np.log([0.1, 1.65, 0.1]), rtol=1e-6)


@pytest.mark.parametrize(
    "policy_class, sb3_class, obs_space",
    [
        (CnnPolicy, ActorCriticCnnPolicy, spaces.Box(0, 255, (1, 36, 36), np.uint8)),
        (MultiInputPolicy, MultiInputActorCriticPolicy, spaces.Dict({"a": spaces.Box(-1, 1, (2,)),
                                                                      "b": spaces.Box(-1, 1, (3,))})),
    ],
)
def test_cnn_and_multi_input_policies_are_floored(policy_class, sb3_class, obs_space):
    policy = policy_class(obs_space, ACTION_SPACE, lambda _: 1e-3, min_std=0.1)
    assert isinstance(policy, sb3_class)
    with th.no_grad():
        policy.log_std.copy_(th.as_tensor(LOG_STD))
        obs = {key: th.as_tensor(space.sample())[None] for key, space in obs_space.spaces.items()} \
            if isinstance(obs_space, spaces.Dict) else th.as_tensor(obs_space.sample())[None]
        std = policy.get_distribution(obs).distribution.stddev
    np.testing.assert_allclose(std.numpy()[0], [0.1, 1.65, 0.1], rtol=1e-6)


@pytest.mark.parametrize("algorithm", [TRPO, PPO])
def test_save_and_load_keep_min_std(algorithm, tmp_path):
    env = make_vec_env(PointGoalEnv, n_envs=1, seed=0)
    model = algorithm(MlpPolicy, env, n_steps=64, batch_size=32, policy_kwargs=dict(min_std=0.05), seed=0)
    model.save(tmp_path / "model")
    loaded = algorithm.load(tmp_path / "model")
    assert isinstance(loaded.policy, MlpPolicy) and loaded.policy.min_std == 0.05
    with th.no_grad():
        loaded.policy.log_std.fill_(math.log(0.001))
        std = loaded.policy.get_distribution(th.zeros(1, 4)).distribution.stddev
    np.testing.assert_allclose(std.numpy()[0], [0.05, 0.05], rtol=1e-6)
    # the policy alone (SB3 saves its constructor parameters)
    loaded.policy.save(tmp_path / "policy")
    assert MlpPolicy.load(tmp_path / "policy").min_std == 0.05


@pytest.mark.parametrize("bad", [0.0, -0.01, float("nan"), float("inf"), "0.01", True])
def test_bad_min_std_is_refused(bad):
    with pytest.raises(ValueError, match="min_std must be a positive finite number or None"):
        MlpPolicy(OBS_SPACE, ACTION_SPACE, lambda _: 1e-3, min_std=bad)


def test_min_std_is_refused_for_discrete_actions():
    with pytest.raises(ValueError, match="min_std applies to a diagonal Gaussian .* got CategoricalDistribution"):
        MlpPolicy(OBS_SPACE, spaces.Discrete(4), lambda _: 1e-3, min_std=0.01)
    policy = MlpPolicy(OBS_SPACE, spaces.Discrete(4), lambda _: 1e-3)  # no floor: as sb3-contrib's
    assert policy.min_std is None


def test_min_std_is_refused_with_gsde():
    with pytest.raises(ValueError, match="min_std applies to a diagonal Gaussian .* got StateDependentNoise"):
        MlpPolicy(OBS_SPACE, ACTION_SPACE, lambda _: 1e-3, use_sde=True, min_std=0.01)
