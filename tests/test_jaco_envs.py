"""Tests of the Jaco tasks (Picking, Lobbing, Catching) as the authors ran them: model facts, rewards from
hand-built states, randomization, episode ends, API, seeding and bad input."""

from __future__ import annotations

import os
import pickle
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from dnc_envs import TASKS
from dnc_envs.catching import CatchingEnv, catching_reward
from dnc_envs.jaco import JacoEnv, holding_reward
from dnc_envs.lobbing import LobbingEnv, landing_reward, lobbing_landed
from dnc_envs.picking import PickingEnv, picking_terminated
from gymnasium.utils.env_checker import check_env
from gymnasium.utils.passive_env_checker import env_render_passive_checker
from sb3_contrib.common.wrappers import TimeFeatureWrapper

ENV_CLASSES = {"Picking-v0": PickingEnv, "Lobbing-v0": LobbingEnv, "Catching-v0": CatchingEnv}
OBS_DIMS = {"Picking-v0": 34, "Lobbing-v0": 40, "Catching-v0": 31}
ZERO = np.zeros(7)
# An arm pose inside every joint range with the hand in free space, 34 cm above the ground.
FREE_POSE = (0.0, -0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
# A spot beside the finger centre, 9 cm away, where the box touches nothing.
BESIDE_HAND = np.array([0.0, 0.09, 0.0])


def _arm_slice(env: JacoEnv) -> slice:
    """qpos indices of the arm and fingers (Catching's ball joint comes first)."""
    return slice(7, 16) if isinstance(env, CatchingEnv) else slice(0, 9)


def _object_slice(env: JacoEnv) -> slice:
    return slice(0, 3) if isinstance(env, CatchingEnv) else slice(9, 12)


def _still_object_beside_hand(env: JacoEnv, offset: np.ndarray = BESIDE_HAND) -> np.ndarray:
    """Switch gravity off and put the arm at rest in ``FREE_POSE`` with the object at rest ``offset`` from the
    finger centre, touching nothing: the state then stays as it is. Returns the object position."""
    env.model.opt.gravity[:] = 0.0
    qpos, qvel = env.data.qpos.copy(), np.zeros(env.model.nv)
    qpos[_arm_slice(env)] = FREE_POSE
    env.set_state(qpos, qvel)
    qpos[_object_slice(env)] = env.finger_centre + offset
    env.set_state(qpos, qvel)
    assert env.data.ncon == 0  # the set-up itself: nothing touches, so nothing moves
    return env.object_position


# --- the authors' model ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("cls", "gears"),
    [(PickingEnv, [5, 10, 10, 10, 10, 10, 10]), (LobbingEnv, [10, 20, 20, 20, 20, 20, 20]),
     (CatchingEnv, [5, 10, 10, 10, 10, 10, 20])],
)
def test_motors_per_task_file(cls, gears: list[float]) -> None:
    m = cls().model
    np.testing.assert_array_equal(m.actuator_gear[:, 0], gears)
    np.testing.assert_array_equal(m.actuator_ctrlrange, np.tile([-1.0, 1.0], (7, 1)))
    assert m.actuator_trntype[6] == mujoco.mjtTrn.mjTRN_TENDON and m.ntendon == 1
    np.testing.assert_array_equal(m.wrap_prm[:3], [0.1, 0.1, 0.1])  # each finger hinge enters with 0.1
    assert m.opt.timestep == 0.01 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_EULER
    np.testing.assert_array_equal(m.opt.gravity, [0.0, 0.0, -9.8])


