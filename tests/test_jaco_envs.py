"""Tests of the Jaco tasks (Picking, Lobbing, Catching): API, dimensions, randomization, rewards, bad input."""

from __future__ import annotations

import os
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import numpy as np
import pytest
from dnc_envs import TASKS
from dnc_envs.catching import CatchingEnv
from dnc_envs.jaco import TABLE_HEIGHT
from dnc_envs.lobbing import LobbingEnv
from dnc_envs.picking import PickingEnv
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import env_render_passive_checker

ENV_CLASSES = {"Picking-v0": PickingEnv, "Lobbing-v0": LobbingEnv, "Catching-v0": CatchingEnv}
OBS_DIMS = {"Picking-v0": 34, "Lobbing-v0": 40, "Catching-v0": 34}
ZERO = np.zeros(7)
SOME_TORQUES = np.array([0.3, -0.2, 0.25, 0.5, -0.5, 0.4, 0.8])


# --- API ----------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", list(ENV_CLASSES))
def test_check_env_passes(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array", width=64, height=48)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        # the "human" mode would open a window, so the render check runs below on the offscreen modes only
        check_env(env.unwrapped, skip_render_check=True)
        env.reset(seed=0)
        env_render_passive_checker(env.unwrapped)
    # Gymnasium warns about unbounded Box observations for every MuJoCo env (its own included): not substantive
    substantive = [str(w.message) for w in caught if "infinity" not in str(w.message)]
    assert substantive == []
    env.close()


@pytest.mark.parametrize("env_id", list(ENV_CLASSES))
def test_registered_dimensions_and_episode_length(env_id: str) -> None:
    env = gym.make(env_id)
    assert env.observation_space.shape == (OBS_DIMS[env_id],)
    assert env.action_space.shape == (7,)
    np.testing.assert_array_equal(env.action_space.low, -1.0)
    np.testing.assert_array_equal(env.action_space.high, 1.0)
    obs, info = env.reset(seed=0)
    assert obs.shape == (OBS_DIMS[env_id],) and obs.dtype == np.float64
    assert info["is_success"] is False
    assert env.spec.max_episode_steps == TASKS[env_id][1]
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert isinstance(info["is_success"], bool) and info["physics_unstable"] is False


def test_actuators_match_the_jaco_force_limits() -> None:
    model = PickingEnv().model
    np.testing.assert_allclose(model.actuator_gear[:6, 0], [30.5, 30.5, 30.5, 6.8, 6.8, 6.8])
    assert model.nu == 7 and model.ntendon == 1
    # the 7th motor drives the tendon that couples the three finger hinges
    assert model.actuator_trntype[6] == 3  # mjTRN_TENDON


def test_home_pose_inside_joint_limits() -> None:
    for cls in ENV_CLASSES.values():
        env = cls()
        env.reset(seed=1)
        low, high = env.model.jnt_range[1:3].T
        q = env.data.qpos[1:3]
        assert np.all(q > low) and np.all(q < high)


# --- seeding ------------------------------------------------------------------------------------------------------
def _rollout(env: gym.Env, seed: int, steps: int = 15) -> np.ndarray:
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(123)
    out = [obs]
    for _ in range(steps):
        obs, reward, terminated, _, _ = env.step(rng.uniform(-1, 1, 7))
        out.append(np.append(obs, reward))
        if terminated:
            break
    return np.concatenate(out)


@pytest.mark.parametrize("env_id", list(ENV_CLASSES))
def test_same_seed_same_trajectory(env_id: str) -> None:
    env_a, env_b = ENV_CLASSES[env_id](), ENV_CLASSES[env_id]()
    np.testing.assert_array_equal(_rollout(env_a, 7), _rollout(env_b, 7))
    np.testing.assert_array_equal(_rollout(env_a, 7), _rollout(env_a, 7))
    assert not np.array_equal(_rollout(env_a, 7)[:20], _rollout(env_a, 8)[:20])


# --- randomization ------------------------------------------------------------------------------------------------
def _reset_contexts(env: gym.Env, n: int = 200) -> np.ndarray:
    env.reset(seed=0)
    features = list(env.unwrapped.context_features)
    return np.array([env.reset()[0][features] for _ in range(n)])


def _assert_covers(values: np.ndarray, low: np.ndarray, high: np.ndarray) -> None:
    """All values inside [low, high] and spreading over most of it."""
    assert np.all(values >= low - 1e-9) and np.all(values <= high + 1e-9)
    span = high - low
    assert np.all(values.min(axis=0) < low + 0.1 * span) and np.all(values.max(axis=0) > high - 0.1 * span)


def test_picking_box_randomization() -> None:
    env = PickingEnv(box_centre=(0.45, 0.05), box_range=0.2)
    ctx = _reset_contexts(env)
    _assert_covers(ctx, np.array([0.35, -0.05]), np.array([0.55, 0.15]))
    assert env.context_grid == ((9, 0.45), (10, 0.05))
    default = PickingEnv()
    _assert_covers(_reset_contexts(default), np.array([0.35, -0.15]), np.array([0.65, 0.15]))
    # the box rests on the table at every reset
    np.testing.assert_allclose(default.reset()[0][11], 0.025)


def test_lobbing_target_randomization() -> None:
    env = LobbingEnv()
    ctx = _reset_contexts(env)
    _assert_covers(ctx, np.array([1.0, -0.5]), np.array([2.0, 0.5]))
    assert env.context_grid == ((16, 1.5), (17, 0.0))
    # the target lies out of the arm's reach (about 0.9 m from the base)
    assert np.all(np.hypot(ctx[:, 0], ctx[:, 1]) >= 1.0 - 1e-9)


def test_catching_ball_randomization() -> None:
    env = CatchingEnv()
    ctx = _reset_contexts(env)  # ball start y, z, velocity y, z
    _assert_covers(ctx, np.array([-0.075, 0.495, -0.15, 1.35]), np.array([0.075, 0.645, 0.15, 1.65]))
    (i_y, y_split), (i_z, z_split) = env.context_grid
    assert (i_y, i_z) == (10, 11) and y_split == pytest.approx(0.0) and z_split == pytest.approx(0.57)
    obs, _ = env.reset()
    assert obs[9] == 3.0 and obs[25] == -7.0  # fixed start x and x velocity


def test_catching_balls_pass_through_reach() -> None:
    """Every ball crosses x = 0.4 within 14 cm of the home hand position (the arm covers ~15 cm in 0.3 s)."""
    env = CatchingEnv()
    env.reset(seed=0)
    home = env.finger_centre[1:].copy()
    for _ in range(200):
        env.reset()
        assert np.all(np.abs(env.crossing_point() - home) < 0.14)


@pytest.mark.parametrize(
    ("env", "read"),
    [
        (PickingEnv(), lambda e: e.box_position[:2]),
        (LobbingEnv(), lambda e: e.target),
        (CatchingEnv(), lambda e: np.r_[e.ball_position[1:], e.data.qvel[e._ball_dof + 1:e._ball_dof + 3]]),
    ],
)
def test_context_features_point_at_randomized_values(env: gym.Env, read) -> None:
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        np.testing.assert_array_equal(obs[list(env.context_features)], read(env))
    # and they follow a state we set by hand
    if isinstance(env, PickingEnv):
        qpos = env.data.qpos.copy()
        qpos[9:11] = [0.61, -0.07]
        env._set_state(qpos, env.data.qvel.copy())
        np.testing.assert_array_equal(env._get_obs()[list(env.context_features)], [0.61, -0.07])


# --- rewards ------------------------------------------------------------------------------------------------------
def test_picking_reward() -> None:
    env = PickingEnv()
    env.reset(seed=0)
    _, reward, terminated, _, info = env.step(ZERO)
    assert reward == 0.0 and info["is_success"] is False and not terminated  # box on the table
    qpos = env.data.qpos.copy()
    qpos[9:12] = env.finger_centre  # box lifted into the open hand
    env._set_state(qpos, np.zeros(env.model.nv))
    _, reward, _, _, info = env.step(ZERO)
    assert reward == 1.0 and info["is_success"] is True and info["box_lifted"]
    # lifted but far from the hand does not score
    qpos[9:12] = [0.3, 0.3, 0.3]
    env._set_state(qpos, np.zeros(env.model.nv))
    _, reward, _, _, info = env.step(ZERO)
    assert reward == 0.0 and info["is_success"] is False


def _drop_box(env: LobbingEnv, xy: np.ndarray, height: float = 0.3) -> list:
    """Put the box ``height`` above the floor at ``xy`` and step until it lands."""
    qpos = env.data.qpos.copy()
    qpos[9:16] = [xy[0], xy[1], -TABLE_HEIGHT + 0.025 + height, 1.0, 0.0, 0.0, 0.0]
    env._set_state(qpos, np.zeros(env.model.nv))
    steps = []
    for _ in range(40):
        _, reward, terminated, _, info = env.step(ZERO)
        steps.append((reward, terminated, info))
        if terminated:
            break
    return steps


def test_lobbing_reward_on_target_landing() -> None:
    env = LobbingEnv()
    env.reset(seed=3)
    steps = _drop_box(env, env.target.copy())
    *flight, (reward, terminated, info) = steps
    assert terminated and info["landed"] and info["is_success"]
    assert all(r == 0.0 and not t for r, t, _ in flight)  # reward only on the landing step
    t_fall = np.sqrt(2 * 0.3 / 9.81)
    assert t_fall - 1e-9 <= info["t_air"] <= t_fall + 2 * env.dt
    assert info["distance_to_target"] < 1e-3
    assert reward == pytest.approx(40.0 + info["t_air"], abs=1e-3)


def test_lobbing_reward_far_landing_is_time_in_air_only() -> None:
    env = LobbingEnv()
    env.reset(seed=3)
    start = env.box_position[:2].copy()
    away = start + 1.1 * (start - env.target)  # more than the initial distance from the target: d' > 1
    reward, terminated, info = _drop_box(env, away)[-1]
    assert terminated and not info["is_success"] and info["normalized_distance"] > 1.0
    assert reward == pytest.approx(info["t_air"])


def test_lobbing_grasp_holds_and_box_in_hand_is_not_thrown() -> None:
    env = LobbingEnv()
    env.reset(seed=0)
    hold = np.zeros(7)
    hold[6] = 1.0
    for _ in range(20):
        _, reward, terminated, _, info = env.step(hold)
        assert reward == 0.0 and not terminated and not info["thrown"]
    assert env.box_position[2] > 0.15  # still held above the table


def test_catching_reward() -> None:
    env = CatchingEnv()
    env.reset(seed=0)
    qpos = env.data.qpos.copy()
    qpos[9:12] = env.finger_centre
    env._set_state(qpos, np.zeros(env.model.nv))
    _, reward, _, _, info = env.step(ZERO)
    assert reward == 1.0 and info["is_success"] is True
    qpos[9:12] = [1.5, 0.0, -TABLE_HEIGHT + env.ball_radius]  # ball on the floor
    env._set_state(qpos, np.zeros(env.model.nv))
    _, reward, _, _, info = env.step(ZERO)
    assert reward == 0.0 and info["is_success"] is False and not info["ball_in_air"]
    env.reset(seed=0)  # ball in flight, far from the hand
    _, reward, _, _, info = env.step(ZERO)
    assert reward == 0.0 and info["ball_in_air"]


# --- bad input ----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", list(ENV_CLASSES))
def test_bad_actions_raise_and_leave_state_untouched(env_id: str) -> None:
    env = ENV_CLASSES[env_id]()
    env.reset(seed=0)
    env.step(SOME_TORQUES)
    before = (env.data.qpos.copy(), env.data.qvel.copy(), env.data.ctrl.copy(), env.data.time)
    bad_actions = [np.zeros(6), np.zeros((7, 1)), np.full(7, np.nan), np.r_[np.zeros(6), np.inf], "forward", None]
    for action in bad_actions:
        with pytest.raises(ValueError, match="action"):
            env.step(action)
    np.testing.assert_array_equal(env.data.qpos, before[0])
    np.testing.assert_array_equal(env.data.qvel, before[1])
    np.testing.assert_array_equal(env.data.ctrl, before[2])
    assert env.data.time == before[3]


def test_out_of_range_actions_are_clipped() -> None:
    env = PickingEnv()
    env.reset(seed=0)
    env.step(np.full(7, 5.0))
    np.testing.assert_array_equal(env.data.ctrl, np.ones(7))


@pytest.mark.parametrize(
    ("cls", "kwargs", "match"),
    [
        (PickingEnv, {"box_size": 0.0}, "box_size"),
        (PickingEnv, {"box_size": -0.05}, "box_size"),
        (PickingEnv, {"box_range": 0.0}, "box_range"),
        (PickingEnv, {"reach_distance": -0.08}, "reach_distance"),
        (PickingEnv, {"box_centre": (0.5,)}, "box_centre"),
        (PickingEnv, {"arm_noise": -0.1}, "arm_noise"),
        (PickingEnv, {"arm_noise": 3.0}, "joint limits"),
        (PickingEnv, {"finger_torque": 0.0}, "finger_torque"),
        (PickingEnv, {"render_mode": "video"}, "render_mode"),
        (LobbingEnv, {"target_range": -1.0}, "target_range"),
        (LobbingEnv, {"box_mass": 0.0}, "box_mass"),
        (LobbingEnv, {"success_distance": float("nan")}, "success_distance"),
        (CatchingEnv, {"start_y_range": (0.1, -0.1)}, "start_y_range"),
        (CatchingEnv, {"vel_z_range": (1.0, 1.0)}, "vel_z_range"),
        (CatchingEnv, {"ball_radius": 0.0}, "ball_radius"),
        (CatchingEnv, {"speed_x": 7.0}, "speed_x"),
    ],
)
def test_bad_constructor_arguments(cls, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        cls(**kwargs)


@pytest.mark.parametrize("env_id", list(ENV_CLASSES))
def test_physics_blow_up_ends_episode_with_finite_observation(env_id: str) -> None:
    env = ENV_CLASSES[env_id]()
    env.reset(seed=0)
    env.data.qvel[2] = np.nan  # MuJoCo would silently reset the state; the env must report it instead
    obs, reward, terminated, truncated, info = env.step(ZERO)
    assert terminated and info["physics_unstable"] is True and info["is_success"] is False
    assert np.all(np.isfinite(obs)) and reward == 0.0
    env.reset(seed=0)
    env.data.qvel[:6] = 1e12  # an enormous but finite velocity
    obs, _, terminated, _, info = env.step(ZERO)
    assert np.all(np.isfinite(obs))
    if not terminated:  # if MuJoCo survived it the state must still be finite
        assert np.all(np.isfinite(env.data.qpos))
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(ZERO)
    assert not terminated and info["physics_unstable"] is False  # a reset clears the condition


# --- rendering ----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", list(ENV_CLASSES))
def test_rgb_rendering(env_id: str) -> None:
    env = ENV_CLASSES[env_id](render_mode="rgb_array", width=80, height=60)
    env.reset(seed=0)
    image = env.render()
    assert image.shape == (60, 80, 3) and image.dtype == np.uint8
    assert image.std() > 5  # not a blank frame
    env.close()
