"""The stacked rollout forward gives each context exactly what its own policy gives."""

import pytest
import torch as th
from gymnasium import spaces
from sb3_contrib.trpo.policies import MlpPolicy

from sb3_dnc.dnc.stacked import StackedPolicies, forward_each


@pytest.mark.parametrize("action_space", [spaces.Box(-1, 1, (3,)), spaces.Discrete(4)])
def test_stacked_forward_matches_each_policy(action_space):
    th.manual_seed(0)
    obs_space = spaces.Box(-5, 5, (6,))
    policies = [MlpPolicy(obs_space, action_space, lambda _: 1e-3, net_arch=[16, 8]) for _ in range(3)]
    with th.no_grad():
        for k, policy in enumerate(policies):
            if hasattr(policy, "log_std"):
                policy.log_std.fill_(-0.5 + 0.3 * k)
    stacked = StackedPolicies.build(policies)
    assert stacked is not None
    obs = th.randn(3 * 5, 6)
    with th.no_grad():
        actions, values, log_probs = stacked(obs)
        for k, policy in enumerate(policies):
            rows = slice(5 * k, 5 * (k + 1))
            expected_values = policy.predict_values(obs[rows]).flatten()
            expected_log_probs = policy.get_distribution(obs[rows]).log_prob(actions[rows])
            th.testing.assert_close(values[k], expected_values)
            th.testing.assert_close(log_probs[k], expected_log_probs)
        each_actions, each_values, each_log_probs = forward_each(policies, [obs[5 * k : 5 * (k + 1)] for k in range(3)])
    assert each_actions.shape == actions.shape and each_values.shape == values.shape
    assert each_log_probs.shape == log_probs.shape


def test_stacked_gaussian_samples_follow_each_policy():
    th.manual_seed(1)
    obs_space, action_space = spaces.Box(-5, 5, (2,)), spaces.Box(-1, 1, (1,))
    policies = [MlpPolicy(obs_space, action_space, lambda _: 1e-3, net_arch=[]) for _ in range(2)]
    with th.no_grad():
        for k, policy in enumerate(policies):
            policy.action_net.weight.zero_()
            policy.action_net.bias.fill_(3.0 * k)
            policy.log_std.fill_(-1.0)
    actions, _, _ = StackedPolicies.build(policies)(th.zeros(2 * 4000, 2))
    first, second = actions[:4000], actions[4000:]
    assert abs(first.mean().item()) < 0.02 and abs(second.mean().item() - 3.0) < 0.02
    assert abs(first.std().item() - th.exp(th.tensor(-1.0)).item()) < 0.02


def test_policies_with_parametrized_extractors_are_not_stacked():
    from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

    class Learned(BaseFeaturesExtractor):
        def __init__(self, observation_space):
            super().__init__(observation_space, features_dim=4)
            self.linear = th.nn.Linear(2, 4)

        def forward(self, obs):
            return self.linear(obs)

    policies = [
        MlpPolicy(spaces.Box(-1, 1, (2,)), spaces.Box(-1, 1, (1,)), lambda _: 1e-3, features_extractor_class=Learned)
        for _ in range(2)
    ]
    assert StackedPolicies.build(policies) is None
