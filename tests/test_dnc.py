"""The DnC algorithm as an SB3 algorithm: construction, variants, environments, save/load, callbacks, logs."""

import copy
import warnings

import numpy as np
import pytest
import torch as th
import yaml
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from sb3_dnc import DnC, shipped
from sb3_dnc.dnc.distillation import CentralSchedule
from sb3_dnc.dnc.policies import MlpPolicy, MultiInputPolicy, actor_parameters
from sb3_dnc.methods import METHODS, CentralizedDnC, Distral, DnCNoDistillation, UnconstrainedDnC
from tests.point_env import ConstantStartEnv, GoalFixedAfterResets, NaNInThirdQuadrantEnv, PointGoalEnv

FAST = dict(n_steps=32, n_partition_samples=400, local_kwargs=dict(n_critic_updates=1),
            distillation_kwargs=dict(n_epochs=2, batch_size=64))
#: the keys of DnC's arguments that hold one collaborator's settings (merged key by key by :func:`merged`)
NESTED = ("local_kwargs", "distillation_kwargs")


def merged(base, **overrides):
    """``base`` with ``overrides``; ``local_kwargs`` and ``distillation_kwargs`` merge key by key (a None value drops
    the key: the collaborator's default)."""
    out = dict(base)
    for key, value in overrides.items():
        if key in NESTED:
            value = {name: v for name, v in {**out.get(key, {}), **value}.items() if v is not None}
        out[key] = value
    return out


def point_env(n_envs=4, seed=0, vec_env_cls=DummyVecEnv, env_class=PointGoalEnv, **env_kwargs):
    # "forkserver" is safe without an `if __name__ == "__main__"` guard; the env comes from an importable module
    kwargs = dict(start_method="forkserver") if vec_env_cls is SubprocVecEnv else None
    return make_vec_env(
        env_class, n_envs=n_envs, seed=seed, vec_env_cls=vec_env_cls, vec_env_kwargs=kwargs, env_kwargs=env_kwargs
    )


