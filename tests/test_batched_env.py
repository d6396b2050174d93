"""The batched VecEnv (dnc_envs.batched) against a DummyVecEnv of the same tasks' Gymnasium envs.

The reference is independent of the batched code path: SB3's ``make_vec_env`` steps each task's
Gymnasium env (its own ``MjData`` and ``mj_step``) one by one, with SB3's own autoreset, time limits
(Gymnasium's ``TimeLimit``) and episode statistics (``Monitor``). The batched env must reproduce it
step for step from the same seeds and actions.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede the first mujoco import

import gymnasium as gym
import numpy as np
import pytest
from dnc_envs import TASKS, make_any_vec_env, make_batched_vec_env
from dnc_envs.batched import BatchedVecEnv, batched_vec_env_cls, usable_cores
from sb3_contrib.common.wrappers import TimeFeatureWrapper
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from sb3_dnc import DnC
from sb3_dnc.dnc.contexts import build_partition, restrict_to_contexts, unrestricted

# episode limits short enough that a few hundred random steps reach them
LIMITS = {"Picking-v0": 25, "Lobbing-v0": 25, "Catching-v0": 30, "AntPosition-v0": 60, "Stairs-v0": 15}
IDS = list(TASKS)
# observation sizes of the tasks (the paper's, Stairs' 42 as docs/environments_locomotion.rst gives it)
TASK_OBS = {"Picking-v0": 34, "Lobbing-v0": 40, "Catching-v0": 31, "AntPosition-v0": 148, "Stairs-v0": 42}
# random arms never grasp, so these tasks get boxes put into their hands (Catching never ends early)
HOLDING = ("Picking-v0", "Lobbing-v0")


def pair(env_id: str, n: int = 6, seed: int = 3, **kwargs):
    """(DummyVecEnv of the Gymnasium env, batched VecEnv) of one task with the same seeds."""
    env_kwargs = {"max_episode_steps": LIMITS[env_id], **kwargs}
    dummy = make_vec_env(env_id, n_envs=n, seed=seed, env_kwargs=env_kwargs)
    batched = make_batched_vec_env(env_id, n, seed=seed, n_threads=2, env_kwargs=env_kwargs)
    return dummy, batched


def random_actions(venv, steps: int, seed: int = 0) -> np.ndarray:
    """Actions beyond the bounds too (both envs clip them)."""
    shape = (steps, venv.num_envs, *venv.action_space.shape)
    return np.random.default_rng(seed).uniform(-1.5, 1.5, shape)


def assert_same_info(expected: dict, got: dict, where) -> None:
    """Every info entry equal; the episode return within float32 summation error (Monitor sums float64)."""
    assert set(expected) == set(got), (where, set(expected) ^ set(got))
    for key, value in expected.items():
        if key == "episode":
            assert got[key]["l"] == value["l"], where
            assert got[key]["r"] == pytest.approx(value["r"], abs=1e-4), where
        else:
            np.testing.assert_allclose(got[key], value, rtol=1e-12, atol=1e-12, err_msg=f"{where} {key}")


def step_both(dummy, batched, actions) -> tuple[dict, list[dict]]:
    """Step both envs through the actions, asserting equal results; count how episodes ended.

    :return: the counts, and the batched env's infos of the last step
    """
    ends = {"terminated": 0, "truncated": 0}
    for t, action in enumerate(actions):
        obs_d, rew_d, done_d, infos_d = dummy.step(action)
        obs_b, rew_b, done_b, infos_b = batched.step(action)
        np.testing.assert_allclose(obs_b, obs_d, rtol=1e-12, atol=1e-12, err_msg=f"step {t}")
        np.testing.assert_allclose(rew_b, rew_d, rtol=1e-6, err_msg=f"step {t}")
        assert rew_b.dtype == rew_d.dtype == np.float32
        np.testing.assert_array_equal(done_b, done_d, err_msg=f"step {t}")
        for slot, (info_d, info_b) in enumerate(zip(infos_d, infos_b)):
            assert_same_info(info_d, info_b, (t, slot))
            if done_d[slot]:
                ends["truncated" if info_d["TimeLimit.truncated"] else "terminated"] += 1
    return ends, infos_b


def put_boxes_into_hands(dummy, batched, actions) -> None:
    """Step both envs, each step first putting every slot's box 6 cm under its finger centre, at rest (as
    read from the DummyVecEnv, written into both): the boxes are held, then fall when this stops."""
    for action in actions:
        for slot, (data, fingers) in enumerate(zip(dummy.get_attr("data"), dummy.get_attr("finger_centre"))):
            qpos, qvel = data.qpos.copy(), data.qvel.copy()
            qpos[9:16] = [*(fingers - [0.0, 0.0, 0.06]), 1.0, 0.0, 0.0, 0.0]
            qvel[9:15] = 0.0
            for venv in (dummy, batched):
                venv.env_method("set_state", qpos, qvel, indices=[slot])
        step_both(dummy, batched, action[None])


@pytest.mark.parametrize("env_id", IDS)
def test_same_episodes_as_the_gymnasium_env(env_id):
    assert set(LIMITS) == set(TASKS)
    dummy, batched = pair(env_id)
    np.testing.assert_array_equal(batched.reset(), dummy.reset())
    for info_d, info_b in zip(dummy.reset_infos, batched.unwrapped.reset_infos):
        assert_same_info(info_d, info_b, "reset")
    actions = random_actions(dummy, 150)
    ends = {"terminated": 0, "truncated": 0}
    for start in (0, 80):
        if env_id in HOLDING:
            put_boxes_into_hands(dummy, batched, actions[start : start + 4])
        for kind, count in step_both(dummy, batched, actions[start + 4 : start + 80])[0].items():
            ends[kind] += count
    # whole episodes of both kinds, so that terminal observations, truncation flags and resets were compared
    assert ends["truncated"] >= 3, ends
    assert ends["terminated"] >= 3 if env_id != "Catching-v0" else ends["terminated"] == 0, ends


@pytest.mark.parametrize("env_id", IDS)
def test_context_restricted_slots_match(env_id):
    """DnC's rejection-sampled resets (env_method reset per slot, get_attr) give the same episodes."""
    # Stairs declares its grid only with a rise drawn per stair
    dummy, batched = pair(env_id, n=4, **({"stair_randomization": "stair"} if env_id == "Stairs-v0" else {}))
    partition = build_partition("grid", dummy, n_contexts=4, n_samples=200, seed=0)
    contexts = [0, 1, 2, 3]
    dummy = restrict_to_contexts(dummy, partition, contexts)
    batched = restrict_to_contexts(batched, partition, contexts)
    obs = batched.reset()
    np.testing.assert_array_equal(obs, dummy.reset())
    np.testing.assert_array_equal(partition(obs), contexts)  # every slot starts in its own context
    step_both(dummy, batched, random_actions(dummy, 60, seed=1))


