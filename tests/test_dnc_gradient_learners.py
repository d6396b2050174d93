"""DnC with the learners built on SB3's gradient algorithms (PPO, A2C): what works with TRPO learners works
with them, the penalty pulls the local policies together, and the central policy learns."""

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import SubprocVecEnv, VecNormalize
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from sb3_dnc import DnC
from sb3_dnc.dnc.penalized_a2c import PenalizedA2C
from sb3_dnc.dnc.penalized_ppo import PenalizedPPO
from sb3_dnc.dnc.penalized_trpo import PenalizedTRPO
from tests.point_env import PointGoalEnv
from tests.test_dnc import FAST, actors_equal, goal_quadrant, merged, point_env
from tests.test_learning import central_returns_before_and_after, mean_pairwise_kl

# FAST's n_critic_updates is TRPO's (None drops it); A2C takes no batch_size either
PPO_FAST = merged(FAST, local_learner="ppo", local_kwargs=dict(n_critic_updates=None, batch_size=32, n_epochs=2))
A2C_FAST = merged(FAST, local_learner="a2c", local_kwargs=dict(n_critic_updates=None))
FAST_BY_LEARNER = {"ppo": PPO_FAST, "a2c": A2C_FAST}
LEARNER_CLASSES = {"ppo": PenalizedPPO, "a2c": PenalizedA2C}
SMALL = dict(n_steps=200, n_partition_samples=1000, local_learner="ppo", learning_rate=1e-3,
             local_kwargs=dict(n_epochs=10, batch_size=50), policy_kwargs=dict(net_arch=[64, 64]), seed=0)
# A2C: one RMSprop step per iteration on the whole batch, at a larger step than SB3's 7e-4 for this tiny task
SMALL_A2C = dict(n_steps=200, n_partition_samples=1000, local_learner="a2c", learning_rate=3e-3,
                 policy_kwargs=dict(net_arch=[64, 64]), seed=0)
SMALL_BY_LEARNER = {"ppo": SMALL, "a2c": SMALL_A2C}


@pytest.mark.parametrize("learner", ["ppo", "a2c"])
@pytest.mark.parametrize(
    "variant, distillations, reset",
    [("dnc", 2, True), ("centralized", 2, True), ("unconstrained", 2, True), ("distral", 4, False),
     ("no_distillation", 0, False)],
)
def test_every_variant_with_gradient_learners(learner, variant, distillations, reset):
    model = DnC("MlpPolicy", point_env(), variant=variant, penalty=0.5, distillation_period=2,
                **FAST_BY_LEARNER[learner], seed=1)
    assert all(type(local) is LEARNER_CLASSES[learner] for local in model.learners)
    if learner == "ppo":
        assert model.learners[0].n_epochs == 2 and model.learners[0].batch_size == 32
    model.learn(4 * 4 * FAST["n_steps"])
    assert model._n_updates == 4 and model.n_distillations == distillations
    assert all(actors_equal(local, model.policy) for local in model.local_policies) == reset


def test_trpo_stays_the_default_learner():
    model = DnC("MlpPolicy", point_env(), **FAST)
    assert model.local_learner == "trpo" and all(type(learner) is PenalizedTRPO for learner in model.learners)
    assert DnC("MlpPolicy", point_env(), **{**PPO_FAST, "local_learner": PenalizedPPO}).learners[0].n_epochs == 2


@pytest.mark.parametrize("learner, local_kwargs, read", [
    ("ppo", dict(n_epochs=3, clip_range=0.1, ent_coef=0.01), lambda local: (local.n_epochs, local.clip_range(1.0),
                                                                            local.ent_coef)),
    ("a2c", dict(ent_coef=0.01, vf_coef=0.3, max_grad_norm=0.7), lambda local: (local.ent_coef, local.vf_coef,
                                                                                local.max_grad_norm)),
])
def test_save_load_restores_the_learners_and_learning_continues(tmp_path, learner, local_kwargs, read):
    settings = merged(FAST_BY_LEARNER[learner], local_kwargs=local_kwargs)
    model = DnC("MlpPolicy", point_env(), distillation_period=2, **settings, seed=0)
    model.learn(3 * 4 * FAST["n_steps"])
    model.save(tmp_path / "dnc")
    loaded = DnC.load(tmp_path / "dnc", env=point_env(seed=5))
    assert loaded.local_learner == learner and loaded.local_kwargs == settings["local_kwargs"]
    for local in loaded.learners:
        assert type(local) is LEARNER_CLASSES[learner]
        assert read(local) == tuple(local_kwargs.values())
    obs = np.stack([PointGoalEnv().reset(seed=s)[0] for s in range(16)])
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    for a, b in zip(model.local_policies, loaded.local_policies):
        for (name, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items()):
            assert th.equal(x, y), name
        assert len(b.optimizer.state_dict()["state"]) > 0  # the optimizer's moments (Adam, RMSprop), actor and critic
    loaded.learn(4 * FAST["n_steps"], reset_num_timesteps=False)
    assert loaded._n_updates == 4 and loaded.n_distillations == 2