def goal_quadrant(observations):
    angle = np.arctan2(observations[:, 3], observations[:, 2])
    return ((angle + np.pi) // (np.pi / 2)).astype(int).clip(0, 3)


def actors_equal(a, b) -> bool:
    return all(th.equal(x, y) for x, y in zip(actor_parameters(a), actor_parameters(b), strict=True))


def critic_state(policy):
    return {name: p.detach().clone() for name, p in policy.named_parameters() if "value" in name}


def test_env_id_as_only_argument_builds_one_slot_per_context():
    model = DnC("Pendulum-v1", **FAST, seed=0)
    assert model.env.num_envs == 4 and model.n_contexts == 4
    assert len(model.local_policies) == 4 and model.policy_class is MlpPolicy
    assert model.partition.weights.sum() == pytest.approx(1.0)
    # Appendix A network for actor and critic, learned state-independent log-std initialised to 0
    linear = [m.out_features for m in model.policy.mlp_extractor.policy_net if isinstance(m, th.nn.Linear)]
    assert linear == [150, 100, 50]
    assert th.equal(model.policy.log_std, th.zeros_like(model.policy.log_std))


def test_sb3_style_construction_with_n_envs_per_context():
    model = DnC("MlpPolicy", "Pendulum-v1", n_contexts=2, n_envs_per_context=3, **FAST)
    assert model.env.num_envs == 6 and model.n_envs_per_context == 3
    model.learn(2 * 6 * FAST["n_steps"])
    assert model.num_timesteps == 2 * 6 * FAST["n_steps"]  # every env step of every context


def test_locals_start_equal_to_the_central_policy():
    model = DnC("MlpPolicy", point_env(), **FAST, seed=0)
    for local in model.local_policies:
        assert actors_equal(local, model.policy)


@pytest.mark.parametrize(
    "variant, period, distillations, reset",
    [
        ("dnc", 2, 2, True),
        ("centralized", 2, 2, True),
        ("unconstrained", 2, 2, True),
        ("distral", 2, 4, False),
        ("no_distillation", 2, 0, False),
    ],
)
def test_every_variant_through_two_distillation_cycles(variant, period, distillations, reset):
    model = DnC("MlpPolicy", point_env(), variant=variant, penalty=0.5, distillation_period=period, **FAST, seed=1)
    central_before = [p.detach().clone() for p in actor_parameters(model.policy)]
    model.learn(4 * 4 * FAST["n_steps"])
    assert model._n_updates == 4
    assert model.n_distillations == distillations
    locals_at_central = all(actors_equal(local, model.policy) for local in model.local_policies)
    assert locals_at_central == reset
    central_moved = any(not th.equal(a, b) for a, b in zip(central_before, actor_parameters(model.policy)))
    assert central_moved == (distillations > 0)


def test_unknown_variant_lists_the_valid_ones():
    with pytest.raises(ValueError, match="expected one of .*'distral'.*'dnc'"):
        DnC("MlpPolicy", point_env(), variant="dcn")


def test_variant_classes_of_the_method_table():
    expected = {"dnc": (DnC, "dnc"), "centralized_dnc": (CentralizedDnC, "centralized"),
                "distral": (Distral, "distral"), "unconstrained_dnc": (UnconstrainedDnC, "unconstrained"),
                "dnc_no_distillation": (DnCNoDistillation, "no_distillation")}
    for name, (cls, variant) in expected.items():
        assert METHODS[name] is cls and cls.default_variant == variant
        model = cls("MlpPolicy", point_env(), **FAST)
        assert model.variant == variant and model.variant_settings.method == name


def test_distillation_lowers_kl_and_reset_keeps_critics():
    model = DnC("MlpPolicy", point_env(), distillation_period=1000,
                **merged(FAST, distillation_kwargs=dict(n_epochs=30)), seed=2)
    model.learn(3 * 4 * FAST["n_steps"])
    states = th.as_tensor(np.stack([PointGoalEnv().reset(seed=s)[0] for s in range(200)]))

    contexts = model.partition(states.numpy())

    def kl_to_central(context, local):  # E_{s in context} KL(pi_i || pi_c) from the Gaussians' parameters, by hand
        own = states[contexts == context]
        with th.no_grad():
            mu_i, mu_c = local.get_distribution(own).distribution.mean, model.policy.get_distribution(own).distribution.mean
            s_i, s_c = local.log_std.exp(), model.policy.log_std.exp()
            return (th.log(s_c / s_i) + (s_i**2 + (mu_i - mu_c) ** 2) / (2 * s_c**2) - 0.5).sum(-1).mean().item()

    before = [kl_to_central(i, local) for i, local in enumerate(model.local_policies)]
    critics = [critic_state(local) for local in model.local_policies]
    assert min(before) > 0
    stats = model.distiller.distill(list(model.local_policies), model.partition.weights)
    after = [kl_to_central(i, local) for i, local in enumerate(model.local_policies)]
    assert np.mean(after) < 0.5 * np.mean(before)
    assert stats["loss_after"] < stats["loss_before"]
    model.distill()
    for local, critic in zip(model.local_policies, critics):
        assert actors_equal(local, model.policy)
        assert all(th.equal(critic[name], p) for name, p in local.named_parameters() if "value" in name)


def test_every_episode_in_the_buffers_starts_in_its_context():
    model = DnC("MlpPolicy", point_env(n_envs=8, horizon=5), partition=goal_quadrant, **FAST, seed=0)
    model.learn(8 * FAST["n_steps"])
    for context, learner in enumerate(model.learners):
        starts = learner.rollout_buffer.episode_starts.astype(bool)
        observations = learner.rollout_buffer.observations.reshape(-1, 4)[starts.reshape(-1)]
        assert len(observations) >= 2 * FAST["n_steps"] // 5
        np.testing.assert_array_equal(goal_quadrant(observations), context)


@pytest.mark.parametrize("vec_env_cls, normalize", [(DummyVecEnv, False), (DummyVecEnv, True), (SubprocVecEnv, True)])
def test_vec_env_kinds(vec_env_cls, normalize):
    env = point_env(vec_env_cls=vec_env_cls, horizon=5)
    if normalize:
        env = VecNormalize(env)
    model = DnC("MlpPolicy", env, **FAST, partition=goal_quadrant, seed=0)
    model.learn(2 * 4 * FAST["n_steps"])
    raw = model.get_vec_normalize_env().get_original_obs() if normalize else model._last_obs
    assert model.num_timesteps == 2 * 4 * FAST["n_steps"]
    assert raw.shape == (4, 4)
    # the k-th slot's current episode started in context k: its goal (constant in an episode) shows it
    np.testing.assert_array_equal(goal_quadrant(raw), np.arange(4))
    env.close()


def test_discrete_actions():
    model = DnC("MlpPolicy", point_env(discrete=True), **FAST, seed=0)
    model.learn(2 * 4 * FAST["n_steps"])
    action, _ = model.predict(np.zeros(4, dtype=np.float32))
    assert model.action_space.contains(np.int64(action))


def test_dict_observations_with_chosen_keys():
    env = point_env(dict_observations=True)
    model = DnC("MultiInputPolicy", env, context_features=["desired_goal"], **FAST, seed=0)
    model.learn(2 * 4 * FAST["n_steps"])
    assert evaluate_policy(model, env, n_eval_episodes=2)[0] < 0
    auto = DnC(env, **FAST)  # env alone: the policy follows the observation space
    assert auto.policy_class is MultiInputPolicy


def test_declared_context_features_are_used():
    model = DnC("MlpPolicy", point_env(), **FAST, seed=0)  # PointGoalEnv declares context_features = (2, 3)
    assert model.partition.features == (2, 3)


def test_save_load_restores_everything_and_learning_continues(tmp_path):
    env = point_env()
    model = DnC("MlpPolicy", env, distillation_period=2, **FAST, seed=0)
    model.learn(3 * 4 * FAST["n_steps"])
    model.save(tmp_path / "dnc")
    loaded = DnC.load(tmp_path / "dnc", env=point_env(seed=5))
    obs = np.stack([PointGoalEnv().reset(seed=s)[0] for s in range(16)])
    np.testing.assert_array_equal(model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0])
    ensemble, loaded_ensemble = model.local_ensemble(), loaded.local_ensemble()
    np.testing.assert_array_equal(ensemble.predict(obs, deterministic=True)[0],
                                  loaded_ensemble.predict(obs, deterministic=True)[0])
    for a, b in zip(model.local_policies, loaded.local_policies):
        for (name, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items()):
            assert th.equal(x, y), name
        assert a.optimizer.state_dict()["state"].keys() == b.optimizer.state_dict()["state"].keys()
        assert len(b.optimizer.state_dict()["state"]) > 0
    np.testing.assert_array_equal(model.partition(obs), loaded.partition(obs))
    assert loaded._n_updates == 3 and loaded.num_timesteps == model.num_timesteps
    loaded.learn(4 * FAST["n_steps"], reset_num_timesteps=False)
    assert loaded._n_updates == 4 and loaded.n_distillations == 2
    assert loaded.num_timesteps == model.num_timesteps + 4 * FAST["n_steps"]