def test_arm_tree_and_joints() -> None:
    env = PickingEnv()
    m, d = env.model, env.data
    arm = [m.joint(f"jaco_joint_{i}").id for i in range(1, 7)]
    np.testing.assert_allclose(m.jnt_range[arm[0]], [-0.5, 0.5])
    np.testing.assert_allclose(m.jnt_range[arm[1]], [-1.5, 0.7])
    np.testing.assert_allclose(m.jnt_range[arm[2:]], np.tile([-0.698132, 0.698132], (4, 1)))
    assert np.all(m.jnt_limited[:9]) and not m.jnt_limited[9]  # the box's free joint is unlimited
    np.testing.assert_array_equal(m.dof_damping[:9], 0.5)
    np.testing.assert_array_equal(m.dof_armature[:9], 0.01)
    np.testing.assert_array_equal(m.dof_damping[9:], 0.0)
    # joint 5's reference angle is its initial angle and lies outside its range (the authors' model)
    assert m.qpos0[4] == -2.8 and m.qpos0[4] < m.jnt_range[arm[4], 0]
    # link lengths: base on its pedestal at 0.25 m, shoulder 0.1535 m above it, upper arm 0.41 m
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.xpos[m.body("jaco_link_base").id], [0.0, 0.0, 0.25])
    np.testing.assert_allclose(d.xpos[m.body("jaco_link_1").id], [0.0, 0.0, 0.4035])
    upper = d.xpos[m.body("jaco_link_3").id] - d.xpos[m.body("jaco_link_2").id]
    assert np.linalg.norm(upper) == pytest.approx(0.41)
    np.testing.assert_allclose(m.body_mass[m.body("object").id], 0.2)
    np.testing.assert_allclose(m.geom_size[m.geom("geom_object").id], [0.04, 0.04, 0.04])
    assert np.all(m.geom_margin == 0.001)


def test_arm_geoms_hit_ground_and_objects_but_not_each_other() -> None:
    m = PickingEnv().model
    arm = [g for g in range(m.ngeom) if m.body(m.geom_bodyid[g]).name.startswith("jaco") and m.geom_contype[g]]
    for g in arm:
        assert m.geom_contype[g] == 1 and m.geom_conaffinity[g] == 0  # never collides with another arm geom
    assert m.geom_conaffinity[m.geom("ground").id] == 1 and m.geom_conaffinity[m.geom("geom_object").id] == 1
    lob = LobbingEnv().model  # the authors' lob.xml lets objects pass through the base and pedestal
    base = lob.body("jaco_link_base").id
    assert np.all(lob.geom_contype[lob.geom_bodyid == base] == 0)


def test_ball_is_first_and_almost_massless() -> None:
    m = CatchingEnv().model
    assert m.jnt_qposadr[m.joint("object_joint").id] == 0
    ball_mass = 1e-5 * 4.0 / 3.0 * np.pi * 0.04**3
    np.testing.assert_allclose(m.body_mass[m.body("object").id], ball_mass)


# --- rewards from hand-built states ---------------------------------------------------------------------------------
def test_holding_reward_thresholds() -> None:
    fingers = np.array([0.5, 0.2, 0.3])
    boxes = np.array([
        [0.5, 0.2, 0.25],  # held: 5 cm below the finger centre
        [0.5, 0.2, 0.079],  # too low (fingers moved down with it below)
        [0.5, 0.2 + 0.101, 0.3],  # 10.1 cm away
        [0.19, 0.2, 0.3],  # behind x = 0.2
    ])
    hand = np.array([fingers, [0.5, 0.2, 0.1], fingers, [0.19, 0.2, 0.35]])
    np.testing.assert_array_equal(holding_reward(boxes, hand), [0.25, 0.0, 0.0, 0.0])


def test_picking_box_held_at_height_h_scores_5h_per_step() -> None:
    env = PickingEnv()
    env.reset(seed=0)
    box = _still_object_beside_hand(env)
    h = box[2]
    assert h > 0.08 and box[0] > 0.2
    for _ in range(3):
        _, reward, terminated, _, info = env.step(ZERO)
        assert reward == pytest.approx(5 * h, rel=1e-9) and not terminated
    assert info["time_in_hand"] == pytest.approx(0.15)
    assert not info["is_success"]  # held 0.15 s; the authors' "picked" needs more than 0.3 s
    for _ in range(4):
        _, _, _, _, info = env.step(ZERO)
    assert info["is_success"]  # 0.35 s


def test_picking_box_on_the_ground_scores_zero_and_never_ends_the_episode() -> None:
    env = PickingEnv()
    env.reset(seed=0)
    for _ in range(10):
        _, reward, terminated, _, info = env.step(ZERO)
        assert reward == 0.0 and not terminated
    assert info["object_position"][2] < 0.05  # resting on the ground (centre 4 cm up)