@pytest.mark.parametrize("env_id", IDS)
def test_physics_blowup_in_one_slot(env_id):
    dummy, batched = pair(env_id)
    dummy.reset(), batched.reset()
    actions = random_actions(dummy, 12, seed=2)
    step_both(dummy, batched, actions[:2])
    data = dummy.get_attr("data", indices=[2])[0]
    qpos, qvel = data.qpos.copy(), np.full(data.qvel.shape, 1e12)
    for venv in (dummy, batched):
        venv.env_method("set_state", qpos, qvel, indices=[2])  # MuJoCo resets such a state, with a warning
    # the blown-up slot ends its episode as the Gymnasium env does, the other slots go on untouched
    _, infos = step_both(dummy, batched, actions[2:3])
    assert infos[2]["physics_unstable"] and not infos[2]["is_success"]
    assert np.isfinite(infos[2]["terminal_observation"]).all()
    assert not any(info["physics_unstable"] for slot, info in enumerate(infos) if slot != 2)
    step_both(dummy, batched, actions[3:])


@pytest.mark.parametrize("env_id", IDS)
def test_bad_actions_raise_before_stepping(env_id):
    dummy, batched = pair(env_id, n=3)
    dummy.reset(), batched.reset()
    n_act = batched.action_space.shape[0]
    for bad in (np.zeros((3, n_act + 1)), np.zeros((2, n_act)), np.zeros(n_act)):
        with pytest.raises(ValueError, match="shape"):
            batched.step(bad)
    nan = np.zeros((3, n_act))
    nan[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"finite.*slot\(s\) \[1\]"):
        batched.step(nan)
    with pytest.raises(ValueError, match="numbers"):
        batched.step([["a"] * n_act] * 3)
    step_both(dummy, batched, random_actions(dummy, 5))  # nothing reached the simulation