def test_load_with_mismatched_spaces_is_rejected(tmp_path):
    model = DnC("MlpPolicy", point_env(), **FAST)
    model.save(tmp_path / "dnc")
    with pytest.raises(ValueError, match="spaces do not match"):
        DnC.load(tmp_path / "dnc", env=point_env(discrete=True))


def test_evaluate_policy_and_callbacks_work_unchanged(tmp_path):
    model = DnC("MlpPolicy", point_env(), **FAST, seed=0)
    eval_env = make_vec_env(PointGoalEnv, n_envs=1, seed=9)
    callbacks = [
        EvalCallback(eval_env, eval_freq=FAST["n_steps"], n_eval_episodes=2, log_path=str(tmp_path), verbose=0),
        CheckpointCallback(save_freq=FAST["n_steps"], save_path=str(tmp_path), name_prefix="dnc"),
    ]
    model.learn(2 * 4 * FAST["n_steps"], callback=callbacks)
    evaluations = np.load(tmp_path / "evaluations.npz")
    assert len(evaluations["timesteps"]) == 2
    checkpoints = sorted(tmp_path.glob("dnc_*_steps.zip"))
    assert len(checkpoints) == 2
    DnC.load(checkpoints[-1])
    mean, _ = evaluate_policy(model.local_ensemble(), eval_env, n_eval_episodes=3)
    assert np.isfinite(mean)


