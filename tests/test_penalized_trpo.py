"""The penalized TRPO learner: the penalty drives the search direction and the line search."""

import warnings

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from torch.nn.utils import parameters_to_vector

from sb3_dnc.dnc.distillation import actor_parameters
from sb3_dnc.dnc.penalized_trpo import PenalizedTRPO
from tests.point_env import PointGoalEnv


def make_learner(penalty_fn, seed=0) -> PenalizedTRPO:
    env = make_vec_env(PointGoalEnv, n_envs=1, seed=seed)
    learner = PenalizedTRPO("MlpPolicy", env, n_steps=128, seed=seed, penalty_fn=penalty_fn, n_critic_updates=1)
    learner.set_logger(configure(None, []))
    return learner


def actor_vector(learner) -> th.Tensor:
    return parameters_to_vector(actor_parameters(learner.policy)).detach().clone()


@pytest.fixture(autouse=True)
def snapshot_before_train(monkeypatch):
    original = PenalizedTRPO.train

    def train(self):
        self._actor_before = actor_vector(self)
        original(self)

    monkeypatch.setattr(PenalizedTRPO, "train", train)


def test_without_penalty_the_step_is_accepted():
    learner = make_learner(None)
    learner.learn(1)  # collects n_steps and makes one update
    assert not th.allclose(learner._actor_before, actor_vector(learner))


def test_line_search_rejects_steps_that_worsen_the_penalized_objective():
    # The penalty has zero gradient at the starting point (so the direction is plain TRPO's) but grows
    # steeply with any step: every candidate of the line search worsens the penalized objective.
    anchor = {}

    def steep(policy):
        vector = parameters_to_vector(actor_parameters(policy))
        start = anchor.setdefault("theta", vector.detach().clone())
        return 1e9 * ((vector - start) ** 2).sum()

    learner = make_learner(steep)
    learner.learn(1)  # first update records the anchor at its start
    assert th.equal(learner._actor_before, actor_vector(learner))
    assert learner.logger.name_to_value["train/is_line_search_success"] == 0.0


def test_penalty_gradient_sets_the_search_direction():
    # Zero advantages make the surrogate flat; a penalty rewarding larger action means must move them up.
    learner = make_learner(None)
    learner.normalize_advantage = False
    obs = th.as_tensor(np.random.default_rng(0).uniform(-1, 1, (64, 4)), dtype=th.float32)

    def reward_larger_means(policy):
        return -policy.get_distribution(obs).distribution.mean.mean()

    learner.penalty_fn = reward_larger_means
    original_get = learner.rollout_buffer.get

    def zero_advantages(batch_size=None):
        for data in original_get(batch_size):
            yield data._replace(advantages=th.zeros_like(data.advantages))

    learner.rollout_buffer.get = zero_advantages
    with th.no_grad():
        mean_before = learner.policy.get_distribution(obs).distribution.mean.mean().item()
    learner.learn(1)
    with th.no_grad():
        mean_after = learner.policy.get_distribution(obs).distribution.mean.mean().item()
    assert mean_after > mean_before + 1e-3


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_nonfinite_penalty_is_rejected_and_parameters_stay(bad):
    learner = make_learner(lambda policy: th.tensor(bad) + 0 * policy.log_std.sum())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        learner.learn(1)
    assert th.equal(learner._actor_before, actor_vector(learner))
    assert th.isfinite(actor_vector(learner)).all()
    assert any("Non-finite" in str(w.message) for w in caught)


def test_trust_region_holds_for_accepted_steps():
    learner = make_learner(None)
    learner.learn(1)
    kl = learner.logger.name_to_value["train/kl_divergence_loss"]
    assert 0 < kl < learner.target_kl
