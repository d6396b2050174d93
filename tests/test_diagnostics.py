"""The policies' diagnostics against the closed-form KL and std of Gaussians with state-independent parameters."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch as th
from gymnasium import spaces

from sb3_dnc.dnc.diagnostics import policy_divergences
from sb3_dnc.dnc.policies import MlpPolicy

OBS = spaces.Box(-1.0, 1.0, (3,))
ACT = spaces.Box(-1.0, 1.0, (2,))


def constant_gaussian(mean: list[float], log_std: list[float]) -> MlpPolicy:
    """A policy whose action distribution is N(mean, exp(log_std)^2) in every state (no hidden layers, zero weights)."""
    policy = MlpPolicy(OBS, ACT, lambda _: 1e-3, net_arch=dict(pi=[], vf=[]))
    with th.no_grad():
        policy.action_net.weight.zero_()
        policy.action_net.bias.copy_(th.tensor(mean))
        policy.log_std.copy_(th.tensor(log_std))
    return policy


def gaussian_kl(m1, s1, m2, s2) -> float:
    """KL(N(m1, s1^2) || N(m2, s2^2)) summed over independent dimensions."""
    m1, s1, m2, s2 = map(np.asarray, (m1, s1, m2, s2))
    return float(np.sum(np.log(s2 / s1) + (s1**2 + (m1 - m2) ** 2) / (2 * s2**2) - 0.5))


def test_the_diagnostics_are_the_closed_form_ones():
    params = [([0.0, 1.0], [0.0, -1.0]), ([0.5, -0.5], [-0.5, 0.0])]
    central = ([0.2, 0.3], [0.3, 0.1])
    policies = [constant_gaussian(*p) for p in params]
    contexts = np.array([0, 0, 1])  # two states of context 0's episodes, one of context 1's
    observations = np.random.default_rng(0).uniform(-1, 1, (3, 3)).astype(np.float32)
    out = policy_divergences(constant_gaussian(*central), policies, observations, contexts)
    std = [np.exp(p[1]) for p in params]
    central_std = np.exp(central[1])
    assert out["central_std"] == pytest.approx(central_std.mean(), rel=1e-5)
    assert out["local_std"] == pytest.approx((2 * std[0].mean() + std[1].mean()) / 3, rel=1e-5)
    kl_to_central = [gaussian_kl(p[0], s, central[0], central_std) for p, s in zip(params, std)]
    assert out["ensemble_to_central_kl"] == pytest.approx((2 * kl_to_central[0] + kl_to_central[1]) / 3, rel=1e-5)
    pairwise = [gaussian_kl(params[i][0], std[i], params[j][0], std[j]) for i, j in ((0, 1), (1, 0))]
    assert out["pairwise_kl"] == pytest.approx(np.mean(pairwise), rel=1e-5)


def test_one_context_has_no_pairwise_kl():
    policies = [constant_gaussian([0.0, 0.0], [0.0, 0.0]) for _ in range(2)]
    out = policy_divergences(policies[0], policies, np.zeros((4, 3), dtype=np.float32), np.zeros(4, dtype=int))
    assert np.isnan(out["pairwise_kl"]) and out["ensemble_to_central_kl"] == pytest.approx(0.0, abs=1e-7)


def test_the_mean_distillation_fits_the_means_and_pools_the_locals_variance():
    from sb3_dnc.dnc.distillation import Distiller

    # two contexts, weights 3:1, locals with constant means and stds; the central policy is linear in the state
    params = [([0.4, -0.2], [-1.0, 0.0]), ([-0.6, 0.2], [0.0, -0.5])]
    policies = [constant_gaussian(*p) for p in params]
    th.manual_seed(0)
    central = MlpPolicy(OBS, ACT, lambda _: 1e-3, net_arch=dict(pi=[], vf=[]))
    distiller = Distiller(central, learning_rate=0.05, batch_size=100, n_epochs=150, loss="mean")
    for i in range(2):
        # one state per context, told apart by the sign of its first entry: a linear mean can match both exactly
        states = np.tile([0.75 if i == 0 else -0.75, 0.75, 0.75], (200, 1))
        distiller.add(i, th.as_tensor(states, dtype=th.float32), th.zeros(200, 2))
    weights = np.array([0.75, 0.25])
    distiller.distill(policies, weights)
    variances = np.exp(2 * np.array([p[1] for p in params]))
    # the pooled variance: rho-weighted over contexts (each context's states weigh rho_i in all)
    np.testing.assert_allclose(np.exp(2 * central.log_std.detach().numpy()), weights @ variances, rtol=1e-5)
    kept = Distiller(copy.deepcopy(central), loss="mean", pool_std=False)  # the std left to the central's own RL
    with th.no_grad():
        kept.central.log_std.fill_(0.3)
    for i in range(2):
        kept.add(i, *distiller.samples[i][-1])
    kept.distill(policies, weights, n_epochs=2)
    assert th.all(kept.central.log_std == 0.3)
    with th.no_grad():
        for i, (mean, _) in enumerate(params):
            states = th.tensor([[0.75 if i == 0 else -0.75, 0.75, 0.75]])
            np.testing.assert_allclose(central.get_distribution(states).distribution.mean[0], mean, atol=0.01)


def test_the_mean_distillation_needs_a_state_independent_std_and_fits_a_categorical_by_kl():
    from sb3_dnc.dnc.distillation import Distiller

    with pytest.raises(ValueError, match="log_std"):
        Distiller(MlpPolicy(OBS, ACT, lambda _: 1e-3, use_sde=True), loss="mean")
    # a categorical policy has no spread apart from its probabilities: "mean" fits it by the KL
    th.manual_seed(0)
    discrete = [MlpPolicy(OBS, spaces.Discrete(3), lambda _: 1e-3) for _ in range(2)]
    with th.no_grad():
        discrete[1].action_net.bias.copy_(th.tensor([2.0, -1.0, 0.0]))  # a target far from the near-uniform start
    states = th.rand(64, 3)
    by_mean, by_kl = (Distiller(copy.deepcopy(discrete[0]), loss=loss) for loss in ("mean", "kl"))
    for distiller in (by_mean, by_kl):
        distiller.add(0, states, th.zeros(64))
        th.manual_seed(0)
        stats = distiller.distill([discrete[1]], np.array([1.0]), n_epochs=3)
        assert stats["loss_after"] < stats["loss_before"]
    for a, b in zip(by_mean.central.parameters(), by_kl.central.parameters()):
        assert th.equal(a, b)