def test_local_ensemble_acts_with_the_policy_of_the_first_observation():
    model = DnC("MlpPolicy", point_env(), partition=goal_quadrant, **FAST, seed=0)
    with th.no_grad():  # make the local policies distinguishable: mean action = context id
        for context, local in enumerate(model.local_policies):
            local.action_net.weight.zero_()
            local.action_net.bias.fill_(context / 4)
    ensemble = model.local_ensemble()
    obs = np.stack([PointGoalEnv().reset(seed=s)[0] for s in range(12)])
    actions, state = ensemble.predict(obs, episode_start=np.ones(12, bool), deterministic=True)
    np.testing.assert_array_equal(state, goal_quadrant(obs))
    np.testing.assert_allclose(actions[:, 0], goal_quadrant(obs) / 4, atol=1e-6)
    # later in the episode the context is kept even when the observation would classify elsewhere
    shuffled = obs[::-1].copy()
    actions, _ = ensemble.predict(shuffled, state=state, episode_start=np.zeros(12, bool), deterministic=True)
    np.testing.assert_allclose(actions[:, 0], goal_quadrant(obs) / 4, atol=1e-6)
    single, _ = ensemble.predict(obs[0], deterministic=True)
    assert single.shape == (2,)


def test_tensorboard_keys(tmp_path):
    model = DnC("MlpPolicy", point_env(), tensorboard_log=str(tmp_path), distillation_period=1, **FAST, seed=0)
    model.learn(3 * 4 * FAST["n_steps"])
    (event_file,) = tmp_path.glob("DnC_1/events.out.tfevents.*")
    keys = set(EventAccumulator(str(event_file)).Reload().Tags()["scalars"])
    expected = {"rollout/ep_rew_mean", "dnc/pairwise_kl_mean", "dnc/pairwise_kl_max", "distillation/loss_before",
                "distillation/loss_after", "distillation/kl_to_central_mean"}
    for i in range(4):
        expected |= {f"context_{i}/{key}" for key in ("ep_rew_mean", "success_rate", "kl_divergence_loss", "penalty",
                                                       "is_line_search_success", "policy_objective", "rho",
                                                       "kl_to_central")}
    assert expected <= keys, expected - keys


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(n_contexts=0), "n_contexts must be an integer >= 1"),
        (dict(penalty=-1.0), "penalty"),
        (dict(distillation_period=0), "distillation_period must be an integer >= 1"),
        (dict(n_contexts=3), "not a multiple of n_contexts=3"),
    ],
)
def test_bad_hyperparameters(kwargs, message):
    with pytest.raises(ValueError, match=message):
        DnC("MlpPolicy", point_env(), **{**FAST, **kwargs})


def test_more_contexts_than_distinct_initial_states():
    with pytest.raises(ValueError, match="distinct initial states"):
        DnC("MlpPolicy", make_vec_env(ConstantStartEnv, n_envs=2), n_contexts=2, **FAST)


def test_unsupported_spaces():
    class MultiBinaryActions(PointGoalEnv):
        def __init__(self):
            super().__init__()
            self.action_space = spaces.MultiBinary(2)

    class DiscreteObservations(PointGoalEnv):
        def __init__(self):
            super().__init__()
            self.observation_space = spaces.Discrete(3)

    supported = r"only supports \(<class 'gymnasium.spaces.box.Box'>, <class 'gymnasium.spaces.discrete.Discrete'>\)"
    with pytest.raises(AssertionError, match=supported):
        DnC("MlpPolicy", make_vec_env(MultiBinaryActions, n_envs=1), n_contexts=1, **FAST)
    with pytest.raises(ValueError, match="Box and Dict observation spaces"):
        DnC("MlpPolicy", make_vec_env(DiscreteObservations, n_envs=1), n_contexts=1, **FAST)


def test_same_seed_same_partition_and_training():
    def train(seed):
        model = DnC("MlpPolicy", point_env(seed=seed), distillation_period=1, **FAST, seed=seed)
        centres = model.partition.centers
        model.learn(2 * 4 * FAST["n_steps"])
        return centres, th.cat([p.detach().flatten() for p in model.policy.parameters()])

    (centres, first), (same_centres, second), (_, other) = train(4), train(4), train(5)
    np.testing.assert_array_equal(centres, same_centres)
    assert th.equal(first, second)
    assert not th.equal(first, other)


