"""The penalized PPO learner: equal to SB3's PPO without a penalty; the penalty joins every minibatch step's
gradient, inside PPO's gradient clipping; non-finite steps are skipped; unsupported options are refused."""

import copy

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from torch.nn.utils import parameters_to_vector

from sb3_dnc.dnc.penalized_ppo import PenalizedPPO
from tests.point_env import PointGoalEnv

N_ENVS, N_STEPS = 2, 64
HYPERPARAMETERS = dict(n_steps=N_STEPS, batch_size=32, n_epochs=3, policy_kwargs=dict(net_arch=[32, 32]))


class CollectOnly(PPO):
    """SB3's PPO whose ``learn`` fills the rollout buffer and makes no update."""

    def train(self) -> None:
        pass


def collected(seed: int = 0, discrete: bool = False):
    """One rollout of N_ENVS x N_STEPS on PointGoalEnv, collected by SB3 with the policy PPO(seed) starts with."""
    env = make_vec_env(PointGoalEnv, n_envs=N_ENVS, seed=seed, env_kwargs=dict(discrete=discrete))
    source = CollectOnly("MlpPolicy", env, seed=seed, **HYPERPARAMETERS)
    source.learn(N_ENVS * N_STEPS)
    return env, source.rollout_buffer


def make_learner(seed: int = 0, discrete: bool = False, **kwargs) -> PenalizedPPO:
    """A local learner (no env) whose buffer holds one rollout collected with its own initial policy."""
    env, buffer = collected(seed, discrete)
    learner = PenalizedPPO.for_context("MlpPolicy", env.observation_space, env.action_space, N_ENVS, seed=seed,
                                       **{**HYPERPARAMETERS, **kwargs})
    learner.rollout_buffer = buffer
    learner.set_logger(configure(None, []))
    return learner


def all_parameters(model) -> th.Tensor:
    return parameters_to_vector(model.policy.parameters()).detach().clone()


@pytest.mark.parametrize("discrete, settings", [(False, {}), (True, {}), (False, dict(target_kl=0.002, clip_range_vf=0.1))])
def test_without_penalty_one_update_equals_sb3_ppo(discrete, settings):
    env, buffer = collected(0, discrete)
    ppo = PPO("MlpPolicy", env, seed=0, **HYPERPARAMETERS, **settings)
    ppo.rollout_buffer = copy.deepcopy(buffer)
    ppo.set_logger(configure(None, []))
    learner = PenalizedPPO.for_context("MlpPolicy", env.observation_space, env.action_space, N_ENVS, seed=0,
                                       **HYPERPARAMETERS, **settings)
    learner.rollout_buffer = copy.deepcopy(buffer)
    learner.set_logger(configure(None, []))
    start = all_parameters(ppo)
    assert th.equal(start, all_parameters(learner))  # same seed, same initial networks
    for model in (ppo, learner):
        np.random.seed(1)  # the rollout buffer's minibatch permutations
        th.manual_seed(1)
        model.train()
    assert not th.allclose(start, all_parameters(ppo), atol=1e-3)  # real steps
    th.testing.assert_close(all_parameters(learner), all_parameters(ppo), rtol=0, atol=0)
    assert learner._n_updates == ppo._n_updates  # the same epochs (target_kl may stop both early)


def zero_advantage_learner(**kwargs) -> PenalizedPPO:
    """A learner whose own loss has no gradient: zero advantages, no value or entropy term, plain SGD."""
    learner = make_learner(normalize_advantage=False, vf_coef=0.0, ent_coef=0.0,
                           policy_kwargs=dict(net_arch=[32, 32], optimizer_class=th.optim.SGD), **kwargs)
    learner.rollout_buffer.advantages[:] = 0.0
    return learner


