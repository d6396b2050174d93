"""The policies' diagnostics against the closed-form KL and std of Gaussians with state-independent parameters."""

from __future__ import annotations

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
