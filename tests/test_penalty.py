"""The KL penalties against closed-form Gaussian KLs computed by hand in numpy."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from sb3_contrib.trpo.policies import MlpPolicy

from sb3_dnc.dnc.penalty import CentralKLPenalty, KLOnOthersPenalty, PairwiseKLPenalty, pairwise_kl_matrix

OBS_DIM, ACT_DIM = 3, 2


def linear_policy(weight: np.ndarray, bias: np.ndarray, log_std: np.ndarray) -> MlpPolicy:
    """A Gaussian policy whose mean is ``obs @ weight.T + bias`` (no hidden layers), with given log-std."""
    policy = MlpPolicy(
        spaces.Box(-10, 10, (OBS_DIM,)), spaces.Box(-1, 1, (ACT_DIM,)), lambda _: 1e-3, net_arch=dict(pi=[], vf=[])
    )
    with th.no_grad():
        policy.action_net.weight.copy_(th.as_tensor(weight, dtype=th.float32))
        policy.action_net.bias.copy_(th.as_tensor(bias, dtype=th.float32))
        policy.log_std.copy_(th.as_tensor(log_std, dtype=th.float32))
    return policy


def gaussian_kl(mu1, log_std1, mu2, log_std2) -> np.ndarray:
    """KL(N(mu1, s1) || N(mu2, s2)) per row, diagonal, summed over dimensions (closed form)."""
    s1, s2 = np.exp(log_std1), np.exp(log_std2)
    return (np.log(s2 / s1) + (s1**2 + (mu1 - mu2) ** 2) / (2 * s2**2) - 0.5).sum(axis=-1)


def expected_pairwise(i, params, states, rho, alpha) -> float:
    """alpha rho_i sum_j rho_j (E_{D_i} KL(pi_i||pi_j) + E_{D_j} KL(pi_j||pi_i)), by hand."""

    def mean(k, s):
        weight, bias, _ = params[k]
        return s @ weight.T + bias

    total = 0.0
    for j in range(len(params)):
        if j == i:
            continue
        own = gaussian_kl(mean(i, states[i]), params[i][2], mean(j, states[i]), params[j][2]).mean()
        theirs = gaussian_kl(mean(j, states[j]), params[j][2], mean(i, states[j]), params[i][2]).mean()
        total += rho[j] * (own + theirs)
    return alpha * rho[i] * total


@pytest.fixture
def setting():
    rng = np.random.default_rng(0)
    params = [
        (rng.normal(size=(ACT_DIM, OBS_DIM)), rng.normal(size=ACT_DIM), rng.normal(scale=0.3, size=ACT_DIM))
        for _ in range(3)
    ]
    states = [rng.normal(size=(n, OBS_DIM)) for n in (5, 7, 4)]
    rho = np.array([0.5, 0.3, 0.2])
    return params, states, rho


def test_pairwise_penalty_value_matches_closed_form(setting):
    params, states, rho = setting
    policies = [linear_policy(*p) for p in params]
    tensors = [th.as_tensor(s, dtype=th.float32) for s in states]
    for i in range(3):
        penalty = PairwiseKLPenalty(i, policies, tensors, rho, alpha=0.7)
        assert penalty(policies[i]).item() == pytest.approx(expected_pairwise(i, params, states, rho, 0.7), rel=1e-4)


def test_pairwise_penalty_gradient_matches_finite_differences(setting):
    params, states, rho = setting
    policies = [linear_policy(*p) for p in params]
    tensors = [th.as_tensor(s, dtype=th.float32) for s in states]
    value = PairwiseKLPenalty(1, policies, tensors, rho, alpha=1.3)(policies[1])
    value.backward()
    weight, bias, log_std = (np.array(p, dtype=np.float64) for p in params[1])
    eps = 1e-6

    def penalty_with(slot, index, delta):
        shifted = [weight.copy(), bias.copy(), log_std.copy()]
        shifted[slot][index] += delta
        return expected_pairwise(1, [params[0], tuple(shifted), params[2]], states, rho, 1.3)

    for slot, array, grad in (
        (0, weight, policies[1].action_net.weight.grad),
        (1, bias, policies[1].action_net.bias.grad),
        (2, log_std, policies[1].log_std.grad),
    ):
        numeric = np.zeros_like(array)
        for index in np.ndindex(array.shape):
            numeric[index] = (penalty_with(slot, index, eps) - penalty_with(slot, index, -eps)) / (2 * eps)
        np.testing.assert_allclose(grad.numpy(), numeric, rtol=2e-3, atol=1e-4)


def test_pairwise_penalty_is_zero_when_all_locals_are_equal(setting):
    params, states, rho = setting
    policies = [linear_policy(*params[0]) for _ in range(3)]
    tensors = [th.as_tensor(s, dtype=th.float32) for s in states]
    for i in range(3):
        assert PairwiseKLPenalty(i, policies, tensors, rho, alpha=5.0)(policies[i]).item() == pytest.approx(0, abs=1e-6)
    assert np.abs(pairwise_kl_matrix(policies, tensors)).max() < 1e-6


def test_targets_are_fixed_when_the_other_policies_change_later(setting):
    params, states, rho = setting
    policies = [linear_policy(*p) for p in params]
    tensors = [th.as_tensor(s, dtype=th.float32) for s in states]
    penalty = PairwiseKLPenalty(0, policies, tensors, rho, alpha=1.0)
    with th.no_grad():
        policies[2].action_net.bias.add_(10.0)  # a later update of pi_2 must not move the fixed targets
    assert penalty(policies[0]).item() == pytest.approx(expected_pairwise(0, params, states, rho, 1.0), rel=1e-4)


def test_central_penalty_matches_closed_form(setting):
    params, states, rho = setting
    local, central = linear_policy(*params[0]), linear_policy(*params[1])
    penalty = CentralKLPenalty(0, central, th.as_tensor(states[0], dtype=th.float32), rho[0], alpha=2.0)
    (w0, b0, s0), (w1, b1, s1) = params[0], params[1]
    expected = 2.0 * rho[0] * gaussian_kl(states[0] @ w0.T + b0, s0, states[0] @ w1.T + b1, s1).mean()
    assert penalty(local).item() == pytest.approx(expected, rel=1e-4)


def test_pairwise_kl_matrix_matches_closed_form(setting):
    params, states, _ = setting
    policies = [linear_policy(*p) for p in params]
    matrix = pairwise_kl_matrix(policies, [th.as_tensor(s, dtype=th.float32) for s in states])
    for i in range(3):
        for j in range(3):
            (wi, bi, si), (wj, bj, sj) = params[i], params[j]
            expected = gaussian_kl(states[i] @ wi.T + bi, si, states[i] @ wj.T + bj, sj).mean()
            assert matrix[i, j] == pytest.approx(expected, rel=1e-4, abs=1e-6)


def test_categorical_penalty_matches_closed_form():
    def discrete_policy(bias):
        policy = MlpPolicy(spaces.Box(-1, 1, (2,)), spaces.Discrete(3), lambda _: 1e-3, net_arch=dict(pi=[], vf=[]))
        with th.no_grad():
            policy.action_net.weight.zero_()
            policy.action_net.bias.copy_(th.as_tensor(bias, dtype=th.float32))
        return policy

    logits = [np.array([0.0, 1.0, -1.0]), np.array([0.5, 0.0, 0.0])]
    probs = [np.exp(z) / np.exp(z).sum() for z in logits]
    kl01 = float((probs[0] * np.log(probs[0] / probs[1])).sum())
    kl10 = float((probs[1] * np.log(probs[1] / probs[0])).sum())
    policies = [discrete_policy(z) for z in logits]
    states = [th.zeros(4, 2), th.zeros(6, 2)]
    rho = np.array([0.4, 0.6])
    value = PairwiseKLPenalty(0, policies, states, rho, alpha=1.0)(policies[0]).item()
    assert value == pytest.approx(0.4 * 0.6 * (kl01 + kl10), rel=1e-5)


def expected_on_others(i, params, states, alpha) -> float:
    """alpha / (K-1) sum_{j != i} 1/2 (E_{D_j} KL(pi_j||pi_i) + E_{D_j} KL(pi_i||pi_j)), by hand."""

    def mean(k, s):
        weight, bias, _ = params[k]
        return s @ weight.T + bias

    others = [j for j in range(len(params)) if j != i]
    total = 0.0
    for j in others:
        forward = gaussian_kl(mean(j, states[j]), params[j][2], mean(i, states[j]), params[i][2]).mean()
        reverse = gaussian_kl(mean(i, states[j]), params[i][2], mean(j, states[j]), params[j][2]).mean()
        total += 0.5 * (forward + reverse)
    return alpha * total / len(others)


def test_authors_penalty_form_matches_closed_form(setting):
    params, states, _ = setting
    policies = [linear_policy(*p) for p in params]
    tensors = [th.as_tensor(s, dtype=th.float32) for s in states]
    for i in range(3):
        penalty = KLOnOthersPenalty(i, policies, tensors, alpha=0.7)
        assert penalty(policies[i]).item() == pytest.approx(expected_on_others(i, params, states, 0.7), rel=1e-4)


def test_eq5_at_alpha_is_the_authors_form_at_0375_alpha_for_four_equal_contexts():
    # with every context on the same states and rho = 1/4: alpha rho^2 sum_j (KL_ij + KL_ji) = 2 * 3 / 16 * alpha
    # times the mean symmetrised KL, the authors' form at 0.375 alpha
    rng = np.random.default_rng(3)
    params = [(rng.normal(size=(ACT_DIM, OBS_DIM)), rng.normal(size=ACT_DIM), rng.normal(scale=0.3, size=ACT_DIM))
              for _ in range(4)]
    shared = th.as_tensor(rng.normal(size=(6, OBS_DIM)), dtype=th.float32)
    policies = [linear_policy(*p) for p in params]
    for i in range(4):
        paper = PairwiseKLPenalty(i, policies, [shared] * 4, np.full(4, 0.25), alpha=1.0)(policies[i]).item()
        authors = KLOnOthersPenalty(i, policies, [shared] * 4, alpha=0.375)(policies[i]).item()
        assert paper == pytest.approx(authors, rel=1e-5)


def test_authors_penalty_subsample_is_the_penalty_on_the_kept_rows(setting):
    params, states, _ = setting
    policies = [linear_policy(*p) for p in params]
    tensors = [th.as_tensor(s, dtype=th.float32) for s in states]
    th.manual_seed(0)
    sampled = KLOnOthersPenalty(0, policies, tensors, alpha=1.0).subsample(0.5)
    # the kept rows of context j are a subset of D_j, so the sampled penalty is the full one on those rows
    kept = [sampled.observations[:sampled.their_sizes[0]].numpy(), sampled.observations[sampled.their_sizes[0]:].numpy()]
    assert [len(k) for k in kept] == [round(0.5 * 7), round(0.5 * 4)]
    reduced = [states[0], kept[0], kept[1]]
    assert sampled(policies[0]).item() == pytest.approx(expected_on_others(0, params, reduced, 1.0), rel=1e-4)