@pytest.mark.parametrize("n_threads", [0, -1, 5, 1.5, True])
def test_thread_count_is_checked(n_threads):
    with pytest.raises(ValueError, match="n_threads"):
        make_batched_vec_env("AntPosition-v0", 4, n_threads=n_threads)


def test_constructor_arguments_are_checked():
    assert make_batched_vec_env("AntPosition-v0", 3).unwrapped.n_threads == min(3, usable_cores())
    with pytest.raises(ValueError, match="n_envs"):
        make_batched_vec_env("AntPosition-v0", 0)
    with pytest.raises(ValueError, match="Unknown task id"):
        make_batched_vec_env("Ant-v5", 2)
    import gymnasium as gym

    with pytest.raises(ValueError, match="no batched task definition"):
        BatchedVecEnv(gym.make("Ant-v5"), 2)
    with pytest.raises(ValueError, match="goal_radius"):  # the task's own argument checks
        make_batched_vec_env("AntPosition-v0", 2, env_kwargs={"goal_radius": -1.0})


def test_attributes_per_slot_and_shared():
    dummy, batched = pair("AntPosition-v0", n=3)
    obs = batched.reset()
    dummy.reset()
    goals = batched.get_attr("goal")
    np.testing.assert_array_equal(np.array(goals), obs[:, 141:143])  # the observed goal of each slot
    np.testing.assert_array_equal(np.array(goals), np.array(dummy.get_attr("goal")))
    assert len({tuple(g) for g in goals}) == 3
    assert batched.get_attr("goal", indices=[1])[0].tolist() == goals[1].tolist()
    assert batched.get_attr("spec")[0].id == "AntPosition-v0"
    assert batched.get_attr("context_features") == dummy.get_attr("context_features")
    assert batched.has_attr("context_grid") and batched.has_attr("goal") and not batched.has_attr("no_such_thing")
    with pytest.raises(ValueError, match="per episode"):
        batched.set_attr("goal", np.zeros(2))
    with pytest.raises(AttributeError, match="reset, set_state"):
        batched.env_method("render")
    with pytest.raises(ValueError, match="qpos of shape"):
        batched.env_method("set_state", np.zeros(3), np.zeros(3), indices=[0])
    observation, info = batched.env_method("reset", seed=11, indices=[1])[0]
    expected, expected_info = dummy.env_method("reset", seed=11, indices=[1])[0]
    np.testing.assert_array_equal(observation, expected)
    assert_same_info(expected_info, info, "env_method reset")


def test_seeds_and_options_apply_at_the_next_reset():
    dummy, batched = pair("Catching-v0", n=3)
    for venv in (dummy, batched):
        venv.seed(21)
        venv.set_options({"unused": 1})  # the tasks take no reset options, as their Gymnasium envs
    np.testing.assert_array_equal(batched.reset(), dummy.reset())
    np.testing.assert_array_equal(batched.reset(), dummy.reset())  # unseeded: each slot's generator goes on
    first = batched.reset()
    batched.seed(21)
    assert not np.array_equal(first, batched.reset())  # the seeds start the generators anew
    dummy.seed(21)
    np.testing.assert_array_equal(batched.reset(), (dummy.reset(), dummy.reset())[1])