def test_picking_episode_ends_when_the_held_box_is_dropped() -> None:
    env = PickingEnv()
    env.reset(seed=0)
    _still_object_beside_hand(env)
    _, reward, terminated, _, _ = env.step(ZERO)
    assert reward > 0 and not terminated
    qpos = env.data.qpos.copy()
    qpos[9:12] += [0.0, 0.3, 0.0]  # the box leaves the hand
    env.set_state(qpos, env.data.qvel.copy())
    _, reward, terminated, _, _ = env.step(ZERO)
    assert reward == 0.0 and terminated
    np.testing.assert_array_equal(picking_terminated(np.array([0.0, 0.0, 0.4]), np.array([0, 3, 3])), [False, True, False])


def test_landing_reward_formula() -> None:
    goal = np.array([1.5, -0.2, 0.044])
    d0 = 1.0
    boxes = np.array([[1.58, -0.2, 0.1], [1.5, 0.05, 0.04], [2.7, -0.2, 0.04], [1.5, -0.1 + 1e-9, 0.0]])
    # within 10 cm: 40; 25 cm: 40 (1 - 0.25); beyond d0: 0; just beyond 10 cm: 40 (1 - 0.1)
    np.testing.assert_allclose(landing_reward(boxes, goal, d0), [40.0, 30.0, 0.0, 40.0 * 0.9])
    np.testing.assert_array_equal(lobbing_landed(np.array([True, True, False]), np.array([11, 10, 50])), [True, False, False])


def test_lobbing_landing_on_target_after_a_hold_scores_40() -> None:
    env = LobbingEnv()
    env.reset(seed=3)
    box = _still_object_beside_hand(env)
    for _ in range(3):  # 15 held physics steps, more than the 10 a landing needs
        _, reward, terminated, _, _ = env.step(ZERO)
        assert reward == pytest.approx(5 * box[2]) and not terminated
    # drop the box onto the top of a goal wall, 7.5 cm from the goal's centre
    goal = env.goal_position
    wall = env.model.geom("goal_wall1").id
    qpos = env.data.qpos.copy()
    qpos[9:16] = [goal[0], goal[1] + 0.075, env.data.geom_xpos[wall, 2] + 0.05 + 0.04 + 0.005, 1.0, 0.0, 0.0, 0.0]
    env.model.opt.gravity[:] = [0.0, 0.0, -9.8]
    env.set_state(qpos, np.zeros(env.model.nv))
    for _ in range(10):
        _, reward, terminated, _, info = env.step(ZERO)
        if terminated:
            break
        assert reward == 0.0
    assert terminated and reward == 40.0 and info["reward_landing"] == 40.0
    assert info["distance_to_target"] == pytest.approx(0.075, abs=0.005) and info["is_success"]


def test_lobbing_box_starts_on_the_ground_out_of_the_hand() -> None:
    env = LobbingEnv()
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        np.testing.assert_array_equal(obs[9:12], [0.6, 0.2, 0.03])
        assert info["distance_to_hand"] > 0.3
    for _ in range(20):  # with no grasp a landing cannot count, however the box moves
        _, reward, terminated, _, info = env.step(ZERO)
        assert reward == 0.0 and not terminated
    assert info["object_position"][2] < 0.08  # the sagging arm may tip it, not lift it


def test_lobbing_landing_sensors_agree_with_the_contact_list() -> None:
    """The contact sensors that tell a landing count exactly the box's contacts with the ground and goal walls."""
    env = LobbingEnv()
    env.reset(seed=0)
    m, d = env.model, env.data
    box = m.geom("geom_object").id
    landing = {m.geom(name).id for name in ("ground", "goal_wall1", "goal_wall2", "goal_wall3", "goal_wall4")}
    rng = np.random.default_rng(0)
    seen = {True: 0, False: 0}
    for step in range(300):
        qpos = d.qpos.copy()
        if step % 3 == 0:  # throw the box around the goal box now and then, so that it hits walls and ground
            goal = env.goal_position
            qpos[9:12] = goal + rng.uniform([-0.12, -0.12, 0.0], [0.12, 0.12, 0.1])
            env.set_state(qpos, np.r_[d.qvel[:9], rng.uniform(-1, 1, 6), d.qvel[15:]])
        env.step(rng.uniform(-1, 1, 7))
        pairs = d.contact.geom[: d.ncon]
        listed = any((g1 == box and g2 in landing) or (g2 == box and g1 in landing) for g1, g2 in pairs)
        assert env.box_touches_landing() == listed, step
        seen[listed] += 1
    assert min(seen.values()) > 20, seen  # both cases were checked