def test_penalty_gradient_enters_every_minibatch_step():
    # PPO's loss has zero gradient here, so only the penalty k * sum(log_std) moves the parameters:
    # with SGD, each of the n_epochs * (buffer / batch_size) steps moves every log-std by -lr * k exactly.
    k, lr = 0.5, 0.01
    learner = zero_advantage_learner(learning_rate=lr, max_grad_norm=100.0)
    before = learner.policy.log_std.detach().clone()
    learner.train(penalty=lambda policy: k * policy.log_std.sum())
    n_steps = HYPERPARAMETERS["n_epochs"] * (N_ENVS * N_STEPS // HYPERPARAMETERS["batch_size"])
    th.testing.assert_close(learner.policy.log_std.detach(), before - n_steps * lr * k)
    assert learner.logger.name_to_value["train/penalty"] == pytest.approx(k * float(before.sum()), abs=0.1)


def test_gradient_clipping_applies_to_loss_plus_penalty():
    # gradient (k, k) on the two log-stds has norm k * sqrt(2); PPO clips the whole gradient to max_grad_norm
    k, lr, max_norm = 1.0, 0.01, 0.1
    learner = zero_advantage_learner(learning_rate=lr, max_grad_norm=max_norm)
    before = learner.policy.log_std.detach().clone()
    learner.train(penalty=lambda policy: k * policy.log_std.sum())
    n_steps = HYPERPARAMETERS["n_epochs"] * (N_ENVS * N_STEPS // HYPERPARAMETERS["batch_size"])
    th.testing.assert_close(learner.policy.log_std.detach(), before - n_steps * lr * max_norm / np.sqrt(2))


class CountingPenalty:
    """A subsampled penalty that records the fractions it is asked for (its value: k * sum(log_std))."""

    def __init__(self, k: float = 0.0) -> None:
        self.k = k
        self.fractions: list[float] = []

    def __call__(self, policy) -> th.Tensor:
        return self.k * policy.log_std.sum()

    def subsample(self, fraction: float):
        self.fractions.append(fraction)
        return self


@pytest.mark.parametrize("penalty_fraction, expected", [(None, 32 / 128), (0.5, 0.5)])
def test_a_subsampled_penalty_is_drawn_anew_for_every_minibatch_step(penalty_fraction, expected):
    learner = make_learner(penalty_fraction=penalty_fraction)
    penalty = CountingPenalty()
    learner.train(penalty=penalty)
    n_steps = HYPERPARAMETERS["n_epochs"] * (N_ENVS * N_STEPS // HYPERPARAMETERS["batch_size"])
    assert penalty.fractions == [expected] * n_steps


def test_the_whole_penalty_is_used_at_fraction_one():
    learner = make_learner(penalty_fraction=1.0)
    penalty = CountingPenalty()
    learner.train(penalty=penalty)
    assert penalty.fractions == []


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_nonfinite_penalty_skips_every_step_and_parameters_stay(bad):
    learner = make_learner()
    before = all_parameters(learner)
    with pytest.warns(RuntimeWarning, match="Non-finite gradient"):
        learner.train(penalty=lambda policy: bad * policy.log_std.sum())
    assert th.equal(all_parameters(learner), before)
    n_steps = HYPERPARAMETERS["n_epochs"] * (N_ENVS * N_STEPS // HYPERPARAMETERS["batch_size"])
    assert learner.logger.name_to_value["train/nonfinite_rejections"] == n_steps


def test_nonfinite_loss_is_skipped_and_the_optimizer_is_restored():
    learner = make_learner()
    learner.rollout_buffer.returns[:] = np.nan  # the value loss becomes NaN
    optimizer, before = learner.policy.optimizer, all_parameters(learner)
    with pytest.warns(RuntimeWarning, match="Non-finite gradient"):
        learner.train()
    assert th.equal(all_parameters(learner), before)
    assert learner.policy.optimizer is optimizer  # the update's wrapper is gone


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(use_sde=True), "does not support gSDE"),
        (dict(rollout_buffer_class=object), "RolloutBuffer and DictRolloutBuffer"),
        (dict(penalty_fraction=0.0), r"penalty_fraction must be in \(0, 1\]"),
        (dict(penalty_fraction=1.5), r"penalty_fraction must be in \(0, 1\]"),
    ],
)
def test_unsupported_options_are_refused(kwargs, message):
    env = make_vec_env(PointGoalEnv, n_envs=1)
    with pytest.raises(ValueError, match=message):
        PenalizedPPO.for_context("MlpPolicy", env.observation_space, env.action_space, 1, **kwargs)


def test_multi_discrete_actions_are_refused():
    with pytest.raises(ValueError, match="PenalizedPPO supports Box and Discrete"):
        PenalizedPPO.for_context("MlpPolicy", spaces.Box(-1, 1, (4,)), spaces.MultiDiscrete([2, 3]), 1)


def test_learns_on_its_own_as_ppo():
    model = PenalizedPPO("MlpPolicy", make_vec_env(PointGoalEnv, n_envs=2, seed=0), seed=0, **HYPERPARAMETERS)
    model.learn(2 * N_ENVS * N_STEPS)
    assert model.num_timesteps == 2 * N_ENVS * N_STEPS and model._n_updates == 2 * HYPERPARAMETERS["n_epochs"]