def test_stairs_slots_have_their_own_staircases():
    dummy, batched = pair("Stairs-v0", n=3)
    batched.reset(), dummy.reset()
    heights = np.array(batched.get_attr("stair_heights"))
    np.testing.assert_array_equal(heights, np.array(dummy.get_attr("stair_heights")))
    assert len({tuple(h) for h in heights}) == 3


@pytest.mark.parametrize("randomization", ["trajectory", "stair"])
def test_stairs_randomization_reaches_the_slots(randomization):
    dummy, batched = pair("Stairs-v0", n=3, stair_randomization=randomization)
    batched.reset(), dummy.reset()
    heights, lengths = np.array(batched.get_attr("stair_heights")), np.array(batched.get_attr("stair_lengths"))
    np.testing.assert_array_equal(heights, np.array(dummy.get_attr("stair_heights")))
    np.testing.assert_array_equal(lengths, np.array(dummy.get_attr("stair_lengths")))
    # one rise and one tread per slot's episode, or 20 of each
    assert [len(set(h)) for h in heights.tolist()] == [1 if randomization == "trajectory" else 20] * 3
    assert [len(set(lg)) for lg in lengths.tolist()] == [1 if randomization == "trajectory" else 20] * 3
    assert len(set(heights[:, 0].tolist())) == 3  # the slots' staircases differ
    step_both(dummy, batched, random_actions(dummy, 20))


def test_stairs_grid_partition_needs_per_stair_randomization():
    batched = make_batched_vec_env("Stairs-v0", 2, seed=0, n_threads=1)
    assert batched.get_attr("context_grid") == [None, None]
    with pytest.raises(ValueError, match="context_grid"):
        build_partition("grid", batched, n_contexts=4, n_samples=20, seed=0)
    batched = make_batched_vec_env("Stairs-v0", 2, seed=0, n_threads=1, env_kwargs={"stair_randomization": "stair"})
    assert build_partition("grid", batched, n_contexts=4, n_samples=20, seed=0).n_contexts == 4


@pytest.mark.parametrize("env_id", IDS)
def test_render_draws_slot_zero(env_id):
    dummy, batched = pair(env_id, n=2, width=64, height=48)
    dummy.reset(), batched.reset()
    step_both(dummy, batched, random_actions(dummy, 3))
    frame = batched.render()
    assert frame.shape == (48, 64, 3) and frame.std() > 1.0
    np.testing.assert_array_equal(frame, dummy.env_method("render", indices=[0])[0])
    with pytest.raises(ValueError, match="render"):
        batched.render(mode="human")


def test_sb3_training_and_evaluation_are_the_same():
    """PPO under VecNormalize with an EvalCallback learns exactly as on the DummyVecEnv of the same task."""
    results = []
    for make in (make_vec_env, make_batched_vec_env):
        train = VecNormalize(make("AntPosition-v0", 4, seed=0, env_kwargs={"max_episode_steps": 40}))
        evaluation = VecNormalize(make("AntPosition-v0", 2, seed=9, env_kwargs={"max_episode_steps": 40}), training=False)
        callback = EvalCallback(evaluation, n_eval_episodes=2, eval_freq=64, verbose=0)
        model = PPO("MlpPolicy", train, n_steps=64, batch_size=128, n_epochs=1, seed=0, device="cpu")
        model.learn(512, callback=callback)
        episodes = [(info["r"], info["l"]) for info in model.ep_info_buffer]
        results.append((episodes, callback.evaluations_results, model.policy.parameters_to_vector()))
    (episodes_d, evals_d, params_d), (episodes_b, evals_b, params_b) = results
    assert len(episodes_d) >= 10 and [n for _, n in episodes_b] == [n for _, n in episodes_d]
    np.testing.assert_allclose([r for r, _ in episodes_b], [r for r, _ in episodes_d], atol=1e-4)
    np.testing.assert_allclose(evals_b, evals_d, rtol=1e-5)
    np.testing.assert_allclose(params_b, params_d, rtol=1e-5, atol=1e-6)


