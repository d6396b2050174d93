"""The stacked rollout forward and the stacked critic fit give each context exactly what its own policy gives."""

import math

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from sb3_contrib.trpo.policies import MlpPolicy

from sb3_dnc.dnc.policies import MlpPolicy as FlooredMlpPolicy
from sb3_dnc.dnc.stacked import StackedCritics, StackedPolicies, forward_each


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


def test_stacked_forward_uses_each_policy_s_std_floor():
    # each policy has one dimension below its floor and one above; the stacked forward must use the floored std
    th.manual_seed(2)
    obs_space, action_space = spaces.Box(-5, 5, (6,)), spaces.Box(-1, 1, (2,))
    floors = [0.1, 0.3, 0.05]
    policies = [FlooredMlpPolicy(obs_space, action_space, lambda _: 1e-3, net_arch=[16, 8], min_std=floor)
                for floor in floors]
    with th.no_grad():
        for k, policy in enumerate(policies):
            policy.log_std.copy_(th.tensor([math.log(0.01), -0.5 + 0.3 * k]))
    obs = th.randn(3 * 2000, 6)
    with th.no_grad():
        actions, _, log_probs = StackedPolicies.build(policies)(obs)
        for k, (policy, floor) in enumerate(zip(policies, floors)):
            rows = slice(2000 * k, 2000 * (k + 1))
            distribution = policy.get_distribution(obs[rows])
            th.testing.assert_close(log_probs[k], distribution.log_prob(actions[rows]))
            noise = (actions[rows] - distribution.distribution.mean).std(0)
            np.testing.assert_allclose(noise.numpy(), [floor, math.exp(-0.5 + 0.3 * k)], rtol=0.06)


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


def _buffers_and_policies(n_contexts=3, size=32, seed=0):
    from stable_baselines3.common.buffers import RolloutBuffer

    th.manual_seed(seed)
    obs_space, action_space = spaces.Box(-5, 5, (6,)), spaces.Box(-1, 1, (2,))
    policies = [MlpPolicy(obs_space, action_space, lambda _: 3e-3, net_arch=[16, 8]) for _ in range(n_contexts)]
    rng = np.random.default_rng(seed)
    buffers = []
    for _ in range(n_contexts):
        buffer = RolloutBuffer(size, obs_space, action_space, n_envs=1)
        for _ in range(size):
            buffer.add(rng.normal(size=(1, 6)), rng.normal(size=(1, 2)), rng.normal(size=1), np.zeros(1),
                       th.zeros(1), th.zeros(1))
        buffer.compute_returns_and_advantage(th.zeros(1), np.zeros(1))
        buffer.returns[:] = rng.normal(2.0, 1.0, size=buffer.returns.shape)
        next(buffer.get(None))  # as DnC leaves it: flattened
        buffers.append(buffer)
    return policies, buffers


def _critic_epochs_one_by_one(policies, buffers, n_epochs, batch_size):
    """The reference: each policy's own critic regression with its own optimizer, minibatches drawn as the
    stacked fit draws them (every context's permutation of an epoch in turn)."""
    for _ in range(n_epochs):
        for batches in zip(*(buffer.get(batch_size) for buffer in buffers)):
            for policy, batch in zip(policies, batches):
                loss = ((policy.predict_values(batch.observations).flatten() - batch.returns) ** 2).mean()
                policy.optimizer.zero_grad()
                loss.backward()
                for name, param in policy.named_parameters():
                    if "value" not in name:
                        param.grad = None
                policy.optimizer.step()