def test_eval_callback_syncs_normalization_with_an_unrestricted_eval_env(tmp_path):
    model = DnC("MlpPolicy", VecNormalize(point_env()), **FAST, seed=0)
    eval_env = VecNormalize(make_vec_env(PointGoalEnv, n_envs=1, seed=9), training=False)
    callback = EvalCallback(eval_env, eval_freq=FAST["n_steps"], n_eval_episodes=2, log_path=str(tmp_path))
    model.learn(2 * 4 * FAST["n_steps"], callback=callback)
    np.testing.assert_array_equal(eval_env.obs_rms.mean, model.get_vec_normalize_env().obs_rms.mean)
    assert len(np.load(tmp_path / "evaluations.npz")["timesteps"]) == 2


def test_loaded_model_predicts_on_any_env_but_learns_only_on_whole_slots(tmp_path):
    model = DnC("MlpPolicy", point_env(), **FAST, seed=0)
    model.save(tmp_path / "dnc")
    single = make_vec_env(PointGoalEnv, n_envs=1, seed=0)
    loaded = DnC.load(tmp_path / "dnc", env=single)
    obs = single.reset()
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    with pytest.raises(ValueError, match="not a multiple of n_contexts=4"):
        loaded.learn(100)


def test_gymnasium_env_with_a_spec_as_only_argument():
    import gymnasium as gym

    model = DnC(gym.make("Pendulum-v1"), n_contexts=2, **FAST, seed=0)
    assert model.env.num_envs == 2 and model.policy_class is MlpPolicy
    model.learn(2 * FAST["n_steps"])
    assert model.num_timesteps == 2 * FAST["n_steps"]


# ------------------------------------------------------------------ defects of issue 12


@pytest.mark.parametrize("env_id, features", [("Pendulum-v1", None), (PointGoalEnv, (2, 3))])
def test_subprocess_envs_with_and_without_declared_context_features(env_id, features):
    # Pendulum declares no context_features: asking for them must not kill the worker processes
    env = VecNormalize(make_vec_env(env_id, n_envs=2, seed=0, vec_env_cls=SubprocVecEnv,
                                    vec_env_kwargs=dict(start_method="forkserver")))
    model = DnC("MlpPolicy", env, n_contexts=2, **FAST, seed=0)
    assert model.partition.features == features
    model.learn(2 * 2 * FAST["n_steps"])
    assert model.num_timesteps == 2 * 2 * FAST["n_steps"]
    env.close()


def test_an_unreachable_context_fails_after_max_context_resets():
    # every reset after the partition's 100 samples per env puts the goal at (1, 0), in context 2
    env = point_env(env_class=GoalFixedAfterResets, free_resets=100)
    model = DnC("MlpPolicy", env, partition=goal_quadrant, max_context_resets=7, **FAST, seed=0)
    assert env.get_attr("n_resets") == [100] * 4  # the partition's samples: 400 over 4 envs
    with pytest.raises(RuntimeError, match="in context 0 after 7 resets of slot 0"):
        model.learn(4 * FAST["n_steps"])
    assert env.get_attr("n_resets", indices=[0]) == [100 + 1 + 7]  # the VecEnv's reset, then 7 redraws


def test_max_context_resets_must_be_positive():
    with pytest.raises(ValueError, match="max_context_resets must be >= 1, got 0"):
        DnC("MlpPolicy", point_env(), max_context_resets=0, **FAST)


def test_learn_without_a_budget_uses_the_tasks_shipped_budget(monkeypatch, tmp_path):
    # the shipped budget of Picking is Appendix A's: 4 contexts x 30,000 samples x 1,000 iterations
    assert shipped.shipped_timesteps("dnc", "Picking-v0") == 4 * 30_000 * 1000
    assert shipped.shipped_timesteps("distral", "Catching-v0") == 4 * 30_000 * 750
    # a tiny budget in place of the shipped file: learn() trains exactly for it
    tiny = tmp_path / "dnc.yml"
    tiny.write_text(yaml.safe_dump({"Picking-v0": {"n_timesteps": 2 * 4 * 8}, "default": {"n_timesteps": 1}}))
    monkeypatch.setattr(shipped, "shipped_file", lambda name: tiny)
    model = DnC("Picking-v0", n_steps=8, n_partition_samples=100, local_kwargs=dict(n_critic_updates=1),
                distillation_kwargs=dict(n_epochs=1), seed=0)
    model.learn()
    assert model.num_timesteps == 2 * 4 * 8