def test_dnc_and_the_grid_make_the_batched_env_for_the_tasks():
    model = DnC("Stairs-v0", n_steps=16, n_partition_samples=40, local_kwargs=dict(n_critic_updates=1),
                distillation_kwargs=dict(n_epochs=1), seed=0)
    assert isinstance(unrestricted(model.env), BatchedVecEnv) and model.env.num_envs == 4
    model.learn(64 * 4)
    assert len(model.ep_info_buffer) > 0  # VecMonitor's episode statistics reach SB3
    assert isinstance(make_any_vec_env("Pendulum-v1", 2, seed=0), DummyVecEnv)


class Doubled(gym.ObservationWrapper):
    """Twice the observation: a wrapper whose presence the values show."""

    def observation(self, observation):
        return 2 * observation


def test_wrapper_class_wraps_other_ids_under_the_time_feature():
    plain = make_any_vec_env("Pendulum-v1", 1, seed=0).reset()[0]
    wrapped = make_any_vec_env("Pendulum-v1", 1, seed=0, wrapper_class=Doubled, time_feature=True)
    observation = wrapped.reset()[0]
    # the wrapper inside, the remaining-time feature outside it: the doubled state, then 1 at the start
    np.testing.assert_allclose(observation[:3], 2 * plain, rtol=1e-6)
    assert observation[3] == pytest.approx(1.0)
    assert isinstance(wrapped.envs[0], TimeFeatureWrapper) and isinstance(wrapped.envs[0].env, Doubled)
    with pytest.raises(ValueError, match="Stairs-v0 steps in the batched env.*wrapper_class is for other ids"):
        make_any_vec_env("Stairs-v0", 2, seed=0, wrapper_class=Doubled)


def test_zoo_training_steps_the_tasks_batched(tmp_path):
    """The shipped files say batched_env: true; the project's train.py then makes one batched VecEnv of the 8
    slots, whose VecMonitor writes one monitor file (a DummyVecEnv of monitored envs would write 8)."""
    from sb3_dnc.train import train

    train(["--algo", "trpo", "--env", "Stairs-v0", "-n", "512", "--log-folder", str(tmp_path), "--seed", "0",
           "--eval-freq", "-1", "-params", "n_steps:64", "batch_size:64"])
    files = list(tmp_path.rglob("*.monitor.csv"))
    assert [file.name for file in files] == ["0.monitor.csv"]
    lines = files[0].read_text().splitlines()
    assert '"env_id": "Stairs-v0"' in lines[0] and lines[1] == "r,l,t" and len(lines) > 10  # episodes of all slots


# ------------------------------------------------------------------------------------- horizon, time feature
@pytest.mark.parametrize("env_id", IDS)
def test_horizon_terminates_as_in_the_gymnasium_env(env_id):
    """horizon=5 ends every episode at its 5th step as a termination, on both front doors alike; without it a
    time limit of 5 truncates. Zero actions end no episode of these tasks earlier."""
    for kwargs, ended in (({"horizon": 5}, "terminated"), ({"max_episode_steps": 5}, "truncated")):
        dummy, batched = pair(env_id, n=2, **kwargs)
        dummy.reset(), batched.reset()
        zeros = np.zeros((10, 2, *dummy.action_space.shape))
        ends, _ = step_both(dummy, batched, zeros[:4])
        assert ends == {"terminated": 0, "truncated": 0}
        ends, infos = step_both(dummy, batched, zeros[4:5])
        assert ends == {"terminated": 0, "truncated": 0, ended: 2}
        assert [info["TimeLimit.truncated"] for info in infos] == [ended == "truncated"] * 2
        ends, _ = step_both(dummy, batched, zeros[5:])  # the next episodes count from their resets
        assert ends == {"terminated": 0, "truncated": 0, ended: 2}


def test_horizon_beyond_the_time_limit_raises():
    with pytest.raises(ValueError, match="horizon=60 exceeds the time limit max_episode_steps=50"):
        make_batched_vec_env("Lobbing-v0", 2, env_kwargs={"horizon": 60})
    assert make_batched_vec_env("Lobbing-v0", 1, env_kwargs={"horizon": 60, "max_episode_steps": -1}).reset().shape


