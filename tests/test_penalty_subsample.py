"""Subsampled penalties (what a minibatch learner evaluates at each step) against closed forms by hand."""

import numpy as np
import pytest
import torch as th

from sb3_dnc.dnc.penalty import CentralKLPenalty, PairwiseKLPenalty, sample_rows
from tests.test_penalty import expected_pairwise, gaussian_kl, linear_policy

OBS_DIM, ACT_DIM = 3, 2
SIZES = (40, 30, 20)


@pytest.fixture
def problem():
    rng = np.random.default_rng(1)
    params = [(rng.normal(size=(ACT_DIM, OBS_DIM)), rng.normal(size=ACT_DIM), rng.normal(scale=0.3, size=ACT_DIM))
              for _ in SIZES]
    states = [rng.normal(size=(n, OBS_DIM)) for n in SIZES]
    return params, states, np.array([0.5, 0.3, 0.2])


def rows_of(kept: np.ndarray, states: np.ndarray) -> np.ndarray:
    """The indices in ``states`` of the rows of ``kept`` (every state is distinct)."""
    matches = np.isclose(kept[:, None, :], states[None, :, :], atol=1e-6).all(-1)
    assert (matches.sum(1) == 1).all(), "a kept state is not one of the context's states"
    return matches.argmax(1)


@pytest.mark.parametrize("fraction", [0.1, 0.5, 1.0])
def test_pairwise_subsample_is_the_penalty_of_the_kept_states(problem, fraction):
    params, states, rho = problem
    policies = [linear_policy(*p) for p in params]
    penalty = PairwiseKLPenalty(0, policies, [th.as_tensor(s, dtype=th.float32) for s in states], rho, alpha=0.7)
    th.manual_seed(0)
    sampled = penalty.subsample(fraction)
    kept = sampled.observations.numpy()
    sizes = [sampled.n_own, *sampled.their_sizes]
    assert sizes == [max(1, round(fraction * n)) for n in SIZES]
    parts = np.split(kept, np.cumsum(sizes)[:-1])
    rows = [rows_of(part, s) for part, s in zip(parts, states)]
    assert all(len(set(r)) == len(r) for r in rows)  # without replacement
    expected = expected_pairwise(0, params, [s[r] for s, r in zip(states, rows)], rho, 0.7)
    assert sampled(policies[0]).item() == pytest.approx(expected, rel=1e-4)
    assert penalty(policies[0]).item() == pytest.approx(expected_pairwise(0, params, states, rho, 0.7), rel=1e-4)


def test_pairwise_subsample_is_unbiased(problem):
    params, states, rho = problem
    policies = [linear_policy(*p) for p in params]
    penalty = PairwiseKLPenalty(1, policies, [th.as_tensor(s, dtype=th.float32) for s in states], rho, alpha=1.0)
    th.manual_seed(0)
    with th.no_grad():
        draws = np.array([penalty.subsample(0.2)(policies[1]).item() for _ in range(2000)])
    exact = expected_pairwise(1, params, states, rho, 1.0)
    assert draws.std() > 0.01 * exact  # the draws do differ
    assert abs(draws.mean() - exact) < 4 * draws.std() / np.sqrt(len(draws))


def test_central_subsample_is_the_penalty_of_the_kept_states(problem):
    params, states, rho = problem
    local, central = linear_policy(*params[0]), linear_policy(*params[1])
    penalty = CentralKLPenalty(0, central, th.as_tensor(states[0], dtype=th.float32), rho[0], alpha=2.0)
    th.manual_seed(0)
    sampled = penalty.subsample(0.25)
    rows = rows_of(sampled.observations.numpy(), states[0])
    assert len(rows) == 10 and len(set(rows)) == 10
    (w0, b0, s0), (w1, b1, s1) = params[0], params[1]
    own = states[0][rows]
    expected = 2.0 * rho[0] * gaussian_kl(own @ w0.T + b0, s0, own @ w1.T + b1, s1).mean()
    assert sampled(local).item() == pytest.approx(expected, rel=1e-4)


@pytest.mark.parametrize("fraction", [0.0, -0.1, 1.01])
def test_fraction_outside_the_unit_interval_is_refused(fraction):
    with pytest.raises(ValueError, match=r"must be in \(0, 1\]"):
        sample_rows([10], fraction)