def test_learn_without_a_budget_on_another_env_asks_for_total_timesteps():
    model = DnC("Pendulum-v1", n_contexts=2, **FAST)
    with pytest.raises(ValueError, match=r"learn\(\) needs total_timesteps for Pendulum-v1.*Picking-v0"):
        model.learn()


@pytest.mark.parametrize("normalize", [False, True])
def test_a_nan_observation_names_context_slot_and_step_and_leaves_the_weights(normalize):
    env = point_env(env_class=NaNInThirdQuadrantEnv, nan_step=5)
    if normalize:
        env = VecNormalize(env)
    model = DnC("MlpPolicy", env, partition=goal_quadrant, **FAST, seed=0)
    before = [p.detach().clone() for p in model.policy.parameters()]
    locals_before = [copy.deepcopy(local.state_dict()) for local in model.local_policies]
    with pytest.raises(ValueError, match="non-finite observation .* in context 0, slot 0, at step 5 of the VecEnv"):
        model.learn(4 * FAST["n_steps"])
    assert all(th.equal(a, b) for a, b in zip(before, model.policy.parameters()))
    for state, local in zip(locals_before, model.local_policies):
        assert all(th.equal(value, local.state_dict()[name]) for name, value in state.items())
    if normalize:
        assert np.isfinite(model.get_vec_normalize_env().obs_rms.mean).all()  # the NaN never reached the statistics


# ------------------------------------------------------------------ the paper's step size and the authors' schedule


def full_gaussian_kl(p, q, states) -> float:
    """E_s KL(p(.|s) || q(.|s)) of two diagonal Gaussian policies, summed over action dimensions, by hand."""
    with th.no_grad():
        mu_p, mu_q = p.get_distribution(states).distribution.mean, q.get_distribution(states).distribution.mean
        s_p, s_q = p.log_std.exp(), q.log_std.exp()
        return (th.log(s_q / s_p) + (s_p**2 + (mu_p - mu_q) ** 2) / (2 * s_q**2) - 0.5).sum(-1).mean().item()


class LocalsBeforeUpdate(BaseCallback):
    """Copies of the local policies at the end of every rollout, just before the update."""

    def __init__(self):
        super().__init__()
        self.copies = []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self.copies.append(copy.deepcopy(self.model.local_policies))


def test_target_kl_bounds_the_full_kl_of_each_local_step():
    model = DnC("MlpPolicy", point_env(), distillation_period=1000, n_steps=200, n_partition_samples=400,
                local_kwargs=dict(target_kl=0.01, n_critic_updates=1), seed=0)
    before = LocalsBeforeUpdate()
    model.learn(4 * 200, callback=before)
    for context, (old, new) in enumerate(zip(before.copies[0], model.local_policies)):
        states = th.as_tensor(model.learners[context].rollout_buffer.observations.reshape(-1, 4))
        kl = full_gaussian_kl(new, old, states)  # D_KL(pi_new || pi_old) on the context's states
        assert 0.001 < kl <= 0.01, (context, kl)


def test_authors_schedule_trains_the_central_policy_every_iteration_and_resets_every_r(monkeypatch):
    model = DnC("MlpPolicy", point_env(), distillation_period=3,
                **merged(FAST, distillation_kwargs=dict(between_distillations="authors")), seed=0)
    log_std_before_reset = []
    after_iteration = CentralSchedule.after_iteration

    def recording(schedule, iteration, distiller, locals_, *args, **kwargs):
        if schedule.full_at(iteration):  # the local log-stds as the local updates left them, before the full distillation
            log_std_before_reset.append([local.log_std.detach().clone() for local in locals_])
        return after_iteration(schedule, iteration, distiller, locals_, *args, **kwargs)

    monkeypatch.setattr(CentralSchedule, "after_iteration", recording)
    iteration = 4 * FAST["n_steps"]
    for done in range(1, 7):
        central = [p.detach().clone() for p in actor_parameters(model.policy)]
        model.learn(iteration, reset_num_timesteps=False)
        assert any(not th.equal(a, b) for a, b in zip(central, actor_parameters(model.policy))), done
        mean_networks_reset = all(
            th.equal(a, b) for local in model.local_policies
            for (name, a), b in zip(local.named_parameters(), model.policy.parameters()) if name not in ("log_std",)
            and "value" not in name
        )
        assert mean_networks_reset == (done % 3 == 0), done
    assert model.n_distillations == 2 and len(log_std_before_reset) == 2
    for kept, local in zip(log_std_before_reset[-1], model.local_policies):
        assert th.equal(kept, local.log_std)  # the reset kept the local log-std
        assert not th.equal(kept, model.policy.log_std)