@pytest.mark.parametrize("env_id", IDS)
def test_time_feature_is_the_remaining_time_as_time_feature_wrapper_gives_it(env_id):
    limit = LIMITS[env_id]
    env_kwargs = {"max_episode_steps": limit}
    dummy = make_vec_env(env_id, 3, seed=3, env_kwargs=env_kwargs, wrapper_class=TimeFeatureWrapper)
    batched = make_batched_vec_env(env_id, 3, seed=3, n_threads=2, env_kwargs=env_kwargs, time_feature=True)
    size = TASK_OBS[env_id] + 1
    assert batched.observation_space.shape == dummy.observation_space.shape == (size,)
    assert batched.observation_space.low[-1] == 0.0 and batched.observation_space.high[-1] == 1.0
    obs = batched.reset()
    np.testing.assert_array_equal(obs, dummy.reset())
    assert (obs[:, -1] == 1.0).all()
    steps = np.zeros(3, dtype=int)  # steps into each slot's episode, counted here from the dones
    ends = 0
    for t, action in enumerate(random_actions(dummy, 2 * limit + 5)):
        obs, _, dones, infos = batched.step(action)
        np.testing.assert_array_equal(obs, dummy.step(action)[0], err_msg=f"step {t}")
        steps += 1
        for slot in np.flatnonzero(dones):
            assert infos[slot]["terminal_observation"][-1] == pytest.approx(1.0 - steps[slot] / limit, abs=1e-15)
            ends += 1
        steps[dones] = 0
        np.testing.assert_allclose(obs[:, -1], 1.0 - steps / limit, atol=1e-15)
    assert ends >= 6
    # DnC's rejection-sampled resets see the feature too, at its start value
    ((obs, _),) = batched.env_method("reset", seed=0, indices=[1])
    assert obs.shape == (size,) and obs[-1] == 1.0
    assert batched.env_is_wrapped(TimeFeatureWrapper) == [True] * 3


def test_time_feature_follows_the_wrapper_of_make_vec_env():
    """rl-zoo3's env_wrapper wraps the prototype in TimeFeatureWrapper: the batched slots then carry its feature."""
    env_kwargs = {"max_episode_steps": 25}
    batched = make_vec_env("Lobbing-v0", 2, seed=1, env_kwargs=env_kwargs, wrapper_class=TimeFeatureWrapper,
                           vec_env_cls=batched_vec_env_cls)
    dummy = make_vec_env("Lobbing-v0", 2, seed=1, env_kwargs=env_kwargs, wrapper_class=TimeFeatureWrapper)
    assert unrestricted(batched).time_feature and batched.observation_space.shape == (41,)
    np.testing.assert_array_equal(batched.reset(), dummy.reset())
    step_both(dummy, batched, random_actions(dummy, 30))
    plain = make_vec_env("Lobbing-v0", 2, seed=1, env_kwargs=env_kwargs, vec_env_cls=batched_vec_env_cls)
    assert not unrestricted(plain).time_feature and plain.observation_space.shape == (40,)


@pytest.mark.parametrize(
    ("kwargs", "wrapper_kwargs", "match"),
    [
        ({"time_feature": True, "env_kwargs": {"max_episode_steps": -1}}, None, "time_feature needs the env's time limit"),
        ({"time_feature": "yes"}, None, "time_feature must be True, False or None"),
        ({"time_feature": False}, {}, "wrapped in TimeFeatureWrapper but time_feature=False"),
        ({}, {"test_mode": True}, "test_mode"),
    ],
)
def test_time_feature_bad_settings_raise(kwargs, wrapper_kwargs, match):
    env_kwargs = kwargs.pop("env_kwargs", {})
    env = gym.make("Catching-v0", **env_kwargs)
    if wrapper_kwargs is not None:
        env = TimeFeatureWrapper(env, **wrapper_kwargs)
    with pytest.raises(ValueError, match=match):
        BatchedVecEnv(env, 2, **kwargs)
