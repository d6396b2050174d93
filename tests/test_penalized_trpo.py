"""The penalized TRPO learner: equal to sb3-contrib's TRPO without a penalty; the penalty drives the search
direction and the line search; unsupported TRPO options are refused."""

import copy
import math
import warnings

import numpy as np
import pytest
import torch as th
from sb3_contrib import TRPO
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from torch.nn.utils import parameters_to_vector, vector_to_parameters

from sb3_dnc.dnc.penalized_trpo import PenalizedTRPO
from sb3_dnc.dnc.policies import actor_parameters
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


def make_learner(seed: int = 0, discrete: bool = False, kl_direction: str = "new_old", **kwargs) -> PenalizedTRPO:
    """A local learner (no env) whose buffer holds one rollout collected with its own initial policy."""
    env, buffer = collected_buffer(seed, discrete, **kwargs)
    learner = PenalizedTRPO.for_context("MlpPolicy", env.observation_space, env.action_space, N_ENVS, seed=seed,
                                        kl_direction=kl_direction, **{**HYPERPARAMETERS, **kwargs})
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


def diagonal_gaussian_kl(mean_p, std_p, mean_q, std_q) -> np.ndarray:
    """KL(p || q) of two diagonal Gaussians, per state (summed over the last axis), by the closed form."""
    per_dim = np.log(std_q / std_p) + (std_p**2 + (mean_p - mean_q) ** 2) / (2 * std_q**2) - 0.5
    return per_dim.sum(-1)


def whole_batch(learner):
    return learner._actor_batch(next(learner.rollout_buffer.get(None)))


@pytest.mark.parametrize("kl_direction", ["old_new", "new_old"])
def test_objective_kl_is_the_closed_form_kl_of_its_direction(kl_direction):
    # A step that shifts the action means by (0.2, -0.1) on every state and the log-std by (0.3, -0.2): from the
    # initial std 1 (log_std_init 0) the KL per state is the same on every state, in closed form.
    learner = make_learner(kl_direction=kl_direction)
    batch = whole_batch(learner)
    shift, log_std_shift = np.array([0.2, -0.1]), np.array([0.3, -0.2])
    with th.no_grad():
        learner.policy.action_net.bias.add_(th.as_tensor(shift, dtype=th.float32))
        learner.policy.log_std.add_(th.as_tensor(log_std_shift, dtype=th.float32))
        kl = learner.objective(batch).kl.item()
    old_mean, old_std = np.zeros(2), np.ones(2)
    new_mean, new_std = shift, np.exp(log_std_shift)
    old_new = diagonal_gaussian_kl(old_mean, old_std, new_mean, new_std)
    new_old = diagonal_gaussian_kl(new_mean, new_std, old_mean, old_std)
    # by hand for one dimension: KL(old || new) = eta + (1 + delta^2) exp(-2 eta) / 2 - 1/2 (std_old = 1)
    assert old_new == pytest.approx(sum(e + (1 + d**2) * math.exp(-2 * e) / 2 - 0.5
                                        for d, e in zip(shift, log_std_shift)))
    assert abs(old_new - new_old) > 0.01  # the two directions differ at this step
    assert kl == pytest.approx(old_new if kl_direction == "old_new" else new_old, rel=1e-5)


@pytest.mark.parametrize("kl_direction", ["old_new", "new_old"])
def test_an_update_keeps_the_kl_of_its_direction_below_target_kl(kl_direction):
    learner = make_learner(kl_direction=kl_direction)
    obs = whole_batch(learner).observations
    with th.no_grad():
        before = copy.copy(learner.policy.get_distribution(obs)).distribution
    learner.train()
    assert learner.logger.name_to_value["train/is_line_search_success"] == 1.0
    with th.no_grad():
        after = learner.policy.get_distribution(obs).distribution
    old = (before.mean.numpy().astype(np.float64), before.stddev.numpy().astype(np.float64))
    new = (after.mean.numpy().astype(np.float64), after.stddev.numpy().astype(np.float64))
    kl = diagonal_gaussian_kl(*old, *new) if kl_direction == "old_new" else diagonal_gaussian_kl(*new, *old)
    assert 0 < kl.mean() < learner.target_kl
    assert kl.mean() == pytest.approx(learner.logger.name_to_value["train/kl_divergence_loss"], rel=1e-3)