def test_paper_schedule_leaves_the_central_policy_between_distillations():
    model = DnC("MlpPolicy", point_env(), distillation_period=3, **FAST, seed=0)
    central = [p.detach().clone() for p in actor_parameters(model.policy)]
    model.learn(2 * 4 * FAST["n_steps"])
    assert all(th.equal(a, b) for a, b in zip(central, actor_parameters(model.policy)))


@pytest.mark.parametrize("key", ["between_distillations", "first_distillation"])
def test_unknown_distillation_schedule_lists_the_valid_ones(key):
    with pytest.raises(ValueError, match=rf"Unknown {key} 'author'; expected one of \['authors', 'paper'\]"):
        DnC("MlpPolicy", point_env(), distillation_kwargs={key: "author"})


def test_unknown_distillation_kwargs_list_the_accepted_ones():
    with pytest.raises(ValueError, match=r"epochs in distillation_kwargs: expected some of .*between_distillations.*"
                                         r"n_epochs"):
        DnC("MlpPolicy", point_env(), **merged(FAST, distillation_kwargs=dict(epochs=3)))


@pytest.mark.parametrize(
    "kwargs, place",
    [
        (dict(target_kl=0.01), r"target_kl -> local_kwargs=\{'target_kl': \.\.\.\}"),
        (dict(n_critic_updates=1), r"n_critic_updates -> local_kwargs=\{'n_critic_updates': \.\.\.\}"),
        (dict(distillation_epochs=3), r"distillation_epochs -> distillation_kwargs=\{'n_epochs': \.\.\.\}"),
        (dict(distillation_schedule="authors"),
         r"distillation_schedule -> distillation_kwargs=\{'between_distillations': \.\.\.\}"),
        (dict(reset_schedule="authors"), r"reset_schedule -> distillation_kwargs=\{'first_distillation': \.\.\.\}"),
        (dict(local_algorithm="ppo"), r"local_algorithm -> local_learner"),
        (dict(central_n_steps=4), r"central_n_steps -> central_rl=\{'n_steps': \.\.\.\}"),
        (dict(concurrent_critics=False), r"concurrent_critics -> the attribute model\.critic_fit\.concurrent"),
    ],
)
def test_an_argument_of_the_flat_layout_names_where_it_went(kwargs, place):
    with pytest.raises(TypeError, match=rf"DnC no longer takes {next(iter(kwargs))} as its own argument\(s\): {place}"):
        DnC("MlpPolicy", point_env(), **FAST, **kwargs)


def test_a_budget_that_distils_rarely_warns_with_the_period_that_would_not():
    model = DnC("MlpPolicy", point_env(), distillation_period=100, **FAST, seed=0)
    iteration = 4 * FAST["n_steps"]  # 4 slots x 32 steps
    assert model.samples_per_iteration == iteration
    # 12 iterations at R = 100: no distillation; R = 4 would give 3
    with pytest.warns(UserWarning, match=r"runs 12 iterations of 128 samples.* distillation_period=100 .* reset 0 "
                                         r"time\(s\)\. Set distillation_period=4"):
        model.learn(12 * iteration)
    quiet = DnC("MlpPolicy", point_env(), distillation_period=4, **FAST, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", UserWarning)
        quiet.learn(12 * iteration)  # 3 distillations: no warning
        DnC("MlpPolicy", point_env(), variant="distral", **FAST, seed=0).learn(iteration)  # distils every iteration