def test_catching_ball_within_15_cm_scores_1() -> None:
    env = CatchingEnv()
    env.reset(seed=0)
    _still_object_beside_hand(env, np.array([0.0, 0.14, 0.0]))
    for steps in range(1, 8):
        _, reward, terminated, _, info = env.step(ZERO)
        assert reward == 1.0 and not terminated
        assert info["is_success"] == (steps > 5)  # the authors' "PercentOK": more than 5 steps in hand
    _still_object_beside_hand(env, np.array([0.0, 0.16, 0.0]))
    _, reward, _, _, _ = env.step(ZERO)
    assert reward == 0.0
    hand = np.array([0.5, 0.0, 0.1])
    np.testing.assert_array_equal(catching_reward(np.array([[0.5, 0.1, 0.1], [0.5, 0.0, 0.049]]), hand), [1.0, 0.0])


# --- reset: the authors' start states and randomization ------------------------------------------------------------
def _resets(env: JacoEnv, n: int = 200) -> tuple[np.ndarray, list[dict]]:
    env.reset(seed=0)
    pairs = [env.reset() for _ in range(n)]
    return np.array([obs for obs, _ in pairs]), [info for _, info in pairs]


def _assert_spread(values: np.ndarray, low: np.ndarray, high: np.ndarray) -> None:
    """All values inside [low, high], reaching within 10% of both ends."""
    assert np.all(values >= low) and np.all(values <= high)
    span = high - low
    assert np.all(values.min(axis=0) < low + 0.1 * span) and np.all(values.max(axis=0) > high - 0.1 * span)


def test_picking_reset() -> None:
    env = PickingEnv()
    obs, infos = _resets(env)
    _assert_spread(obs[:, [9, 10]], np.array([0.5, 0.1]), np.array([0.7, 0.3]))
    np.testing.assert_array_equal(obs[:, 11], 0.03)
    np.testing.assert_array_equal(obs[:, 1], -1.0)  # the shoulder
    np.testing.assert_array_equal(obs[:, 4], -2.8)  # joint 5 at its reference angle
    qvel = obs[:, 16:31]
    np.testing.assert_array_equal(qvel[:, 9:12], 0.0)  # the box's linear velocity is zeroed
    _assert_spread(np.delete(qvel, [9, 10, 11], axis=1), np.full(12, -0.005), np.full(12, 0.005))
    assert env.context_features == (9, 10) and env.context_grid == ((9, 0.6), (10, 0.2))
    np.testing.assert_array_equal(infos[0]["object_position"], obs[0, 9:12])


def test_lobbing_reset() -> None:
    env = LobbingEnv()
    obs, infos = _resets(env)
    offsets = obs[:, 38:40]
    _assert_spread(offsets, np.full(2, -0.4), np.full(2, 0.4))
    np.testing.assert_array_equal(obs[:, 16:18], offsets)  # the goal's slide joints carry the offset (y, x)
    goal = np.array([env.reset(seed=s)[0][38:40] for s in range(3)])
    for s in range(3):
        env.reset(seed=s)
        np.testing.assert_allclose(env.goal_position[:2], [1.5 + goal[s, 1], -0.2 + goal[s, 0]], atol=1e-3)
    normalized = np.array([info["normalized_distance"] for info in infos])
    np.testing.assert_allclose(normalized, 1.0, atol=0.01)  # d0 is 3-D; the reported distance horizontal
    assert env.context_features == (38, 39)


def test_catching_reset() -> None:
    env = CatchingEnv()
    obs, _ = _resets(env)
    _assert_spread(obs[:, 1:3], np.array([-0.1, 1.5]), np.array([0.3, 1.9]))
    np.testing.assert_array_equal(obs[:, 0], 3.0)
    np.testing.assert_array_equal(obs[:, 16:19], np.tile([-7.0, 0.0, 0.0], (len(obs), 1)))
    # the authors' increments: ball quaternion z + 1, joint 4 + 1.5 (to 3.0 rad)
    np.testing.assert_allclose(obs[0, 3:7], [0.707, 0.0, 0.0, 1.707])
    np.testing.assert_allclose(obs[:, 7:16], np.tile([0.0, -1.5, 0.0, 3.0, -2.8, 0.0, 0.0, 0.0, 0.0], (len(obs), 1)))
    np.testing.assert_array_equal(obs[:, 19:], 0.0)
    assert env.context_features == (1, 2) and env.context_grid == ((1, 0.1), (2, 1.7))


