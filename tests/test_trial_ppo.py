"""The grid's PPO-based trials: PPO at the baseline's total batch, DnC's PPO learners at the same minibatch steps."""

from __future__ import annotations

import pytest
from stable_baselines3 import PPO

from sb3_dnc.benchmark.budgets import REFERENCE_CONTEXTS
from sb3_dnc.benchmark.trial import build_model
from sb3_dnc.dnc.penalized_ppo import PenalizedPPO
from tests.test_trial import settings


def test_ppo_takes_the_baselines_total_batch_and_the_dnc_learners_its_minibatch():
    ppo_trial = settings("ppo")
    ppo = build_model(ppo_trial, None)
    total = ppo_trial.schedule.samples_per_iteration
    assert type(ppo) is PPO and ppo.n_steps * ppo.n_envs == total and ppo.n_envs == REFERENCE_CONTEXTS
    assert (ppo.learning_rate, ppo.batch_size, ppo.n_epochs, ppo.target_kl) == (3e-4, 64, 10, None)
    dnc = build_model(settings("dnc_ppo"), None)
    assert "target_kl" not in dnc.local_kwargs and dnc.local_kwargs["batch_size"] == 64
    assert sum(learner.n_steps * learner.n_envs for learner in dnc.learners) == total
    for learner in dnc.learners:
        assert type(learner) is PenalizedPPO
        assert (learner.learning_rate, learner.batch_size, learner.n_epochs, learner.target_kl) == (3e-4, 64, 10, None)


@pytest.mark.parametrize("method", ["dnc_ppo", "ppo"])
def test_ppo_based_trials_learn(method):
    trial = settings(method)
    model = build_model(trial, None)
    model.learn(trial.schedule.samples_per_iteration)
    assert model.num_timesteps == trial.schedule.samples_per_iteration
