"""The penalized TRPO learner: equal to sb3-contrib's TRPO without a penalty; the penalty drives the search
direction and the line search; unsupported TRPO options are refused."""

import copy
import warnings

import numpy as np
import pytest
import torch as th
from sb3_contrib import TRPO
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from torch.nn.utils import parameters_to_vector

from sb3_dnc.dnc.distillation import actor_parameters
from sb3_dnc.dnc.penalized_trpo import PenalizedTRPO
from tests.point_env import PointGoalEnv

N_ENVS, N_STEPS = 2, 64
HYPERPARAMETERS = dict(n_steps=N_STEPS, batch_size=32, n_critic_updates=2, policy_kwargs=dict(net_arch=[32, 32]))


class CollectOnly(TRPO):
    """sb3-contrib's TRPO whose ``learn`` fills the rollout buffer and makes no update."""

    def train(self) -> None:
        pass


def collected_buffer(seed: int = 0, discrete: bool = False, **kwargs):
    """One rollout of N_ENVS x N_STEPS on PointGoalEnv, collected by SB3 with the policy TRPO(seed) starts with."""
    env = make_vec_env(PointGoalEnv, n_envs=N_ENVS, seed=seed, env_kwargs=dict(discrete=discrete))
    source = CollectOnly("MlpPolicy", env, seed=seed, **{**HYPERPARAMETERS, **kwargs})
    source.learn(N_ENVS * N_STEPS)
    return env, source.rollout_buffer


def make_learner(seed: int = 0, discrete: bool = False, **kwargs) -> PenalizedTRPO:
    """A local learner (no env) whose buffer holds one rollout collected with its own initial policy."""
    env, buffer = collected_buffer(seed, discrete, **kwargs)
    learner = PenalizedTRPO.for_context("MlpPolicy", env.observation_space, env.action_space, N_ENVS, seed=seed,
                                        **{**HYPERPARAMETERS, **kwargs})
    learner.rollout_buffer = buffer
    learner.set_logger(configure(None, []))
    return learner


def actor_vector(learner) -> th.Tensor:
    return parameters_to_vector(actor_parameters(learner.policy)).detach().clone()


def all_parameters(model) -> th.Tensor:
    return parameters_to_vector(model.policy.parameters()).detach().clone()


@pytest.mark.parametrize(
    "discrete, cg_damping, sub_sampling_factor",
    [(False, 0.1, 1), (False, 2.0, 1), (False, 0.1, 2), (True, 0.1, 1)],
)
def test_without_penalty_one_update_equals_sb3_contrib_trpo(discrete, cg_damping, sub_sampling_factor):
    # the paper's D_KL sums the KL over the |A| action dimensions; sb3-contrib's target_kl averages over them
    n_action_dims = 1 if discrete else 2
    settings = dict(cg_damping=cg_damping, sub_sampling_factor=sub_sampling_factor)
    env, buffer = collected_buffer(0, discrete, **settings)
    trpo = TRPO("MlpPolicy", env, seed=0, target_kl=0.01, **HYPERPARAMETERS, **settings)
    trpo.rollout_buffer = copy.deepcopy(buffer)
    trpo.set_logger(configure(None, []))
    learner = PenalizedTRPO.for_context("MlpPolicy", env.observation_space, env.action_space, N_ENVS, seed=0,
                                        target_kl=0.01 * n_action_dims, **HYPERPARAMETERS, **settings)
    learner.rollout_buffer = copy.deepcopy(buffer)
    learner.set_logger(configure(None, []))
    start = all_parameters(trpo)
    assert th.equal(start, all_parameters(learner))  # same seed, same initial networks
    for model in (trpo, learner):
        np.random.seed(1)  # the rollout buffer's minibatch permutations
        th.manual_seed(1)
        model.train()
    assert trpo.logger.name_to_value["train/is_line_search_success"] == 1.0
    assert not th.allclose(start, all_parameters(trpo), atol=1e-3)  # a real step, actor and critic
    th.testing.assert_close(all_parameters(learner), all_parameters(trpo), rtol=1e-4, atol=1e-6)
    # the logged trust-region KL is the paper's D_KL: |A| times sb3-contrib's average over action dimensions
    assert learner.logger.name_to_value["train/kl_divergence_loss"] == pytest.approx(
        n_action_dims * trpo.logger.name_to_value["train/kl_divergence_loss"], rel=1e-3
    )


def test_line_search_rejects_steps_that_worsen_the_penalized_objective():
    # The penalty has zero gradient at the starting point (so the direction is plain TRPO's) but grows
    # steeply with any step: every candidate of the line search worsens the penalized objective.
    learner = make_learner()
    anchor = actor_vector(learner)

    def steep(policy):
        return 1e9 * ((parameters_to_vector(actor_parameters(policy)) - anchor) ** 2).sum()

    learner.train(penalty=steep)
    assert th.equal(anchor, actor_vector(learner))
    assert learner.logger.name_to_value["train/is_line_search_success"] == 0.0


def test_penalty_gradient_sets_the_search_direction():
    # Zero advantages make the surrogate flat; a penalty rewarding larger action means must move them up.
    learner = make_learner(normalize_advantage=False)
    learner.rollout_buffer.advantages[:] = 0.0
    obs = th.as_tensor(np.random.default_rng(0).uniform(-1, 1, (64, 4)), dtype=th.float32)

    def reward_larger_means(policy):
        return -policy.get_distribution(obs).distribution.mean.mean()

    with th.no_grad():
        mean_before = learner.policy.get_distribution(obs).distribution.mean.mean().item()
    learner.train(penalty=reward_larger_means)
    with th.no_grad():
        mean_after = learner.policy.get_distribution(obs).distribution.mean.mean().item()
    assert mean_after > mean_before + 1e-3


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_nonfinite_penalty_is_rejected_and_parameters_stay(bad):
    learner = make_learner()
    before = actor_vector(learner)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        learner.train(penalty=lambda policy: th.tensor(bad) + 0 * policy.log_std.sum())
    assert th.equal(before, actor_vector(learner))
    assert any("Non-finite" in str(w.message) for w in caught)


def test_trust_region_holds_for_accepted_steps():
    learner = make_learner()
    learner.train()
    kl = learner.logger.name_to_value["train/kl_divergence_loss"]
    assert 0 < kl < learner.target_kl


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(use_sde=True), "does not support gSDE"),
        (dict(rollout_buffer_class=ReplayBuffer), "supports SB3's RolloutBuffer and DictRolloutBuffer"),
    ],
)
def test_unsupported_trpo_options_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PenalizedTRPO("MlpPolicy", make_vec_env(PointGoalEnv, n_envs=1), **kwargs)


def test_multi_discrete_actions_are_refused():
    class MultiDiscreteActions(PointGoalEnv):
        def __init__(self):
            super().__init__()
            from gymnasium import spaces

            self.action_space = spaces.MultiDiscrete([3, 3])

    with pytest.raises(ValueError, match="supports Box and Discrete action spaces, got MultiDiscrete"):
        PenalizedTRPO("MlpPolicy", make_vec_env(MultiDiscreteActions, n_envs=1))