@pytest.mark.parametrize("learner, own_keys", [("ppo", ("approx_kl", "clip_fraction", "policy_gradient_loss")),
                                               ("a2c", ("policy_loss", "entropy_loss"))])
def test_tensorboard_keys_per_context(tmp_path, learner, own_keys):
    model = DnC("MlpPolicy", point_env(), tensorboard_log=str(tmp_path), distillation_period=1,
                **FAST_BY_LEARNER[learner], seed=0)
    model.learn(2 * 4 * FAST["n_steps"])
    (event_file,) = tmp_path.glob("DnC_1/events.out.tfevents.*")
    keys = set(EventAccumulator(str(event_file)).Reload().Tags()["scalars"])
    expected = {"rollout/ep_rew_mean", "dnc/pairwise_kl_mean", "distillation/loss_after"}
    for i in range(4):
        expected |= {f"context_{i}/{key}" for key in ("ep_rew_mean", "penalty", "value_loss", "std", "rho",
                                                       "kl_to_central", *own_keys)}
    assert expected <= keys, expected - keys


def test_subprocess_envs_under_vec_normalize():
    env = VecNormalize(point_env(vec_env_cls=SubprocVecEnv, horizon=5))
    model = DnC("MlpPolicy", env, partition=goal_quadrant, **PPO_FAST, seed=0)
    model.learn(2 * 4 * FAST["n_steps"])
    # the k-th slot's current episode started in context k: its goal (constant in an episode) shows it
    np.testing.assert_array_equal(goal_quadrant(env.get_original_obs()), np.arange(4))
    env.close()


@pytest.mark.parametrize("learner", ["ppo", "a2c"])
def test_dict_observations_and_discrete_actions(learner):
    env = point_env(dict_observations=True, discrete=True)
    model = DnC("MultiInputPolicy", env, context_features=["desired_goal"], penalty=1.0, **FAST_BY_LEARNER[learner],
                seed=0)
    model.learn(2 * 4 * FAST["n_steps"])
    assert np.isfinite(model.logger.name_to_value["context_0/penalty"])
    assert evaluate_policy(model, env, n_eval_episodes=2)[0] < 0


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        (dict(local_kwargs=dict(cg_damping=0.1)), ValueError,
         "cg_damping in local_kwargs: not hyperparameters of the PenalizedPPO learner"),
        (dict(target_kl=0.01), TypeError, r"target_kl -> local_kwargs=\{'target_kl': \.\.\.\}"),
        (dict(local_kwargs=dict(n_steps=64)), ValueError,
         "n_steps in local_kwargs: DnC's own argument.* set it for every learner"),
        (dict(local_learner="a3c"), ValueError,
         r"Unknown local learner 'a3c'; expected one of \['a2c', 'ppo', 'trpo'\]"),
        (dict(local_learner="a2c"), ValueError,
         r"batch_size, n_epochs in local_kwargs: not hyperparameters of the PenalizedA2C learner"),
        (dict(local_kwargs=dict(n_epoch=3)), ValueError, "n_epoch in local_kwargs: not hyperparameters"),
        (dict(central_rl=dict(n_epoch=3)), ValueError, "n_epoch in central_rl: not hyperparameters"),
    ],
)
def test_misplaced_learner_hyperparameters_are_refused(kwargs, error, message):
    with pytest.raises(error, match=message):
        DnC("MlpPolicy", point_env(), **merged(PPO_FAST, **kwargs))


# PPO takes 10 epochs of minibatch steps per iteration, A2C one RMSprop step: A2C's locals move less either way
@pytest.mark.parametrize("learner, most", [("ppo", 0.1), ("a2c", 0.3)])
def test_penalty_pulls_the_local_policies_together(learner, most):
    divergences = {}
    for alpha in (0.0, 50.0):
        model = DnC("MlpPolicy", make_vec_env(PointGoalEnv, n_envs=4, seed=0), variant="no_distillation",
                    penalty=alpha, **SMALL_BY_LEARNER[learner])
        model.learn(4 * 200 * 4)
        divergences[alpha] = mean_pairwise_kl(model)
    assert divergences[0.0] > 0.02  # unconstrained locals drift apart on this task
    assert divergences[50.0] < most * divergences[0.0]


@pytest.mark.parametrize("learner", ["ppo", "a2c"])
def test_central_policy_return_improves_with_gradient_learners(learner):
    before, after = central_returns_before_and_after(SMALL_BY_LEARNER[learner], iterations=8)
    # standing still scores -20 (distance 1 for 20 steps); reaching the goal at full speed scores about -5.5
    assert before < -18
    assert after > -14