# --- API ----------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", list(ENV_CLASSES))
def test_check_env_passes(env_id: str) -> None:
    env = gym.make(env_id, render_mode="rgb_array", width=64, height=48)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env.unwrapped, skip_render_check=True)  # "human" would open a window
        env.reset(seed=0)
        env_render_passive_checker(env.unwrapped)
    # Gymnasium warns about unbounded Box observations for every MuJoCo env (its own included)
    assert [str(w.message) for w in caught if "infinity" not in str(w.message)] == []
    env.close()


@pytest.mark.parametrize("env_id", list(ENV_CLASSES))
def test_dimensions_info_and_episode_length(env_id: str) -> None:
    env = gym.make(env_id)
    assert env.observation_space.shape == (OBS_DIMS[env_id],) and env.action_space.shape == (7,)
    np.testing.assert_array_equal(env.action_space.low, -1.0)
    np.testing.assert_array_equal(env.action_space.high, 1.0)
    obs, info = env.reset(seed=0)
    assert obs.shape == (OBS_DIMS[env_id],) and obs.dtype == np.float64
    assert env.spec.max_episode_steps == TASKS[env_id][1] == {"Picking-v0": 50, "Lobbing-v0": 50, "Catching-v0": 100}[env_id]
    raw = env.unwrapped
    assert info["is_success"] is False and info["physics_unstable"] is False
    assert info["distance_to_hand"] == np.linalg.norm(info["object_position"] - raw.finger_centre)
    np.testing.assert_array_equal(info["object_position"], raw.data.subtree_com[raw.model.body("object").id])
    info = env.step(env.action_space.sample())[4]
    assert isinstance(info["is_success"], bool) and info["physics_unstable"] is False
    # Picking and Lobbing read the positions at the start of the last physics step (moved by < 1 cm since)
    assert info["distance_to_hand"] == pytest.approx(np.linalg.norm(info["object_position"] - raw.finger_centre), abs=0.01)


def test_observation_finger_centre_is_the_finger_links_mean_com() -> None:
    env = PickingEnv()
    obs, _ = env.reset(seed=0)
    m, d = env.model, env.data
    coms = [d.xipos[m.body(f"jaco_link_finger_{i}").id] for i in (1, 2, 3)]
    np.testing.assert_allclose(obs[31:34], np.mean(coms, axis=0))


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
    assert not np.array_equal(_rollout(env_a, 7), _rollout(env_a, 8))


# --- bad input ----------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", list(ENV_CLASSES))
def test_bad_actions_raise_and_leave_state_untouched(env_id: str) -> None:
    env = ENV_CLASSES[env_id]()
    env.reset(seed=0)
    env.step(np.full(7, 0.3))
    before = (env.data.qpos.copy(), env.data.qvel.copy(), env.data.ctrl.copy(), env.data.time)
    for action in [np.zeros(6), np.zeros((7, 1)), np.full(7, np.nan), np.r_[np.zeros(6), np.inf], "forward", None]:
        with pytest.raises(ValueError, match="(?i)action"):
            env.step(action)
    np.testing.assert_array_equal(env.data.qpos, before[0])
    np.testing.assert_array_equal(env.data.qvel, before[1])
    np.testing.assert_array_equal(env.data.ctrl, before[2])
    assert env.data.time == before[3]


@pytest.mark.parametrize("env_id", list(ENV_CLASSES))
def test_pickled_env_continues_the_same_task(env_id: str) -> None:
    env = ENV_CLASSES[env_id](render_mode="rgb_array", width=64, height=48)
    copy = pickle.loads(pickle.dumps(env))
    assert (copy.render_mode, copy.width, copy.height) == ("rgb_array", 64, 48)
    np.testing.assert_array_equal(_rollout(copy, 3), _rollout(env, 3))


def test_no_task_module_imports_another() -> None:
    """Picking and Lobbing share the box and the holding test through dnc_envs.jaco, not through each other."""
    import ast
    import importlib

    tasks = {"picking", "lobbing", "catching"}
    for name in tasks:
        module = importlib.import_module(f"dnc_envs.{name}")
        with open(module.__file__) as f:
            tree = ast.parse(f.read())
        imported = {node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.level == 1}
        assert not imported & (tasks - {name}), (name, imported)