def test_the_two_directions_agree_to_second_order_for_small_steps():
    # KL(p || q) and KL(q || p) share their second-order term (the Fisher), so their ratio is 1 + O(step)
    learner = make_learner()
    batch = whole_batch(learner)
    params = actor_parameters(learner.policy)
    start = parameters_to_vector(params).detach().clone()
    direction = th.randn(start.shape, generator=th.Generator().manual_seed(0))
    direction /= direction.norm()
    gaps = []
    for step in (1.0, 0.1):
        with th.no_grad():
            vector_to_parameters(start + step * direction, params)
            kls = {}
            for kl_direction in ("old_new", "new_old"):
                learner.kl_direction = kl_direction
                kls[kl_direction] = learner.objective(batch).kl.item()
        gaps.append(abs(kls["old_new"] / kls["new_old"] - 1))
    assert gaps[1] < 0.01
    assert gaps[1] < 0.2 * gaps[0]  # the gap shrinks with the step: first order in it


def test_kl_direction_is_saved_with_the_model(tmp_path):
    model = PenalizedTRPO("MlpPolicy", make_vec_env(PointGoalEnv, n_envs=1), kl_direction="old_new", **HYPERPARAMETERS)
    model.save(tmp_path / "model")
    assert PenalizedTRPO.load(tmp_path / "model").kl_direction == "old_new"
    assert PenalizedTRPO("MlpPolicy", make_vec_env(PointGoalEnv, n_envs=1)).kl_direction == "new_old"


def test_unknown_kl_direction_is_refused():
    with pytest.raises(ValueError, match="Unknown kl_direction 'old_old'.*\"new_old\".*\"old_new\""):
        PenalizedTRPO("MlpPolicy", make_vec_env(PointGoalEnv, n_envs=1), kl_direction="old_old")


def test_logged_std_is_the_floored_std():
    # both log-stds below the floor 0.5: the distribution's std is 0.5 in both dimensions, before and after a step
    # (the floored log-std gets no gradient, so the step leaves it where it is)
    from sb3_dnc.dnc.policies import MlpPolicy

    env, buffer = collected_buffer()
    settings = {**HYPERPARAMETERS, "policy_kwargs": dict(net_arch=[32, 32], min_std=0.5)}
    learner = PenalizedTRPO.for_context(MlpPolicy, env.observation_space, env.action_space, N_ENVS, seed=0, **settings)
    learner.rollout_buffer = buffer
    learner.set_logger(configure(None, []))
    with th.no_grad():
        learner.policy.log_std.copy_(th.tensor([math.log(0.1), math.log(0.2)]))
    learner.train()
    assert learner.logger.name_to_value["train/is_line_search_success"] == 1.0
    assert learner.logger.name_to_value["train/std"] == pytest.approx(0.5)
    np.testing.assert_allclose(learner.policy.log_std.detach().numpy(), np.log([0.1, 0.2]), rtol=1e-6)


def fisher_products(learner, batch, vector):
    """The Fisher-vector product the learner's conjugate gradient uses on a batch (its subsample's KL)."""
    kl = learner._fisher_kl(batch) if learner.fisher_sub_sampling_factor > 1 else learner.objective(batch).kl
    params, _, kl_grad, _ = learner._compute_actor_grad(kl, learner.objective(batch).value)
    return learner.hessian_vector_product(params, kl_grad, vector)


@pytest.mark.parametrize("kl_direction", ["new_old", "old_new"])
def test_the_fisher_on_every_kth_state_is_the_fisher_of_those_states(kl_direction):
    """On a batch whose states repeat in runs of k, every k-th state has the whole batch's Fisher matrix."""
    k = 4
    full, sub = make_learner(kl_direction=kl_direction), make_learner(kl_direction=kl_direction)
    sub.fisher_sub_sampling_factor = k  # the same initial policy and rollout
    batch = whole_batch(full)
    repeated = copy.copy(batch)
    repeated.observations = batch.observations[:32].repeat_interleave(k, dim=0)  # 32 states, each k times in a run
    with th.no_grad():
        repeated.old_distribution = copy.copy(full.policy.get_distribution(repeated.observations))
    vector = th.randn_like(actor_vector(full))
    expected = fisher_products(full, repeated, vector)
    got = fisher_products(sub, repeated, vector)
    assert th.allclose(got, expected, rtol=1e-5, atol=1e-6)
    # on the collected batch (no repeats) the subsample's products differ, and the update still takes a step
    assert not th.allclose(fisher_products(sub, batch, vector), fisher_products(full, batch, vector), rtol=1e-3)
    before = actor_vector(sub)
    sub.train()
    assert not th.equal(actor_vector(sub), before)


@pytest.mark.parametrize("factor", [0, 2.5, True, "5"])
def test_bad_fisher_sub_sampling_factors_are_refused(factor):
    env = make_vec_env(PointGoalEnv, n_envs=N_ENVS)
    with pytest.raises(ValueError, match="fisher_sub_sampling_factor must be an integer >= 1"):
        PenalizedTRPO.for_context("MlpPolicy", env.observation_space, env.action_space, N_ENVS,
                                  fisher_sub_sampling_factor=factor, **HYPERPARAMETERS)