def test_stacked_critics_fit_as_each_critic_alone():
    import copy

    policies, buffers = _buffers_and_policies()
    reference = copy.deepcopy(policies)
    # a first round one by one on both, so that the Adam states are carried in and out of the stacked fit
    np.random.seed(1)
    _critic_epochs_one_by_one(policies, buffers, 1, 8)
    np.random.seed(1)
    _critic_epochs_one_by_one(reference, buffers, 1, 8)
    actor_before = [p.action_net.weight.detach().clone() for p in policies]
    np.random.seed(2)
    losses = StackedCritics.build(policies).fit(buffers, n_epochs=3, batch_size=8)
    np.random.seed(2)
    _critic_epochs_one_by_one(reference, buffers, 3, 8)
    for policy, expected, actor in zip(policies, reference, actor_before):
        for (name, param), (_, value) in zip(policy.named_parameters(), expected.named_parameters()):
            th.testing.assert_close(param, value, rtol=1e-5, atol=1e-6, msg=name)
            if param in expected.optimizer.state or param in policy.optimizer.state:
                for key in ("exp_avg", "exp_avg_sq"):
                    th.testing.assert_close(policy.optimizer.state[param][key], expected.optimizer.state[value][key],
                                            rtol=1e-5, atol=1e-8)
                assert float(policy.optimizer.state[param]["step"]) == float(expected.optimizer.state[value]["step"])
        th.testing.assert_close(policy.action_net.weight, actor)  # the actor is untouched
    assert len(losses) == 3 and all(np.isfinite(losses))


def test_stacked_critics_skip_a_nonfinite_step_for_every_context():
    policies, buffers = _buffers_and_policies(n_contexts=2, size=8)
    buffers[1].returns[3] = np.nan
    before = [[param.detach().clone() for param in policy.parameters()] for policy in policies]
    with pytest.warns(RuntimeWarning, match="Non-finite value loss"):
        losses = StackedCritics.build(policies).fit(buffers, n_epochs=1, batch_size=8)
    for policy, params in zip(policies, before):
        for param, old in zip(policy.parameters(), params):
            th.testing.assert_close(param, old)
    assert all(np.isnan(losses))


def test_critics_with_optimizers_at_different_steps_are_not_stacked():
    policies, buffers = _buffers_and_policies(n_contexts=2, size=8)
    _critic_epochs_one_by_one(policies[:1], buffers[:1], 1, 8)
    assert StackedCritics.build(policies) is None


def _dnc_after_two_iterations(concurrent):
    from sb3_dnc import DnC

    model = DnC("MlpPolicy", "Pendulum-v1", n_contexts=2, n_envs_per_context=1, n_steps=64,
                local_kwargs=dict(batch_size=16), n_partition_samples=100, seed=3, policy_kwargs=dict(net_arch=[16]))
    model.critic_fit.concurrent = concurrent
    model.learn(2 * 128)
    return model


def test_critics_fitted_beside_the_policy_updates_give_the_same_weights(monkeypatch):
    import threading

    threads = []
    fit = StackedCritics.fit

    def recording_fit(self, *args, **kwargs):
        threads.append(threading.current_thread() is threading.main_thread())
        return fit(self, *args, **kwargs)

    monkeypatch.setattr(StackedCritics, "fit", recording_fit)
    concurrent = _dnc_after_two_iterations(concurrent=True)
    sequential = _dnc_after_two_iterations(concurrent=False)
    assert threads == [False, False, True, True]  # two iterations on another thread, then two on the main one
    for ours, theirs in zip(concurrent.local_policies, sequential.local_policies):
        for (name, param), (_, value) in zip(ours.named_parameters(), theirs.named_parameters()):
            assert th.equal(param, value), name
    for ours, theirs in zip(concurrent.policy.parameters(), sequential.policy.parameters()):
        assert th.equal(ours, theirs)


def test_stacked_critics_use_the_learning_rate_the_schedule_gives_the_update(monkeypatch):
    from sb3_dnc import DnC

    rates = []
    build = StackedCritics.build.__func__

    def recording_build(cls, policies, learning_rate=None):
        critics = build(cls, policies, learning_rate)
        rates.append(critics.optimizer.param_groups[0]["lr"])
        return critics

    monkeypatch.setattr(StackedCritics, "build", classmethod(recording_build))
    model = DnC("MlpPolicy", "Pendulum-v1", n_contexts=2, n_envs_per_context=1, n_steps=64,
                local_kwargs=dict(batch_size=16), n_partition_samples=100, seed=3, policy_kwargs=dict(net_arch=[16]),
                learning_rate=lambda progress: 1e-2 * progress)
    model.learn(3 * 128)
    # updates after 128, 256 and 384 of 384 samples: progress remaining 2/3, 1/3 and 0 (SB3's definition)
    np.testing.assert_allclose(rates, [1e-2 * 2 / 3, 1e-2 / 3, 0.0], atol=1e-12)