def test_out_of_range_actions_are_clipped() -> None:
    env = PickingEnv()
    env.reset(seed=0)
    env.step(np.full(7, 5.0))
    np.testing.assert_array_equal(env.data.ctrl, np.ones(7))


@pytest.mark.parametrize(
    ("cls", "kwargs", "match"),
    [
        (PickingEnv, {"box_noise": -0.1}, "box_noise"),
        (PickingEnv, {"box_noise": float("nan")}, "box_noise"),
        (PickingEnv, {"box_centre": (0.5,)}, "box_centre"),
        (PickingEnv, {"render_mode": "video"}, "render_mode"),
        (PickingEnv, {"width": 0}, "width"),
        (LobbingEnv, {"goal_noise": "wide"}, "goal_noise"),
        (LobbingEnv, {"goal_offset_centre": (0.0, np.inf)}, "goal_offset_centre"),
        (CatchingEnv, {"start_yz": (0.1, 1.7, 0.0)}, "start_yz"),
        (CatchingEnv, {"start_noise": -1.0}, "start_noise"),
        (PickingEnv, {"horizon": 0}, "horizon must be None .* or an integer >= 1"),
        (LobbingEnv, {"horizon": 50.0}, "horizon"),
        (CatchingEnv, {"horizon": "50"}, "horizon"),
    ],
)
def test_bad_constructor_arguments(cls, kwargs: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        cls(**kwargs)


@pytest.mark.parametrize("env_id", list(ENV_CLASSES))
def test_physics_blow_up_ends_episode_with_finite_figures(env_id: str) -> None:
    env = ENV_CLASSES[env_id]()
    obs0, _ = env.reset(seed=0)
    env.data.qvel[8] = np.nan  # MuJoCo would silently reset the state; the env must report it instead
    obs, reward, terminated, _, info = env.step(ZERO)
    assert terminated and info["physics_unstable"] is True and info["is_success"] is False
    np.testing.assert_array_equal(obs, obs0)  # the last finite observation, repeated
    assert reward == 0.0 and np.isfinite(info["distance_to_hand"])
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(ZERO)
    assert not terminated and info["physics_unstable"] is False  # a reset clears the condition


@pytest.mark.parametrize("env_id", list(ENV_CLASSES))
def test_rgb_rendering(env_id: str) -> None:
    env = ENV_CLASSES[env_id](render_mode="rgb_array", width=80, height=60)
    env.reset(seed=0)
    image = env.render()
    assert image.shape == (60, 80, 3) and image.dtype == np.uint8 and image.std() > 5
    env.close()


# --- horizon and time feature -----------------------------------------------------------------------------------
def test_lobbing_horizon_ends_a_hold() -> None:
    """The case the option is for: at the horizon a box still held ends the episode, with its holding reward."""
    env = LobbingEnv(horizon=2)
    env.reset(seed=0)
    box = _still_object_beside_hand(env)  # 9 cm from the finger centre, high above the ground: held
    assert holding_reward(box, env.finger_centre) == box[2] > 0.08
    _, reward, terminated, truncated, _ = env.step(ZERO)
    assert reward == pytest.approx(5 * box[2]) and not terminated  # five held physics steps
    _, reward, terminated, truncated, info = env.step(ZERO)
    assert reward == pytest.approx(5 * box[2]) and terminated and not truncated
    assert info["reward_landing"] == 0.0


@pytest.mark.parametrize("env_id", list(ENV_CLASSES))
def test_time_feature_wrapper_appends_the_remaining_time(env_id: str) -> None:
    limit = {"Picking-v0": 50, "Lobbing-v0": 50, "Catching-v0": 100}[env_id]  # the registered episode lengths
    env = TimeFeatureWrapper(gym.make(env_id))
    obs, _ = env.reset(seed=0)
    plain, _ = gym.make(env_id).reset(seed=0)
    assert obs.shape == (OBS_DIMS[env_id] + 1,) and obs[-1] == 1.0
    np.testing.assert_array_equal(obs[:-1], plain)
    for t in (1, 2, 3):
        obs = env.step(ZERO)[0]
        assert obs[-1] == pytest.approx(1.0 - t / limit, abs=1e-15)  # 0.98, 0.96, 0.94 for 50 steps
