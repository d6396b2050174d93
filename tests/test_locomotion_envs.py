"""Tests of the locomotion tasks AntPosition-v0 and Stairs-v0 (dnc_envs.ant_position, dnc_envs.stairs).

Expected values come from closed forms and hand-worked numbers: the authors' initial pose and cost
weights written out here, the ant's centre of mass summed from body masses, free fall (the centre of mass
keeps its horizontal position without contacts; a rigid walker in the air keeps its velocity), and
E[min(z^2, 1)] = 1 - 2 phi(1) for the clipped unit-Gaussian control cost.
"""

import math
import os
import pickle

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede the first mujoco import

import dnc_envs  # noqa: F401  (registers the task ids)
import gymnasium as gym
import mujoco
import numpy as np
import pytest
from dnc_envs import TASKS
from dnc_envs.ant_position import AntPositionEnv, ant_terminated
from dnc_envs.stairs import FIRST_STAIR_X, LANDING_LENGTH, TERRAIN_OFFSETS, StairsEnv, stairs_healthy
from gymnasium.utils.env_checker import check_env
from sb3_contrib.common.wrappers import TimeFeatureWrapper

IDS = ["AntPosition-v0", "Stairs-v0"]

# The authors' ant.xml, written out by hand: initial pose of the ant (15) and of the goal body (7)
AUTHORS_ANT_QPOS = [0.0, 0.0, 0.55, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0, 0.0, -1.0, 0.0, 1.0]
AUTHORS_GOAL_QPOS_TAIL = [0.15, 1.0, 1.0, 0.0, 0.0]  # z, quaternion after the goal's x, y
ANT_CTRL_W, ANT_CONTACT_W, STAIRS_CTRL_W = 0.5e-2, 0.5e-3, 0.5e-2
GRAVITY = 9.81
# E[min(z^2, 1)] for z ~ N(0, 1): E[z^2; |z| < 1] + P(|z| > 1) = (erf(1/sqrt2) - 2 phi(1)) + (1 - erf(1/sqrt2))
CLIPPED_SQUARE_MEAN = 1.0 - 2.0 * math.exp(-0.5) / math.sqrt(2.0 * math.pi)


def make(env_id: str, **kwargs):
    return gym.make(env_id, **kwargs).unwrapped


def stair_tops_from_lists(env: StairsEnv) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(start, end, top) of each stair and the landing, rebuilt from the episode's stair lists."""
    starts, ends, tops = [], [], []
    x, z = FIRST_STAIR_X, 0.0
    for height, length in zip(env.stair_heights, env.stair_lengths):
        z += height
        starts.append(x)
        ends.append(x + length)
        tops.append(z)
        x += length
    starts.append(x)
    ends.append(x + LANDING_LENGTH)
    tops.append(z)
    return np.array(starts), np.array(ends), np.array(tops)


def height_by_loop(starts, ends, tops, x: float) -> float:
    for s, e, t in zip(starts, ends, tops):
        if s <= x < e:
            return float(t)
    return 0.0


def stair_boxes_from_model(env: StairsEnv) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(start, end, top) of every stair box, read from the simulated model (not from the layout)."""
    m = env.unwrapped.model
    body = m.body("stairs").id
    geoms = np.flatnonzero(m.geom_bodyid == body)
    pos, size = m.geom_pos[geoms], m.geom_size[geoms]
    return pos[:, 0] - size[:, 0], pos[:, 0] + size[:, 0], pos[:, 2] + size[:, 2]


# ----------------------------------------------------------------------------------------- interface
@pytest.mark.parametrize("env_id", IDS)
def test_check_env(env_id):
    env = make(env_id)
    # render modes are tested below; check_env would also try "human", which needs a display
    check_env(env, skip_render_check=True)


@pytest.mark.parametrize(
    ("env_id", "obs_dim", "act_dim", "dt"), [("AntPosition-v0", 148, 8, 0.04), ("Stairs-v0", 42, 6, 0.008)]
)
def test_dimensions_and_control_step(env_id, obs_dim, act_dim, dt):
    env = gym.make(env_id)
    assert env.observation_space.shape == (obs_dim,)
    assert env.action_space.shape == (act_dim,)
    np.testing.assert_array_equal(env.action_space.low, -1.0)
    np.testing.assert_array_equal(env.action_space.high, 1.0)
    assert env.unwrapped.dt == pytest.approx(dt)
    assert env.spec.max_episode_steps == TASKS[env_id][1]
    obs, _ = env.reset(seed=0)
    assert obs.shape == (obs_dim,) and obs.dtype == np.float64
    obs, *_ = env.step(env.action_space.sample())
    assert obs.shape == (obs_dim,)


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_trajectory(env_id):
    def rollout(seed):
        env = make(env_id)
        obs, _ = env.reset(seed=seed)
        rng = np.random.default_rng(123)
        out, rewards = [obs], []
        for _ in range(60):
            obs, reward, terminated, _, _ = env.step(rng.uniform(-1, 1, env.action_space.shape))
            out.append(obs)
            rewards.append(reward)
            if terminated:
                obs, _ = env.reset()
                out.append(obs)
        return np.array(out), np.array(rewards)

    obs_a, rew_a = rollout(5)
    obs_b, rew_b = rollout(5)
    np.testing.assert_array_equal(obs_a, obs_b)
    np.testing.assert_array_equal(rew_a, rew_b)
    obs_c, _ = rollout(6)
    assert not np.array_equal(obs_a[0], obs_c[0])


@pytest.mark.parametrize("env_id", IDS)
def test_rgb_render(env_id):
    env = gym.make(env_id, render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert frame.std() > 1.0  # not a blank image
    env.close()


# -------------------------------------------------------------------------------------- AntPosition
def ant_com(env: AntPositionEnv) -> np.ndarray:
    """Centre of mass of the 13 ant bodies, summed from the model's masses (not MuJoCo's subtree_com)."""
    m, d = env.model, env.data
    ant = [i for i in range(1, m.nbody) if m.body(i).name != "goal"]
    assert len(ant) == 13
    mass = m.body_mass[ant]
    return (mass[:, None] * d.xipos[ant]).sum(axis=0) / mass.sum()


def test_ant_reset_follows_the_authors():
    env = make("AntPosition-v0")
    goals, qvels = [], []
    for i in range(300):
        obs, info = env.reset(seed=i)
        goal = env.goal
        np.testing.assert_allclose(np.linalg.norm(goal), 5.0, atol=1e-12)
        # qpos: the authors' pose, the goal written into the goal body's x, y; no position noise
        np.testing.assert_array_equal(obs[:22], AUTHORS_ANT_QPOS + list(goal) + AUTHORS_GOAL_QPOS_TAIL)
        qvel = obs[22:42]
        assert (np.abs(qvel) <= 0.005).all()
        np.testing.assert_array_equal(qvel[9:12], 0.0)  # the authors' quirk
        np.testing.assert_array_equal(obs[141:143], goal)
        np.testing.assert_array_equal(obs[list(env.context_features)], goal)
        com = ant_com(env)
        np.testing.assert_allclose(obs[143:146], com, atol=1e-12)
        np.testing.assert_allclose(obs[146:148], com[:2] - goal, atol=1e-12)
        assert info["distance_to_goal"] == pytest.approx(np.linalg.norm(com[:2] - goal))
        goals.append(goal)
        qvels.append(qvel)
    spread = np.abs(np.array(qvels)).max(axis=0)
    assert (np.delete(spread, [9, 10, 11]) > 0.0045).all()  # the noise really spans +-0.005
    angles = np.arctan2(*np.array(goals).T[::-1])
    # uniform on the circle: every 45-degree sector is hit (p of a miss ~ 300 * (7/8)^300)
    counts = np.histogram(angles, bins=8, range=(-np.pi, np.pi))[0]
    assert (counts > 15).all(), counts
    # the quadrant grid of context_grid splits them into four non-empty cells
    (ix, sx), (iy, sy) = env.context_grid
    assert (ix, iy) == env.context_features
    g = np.array(goals)
    cells = np.bincount(2 * (g[:, 0] > sx) + (g[:, 1] > sy), minlength=4)
    assert (cells > 40).all(), cells


def test_ant_observation_layout_after_a_step():
    env = make("AntPosition-v0")
    env.reset(seed=7)
    obs, *_ = env.step(np.full(8, 0.3))
    d = env.data
    np.testing.assert_array_equal(obs[:22], d.qpos)
    np.testing.assert_array_equal(obs[22:42], d.qvel)
    np.testing.assert_array_equal(obs[42:132], np.clip(d.cfrc_ext, -1, 1).ravel())
    assert np.abs(obs[42:132]).max() <= 1.0 and np.abs(obs[42:132]).max() > 0  # the feet touch the floor
    np.testing.assert_array_equal(obs[132:141], d.body("torso").xmat)
    np.testing.assert_allclose(obs[143:146], ant_com(env), atol=1e-12)
    # everything describes the state after the step (rllab ends a step with a forward pass): recompute it
    # from the observed qpos, qvel and the applied ctrl in fresh data
    fresh = mujoco.MjData(env.model)
    fresh.qpos[:], fresh.qvel[:], fresh.ctrl[:] = obs[:22], obs[22:42], 0.3
    mujoco.mj_forward(env.model, fresh)
    mujoco.mj_rnePostConstraint(env.model, fresh)
    np.testing.assert_allclose(obs[132:141], fresh.body("torso").xmat, atol=1e-12)
    np.testing.assert_allclose(obs[143:146], fresh.subtree_com[1], atol=1e-12)
    np.testing.assert_allclose(obs[42:132], np.clip(fresh.cfrc_ext, -1, 1).ravel(), atol=1e-6)


def test_ant_model_is_the_authors():
    env = make("AntPosition-v0")
    m = env.model
    assert m.opt.timestep == 0.02 and m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4 and env.frame_skip == 2
    np.testing.assert_array_equal(m.actuator_gear[:, 0], 150.0)
    np.testing.assert_array_equal(m.actuator_ctrlrange, [[-1.0, 1.0]] * 8)
    np.testing.assert_array_equal(m.geom_solimp[:, :3], [[0.8, 0.8, 0.01]] * m.ngeom)
    np.testing.assert_array_equal(m.geom_solref, [[0.02, 1.0]] * m.ngeom)
    np.testing.assert_array_equal(m.geom_margin, 0.01)
    goal = m.body("goal").id
    goal_geoms = np.flatnonzero(m.geom_bodyid == goal)
    assert m.body_mass[goal] == pytest.approx(0.6) and len(goal_geoms) == 3
    np.testing.assert_array_equal(m.geom_contype[goal_geoms], 1)
    np.testing.assert_array_equal(m.geom_conaffinity[goal_geoms], 2)
    np.testing.assert_array_equal(m.geom_size[m.geom("goal_box").id], [0.5, 0.5, 0.5])
    ant_geoms = np.flatnonzero((m.geom_bodyid != goal) & (m.geom_bodyid != 0))
    np.testing.assert_array_equal(m.geom_conaffinity[ant_geoms], 0)  # so the ant never collides with the goal
    assert m.geom_conaffinity[m.geom("floor").id] == 1
    np.testing.assert_array_equal(m.dof_damping[6:14], 1.0)
    np.testing.assert_array_equal(m.dof_armature[6:14], 1.0)
    np.testing.assert_array_equal(m.dof_damping[14:], 0.0)


def _ant_in_the_air(env: AntPositionEnv, xy, z: float = 0.9) -> np.ndarray:
    """Set the ant at rest in the air with an asymmetric pose and the goal body 5 m up; returns qpos."""
    qpos = env.init_qpos.copy()
    qpos[:3] = [*xy, z]
    qpos[7], qpos[9] = 0.5, 0.4  # hip_1 and hip_2 turned: the centre of mass leaves the torso's axis
    qpos[17] = 5.0
    env.set_state(qpos, np.zeros(env.model.nv))
    return qpos


@pytest.mark.parametrize(("xy", "action"), [((1.0, -2.0), np.full(8, 0.0)), ((-3.0, 0.5), np.linspace(-2, 2, 8))])
def test_ant_reward_closed_form_in_the_air(xy, action):
    env = make("AntPosition-v0")
    env.reset(seed=3)
    goal = env.goal
    _ant_in_the_air(env, xy)
    com0 = ant_com(env)
    assert np.linalg.norm(com0[:2] - np.asarray(xy)) > 0.01  # the torso's own position would give another reward
    _, reward, terminated, _, info = env.step(action)
    assert env.data.ncon == 0 and not terminated  # nothing touches: no contact cost, no termination
    com = ant_com(env)
    a = np.clip(action, -1, 1)
    expected = 1.0 - np.linalg.norm(com[:2] - goal) / 5.0 - ANT_CTRL_W * np.sum(a**2)
    assert reward == pytest.approx(expected, abs=1e-12)
    assert info["reward_ctrl"] == pytest.approx(-ANT_CTRL_W * np.sum(a**2), abs=1e-15)
    assert info["reward_contact"] == 0.0
    assert info["distance_to_goal"] == pytest.approx(np.linalg.norm(com[:2] - goal), abs=1e-12)
    if not action.any():
        # at rest with zero torques the ant falls rigidly: the centre of mass keeps x, y and drops g t^2 / 2
        np.testing.assert_allclose(com[:2], com0[:2], atol=1e-9)
        assert com[2] == pytest.approx(com0[2] - 0.5 * GRAVITY * 0.04**2, abs=1e-6)
        assert reward == pytest.approx(1.0 - np.linalg.norm(com0[:2] - goal) / 5.0, abs=1e-9)


def test_ant_contact_cost_of_the_resting_goal_body():
    env = make("AntPosition-v0")
    env.reset(seed=4)
    zero = np.zeros(8)
    for _ in range(40):  # the goal body drops from its initial pose and comes to rest on its 1 m box
        env.step(zero)
    goal_qpos = env.data.qpos[15:22].copy()
    assert goal_qpos[2] == pytest.approx(0.5, abs=0.03)
    qpos = _ant_in_the_air(env, (0.0, 0.0))
    qpos[15:22] = goal_qpos
    env.set_state(qpos, np.zeros(env.model.nv))
    _, reward, _, _, info = env.step(zero)
    # at rest the floor carries the goal's weight, 3 x 0.2 kg x 9.81 = 5.9 N, clipped to 1; no net torque
    assert info["reward_contact"] == pytest.approx(-ANT_CONTACT_W * 1.0, abs=2e-6)
    expected = 1.0 - np.linalg.norm(ant_com(env)[:2] - env.goal) / 5.0 - ANT_CONTACT_W
    assert reward == pytest.approx(expected, abs=2e-6)


def test_ant_at_goal_scores_close_to_one_and_succeeds():
    env = make("AntPosition-v0")
    env.reset(seed=3)
    goal = env.goal
    qpos = env.init_qpos.copy()
    qpos[:2] = goal  # the ant stands on the goal (the goal body does not collide with it)
    qpos[15:17] = goal
    env.set_state(qpos, np.zeros(env.model.nv))
    for _ in range(20):
        _, reward, terminated, _, info = env.step(np.zeros(8))
    assert not terminated
    distance = np.linalg.norm(ant_com(env)[:2] - goal)
    assert info["distance_to_goal"] == pytest.approx(distance) and distance < 0.05 and info["is_success"]
    assert 0.95 < reward < 1.0


def test_ant_sensors_give_the_contact_list_and_the_contact_forces():
    """The torso-floor contact sensor agrees with MuJoCo's contact list, and cfrc_ext is MuJoCo's own (the
    acceleration sensor makes mj_forward compute it) over random falls and recoveries."""
    env = make("AntPosition-v0")
    env.reset(seed=0)
    m, d = env.model, env.data
    torso, floor = m.geom("torso_geom").id, m.geom("floor").id
    rng = np.random.default_rng(0)
    seen = {True: 0, False: 0}
    for _ in range(600):
        _, _, terminated, _, _ = env.step(rng.uniform(-1, 1, 8))
        listed = {torso, floor} in [set(pair) for pair in d.contact.geom[: d.ncon]]
        assert env.torso_on_floor() == listed
        seen[listed] += 1
        cfrc = d.cfrc_ext.copy()
        mujoco.mj_rnePostConstraint(m, d)
        np.testing.assert_array_equal(cfrc, d.cfrc_ext)
        if terminated and not listed:  # an ant on its back stays there a while: keep stepping it
            env.reset()
    assert min(seen.values()) > 20, seen  # both cases were checked


def test_ant_termination_function():
    qpos, qvel = np.array(AUTHORS_ANT_QPOS + [0.0] * 7), np.zeros(20)

    def ended(z, on_floor=False, bad=None):
        q, v = qpos.copy(), qvel.copy()
        q[2] = z
        if bad is not None:
            v[bad] = np.nan
        return bool(ant_terminated(q, v, on_floor, (0.2, 1.0)))

    assert [ended(z) for z in (0.19, 0.2, 0.55, 1.0, 1.01)] == [True, False, False, False, True]
    assert ended(0.55, on_floor=True) and ended(0.55, bad=3)
    batch = ant_terminated(np.stack([qpos, qpos]), np.stack([qvel, qvel]), np.array([False, True]), (0.2, 1.0))
    np.testing.assert_array_equal(batch, [False, True])


def test_ant_terminates_when_the_torso_touches_the_floor_or_flies():
    env = make("AntPosition-v0")
    env.reset(seed=0)
    qpos = env.init_qpos.copy()
    qpos[2], qpos[3:7] = 0.25, [0.0, 1.0, 0.0, 0.0]  # upside down, the torso sphere on the floor
    env.set_state(qpos, np.zeros(env.model.nv))
    _, _, terminated, _, _ = env.step(np.zeros(8))
    assert terminated and 0.2 <= env.data.qpos[2] <= 1.0  # ended by the contact, not by the height
    _ant_in_the_air(env, (0.0, 0.0), z=1.2)
    _, _, terminated, _, _ = env.step(np.zeros(8))
    assert terminated and env.data.ncon == 0 and env.data.qpos[2] > 1.0
    _ant_in_the_air(env, (0.0, 0.0), z=0.9)
    assert not env.step(np.zeros(8))[2]


def test_ant_goal_radius_argument():
    env = make("AntPosition-v0", goal_radius=2.5)
    for i in range(20):
        obs, info = env.reset(seed=i)
        assert np.linalg.norm(env.goal) == pytest.approx(2.5)
        assert info["normalized_distance"] == pytest.approx(1.0)


# ------------------------------------------------------------------------------------------- Stairs
@pytest.mark.parametrize("randomization", ["trajectory", "stair"])
def test_stairs_layout_ranges_over_many_resets(randomization):
    env = make("Stairs-v0", stair_randomization=randomization)
    for i in range(100):
        env.reset(seed=i)
        heights, lengths = env.stair_heights, env.stair_lengths
        assert len(heights) == len(lengths) == 20
        assert ((heights >= 0.05) & (heights <= 0.25)).all()
        assert ((lengths >= 0.5) & (lengths <= 0.6)).all()
        # the simulated boxes carry exactly this layout
        start, end, top = stair_boxes_from_model(env)
        np.testing.assert_allclose(np.diff(np.concatenate(([0.0], top[:-1]))), heights, atol=1e-12)
        np.testing.assert_allclose((end - start)[:-1], lengths, atol=1e-12)
        np.testing.assert_allclose(start[1:], end[:-1], atol=1e-12)  # no gaps
        assert start[0] == pytest.approx(FIRST_STAIR_X)


def test_stairs_trajectory_mode_draws_one_rise_and_tread_per_episode():
    env = make("Stairs-v0")  # the default
    rises, treads = [], []
    for i in range(200):
        env.reset(seed=i)
        heights, lengths = env.stair_heights, env.stair_lengths
        np.testing.assert_array_equal(heights, heights[0])  # every stair of the episode alike
        np.testing.assert_array_equal(lengths, lengths[0])
        h, length = heights[0], lengths[0]
        assert 0.05 <= h <= 0.25 and 0.5 <= length <= 0.6
        # the staircase in closed form: stair i (from 0) starts at 0.3 + i l, its top is (i + 1) h
        start, _, top = stair_boxes_from_model(env)
        np.testing.assert_allclose(start[:20], FIRST_STAIR_X + length * np.arange(20), atol=1e-12)
        np.testing.assert_allclose(top[:20], h * np.arange(1, 21), atol=1e-12)
        rises.append(h)
        treads.append(length)
    # between episodes the draws fill the ranges: U(a, b) has mean (a + b) / 2 and sd (b - a) / sqrt(12)
    assert np.mean(rises) == pytest.approx(0.15, abs=0.015) and np.std(rises) == pytest.approx(0.2 / 12**0.5, abs=0.01)
    assert np.mean(treads) == pytest.approx(0.55, abs=0.0075) and np.std(treads) == pytest.approx(0.1 / 12**0.5, abs=0.005)


def test_stairs_stair_mode_draws_every_stair():
    env = make("Stairs-v0", stair_randomization="stair")
    for i in range(20):
        env.reset(seed=i)
        heights, lengths = env.stair_heights, env.stair_lengths
        assert len(set(heights.tolist())) == 20 and len(set(lengths.tolist())) == 20
        # 20 draws of U(0.05, 0.25): their sd is 0.058 in expectation, far from 0
        assert heights.std() > 0.03 and lengths.std() > 0.015


def test_stairs_randomization_survives_pickling():

    for randomization in ("trajectory", "stair"):
        env = pickle.loads(pickle.dumps(gym.make("Stairs-v0", stair_randomization=randomization).unwrapped))
        env.reset(seed=0)
        assert (len(set(env.stair_heights.tolist())) == 1) == (randomization == "trajectory")


@pytest.mark.parametrize("x", [0.0, 0.77, 2.31, 5.0, 9.6])
def test_stairs_height_samples_match_layout(x):
    env = make("Stairs-v0")
    env.reset(seed=11)
    qpos = env.data.qpos.copy()
    qpos[0] = x
    env.set_state(qpos, env.data.qvel.copy())
    obs = env._get_obs()
    from_lists = stair_tops_from_lists(env)
    from_model = stair_boxes_from_model(env)
    ground = height_by_loop(*from_lists, x)
    assert ground == pytest.approx(height_by_loop(*from_model, x))
    for k, offset in enumerate(TERRAIN_OFFSETS):
        expected = height_by_loop(*from_lists, x + offset) - ground
        assert obs[17 + k] == pytest.approx(expected, abs=1e-12)
        assert obs[17 + k] == pytest.approx(height_by_loop(*from_model, x + offset) - ground, abs=1e-12)
    assert obs[0] == pytest.approx(qpos[1] - ground)


def test_stairs_context_features_carry_the_layout():
    env = make("Stairs-v0", stair_randomization="stair")
    features = list(env.context_features)
    others = [i for i in range(17, 42) if i not in features]
    (k1, split1), (k2, split2) = env.context_grid
    assert k1 in features and k2 in features and split1 == pytest.approx(0.15) and split2 == pytest.approx(0.3)
    cells = np.zeros(4, dtype=int)
    seen = []
    for i in range(200):
        obs, _ = env.reset(seed=i)
        h = env.stair_heights
        assert (obs[features] >= h[0] - 1e-12).all()  # every feature lies on a stair
        np.testing.assert_array_equal(obs[others], 0.0)  # the rest sees the floor before the stairs
        assert obs[k1] == pytest.approx(h[0]) and obs[k2] == pytest.approx(h[0] + h[1])
        cells[2 * (obs[k1] > split1) + (obs[k2] > split2)] += 1
        seen.append(obs[features])
    assert (np.std(seen, axis=0) > 0.03).all()  # each feature varies with the layout
    assert (cells > 10).all(), cells


def test_stairs_trajectory_mode_declares_no_grid_and_its_features_carry_the_layout():
    env = make("Stairs-v0")
    # a grid on the tops of stairs 1 and 2 would see h and 2 h: two of its four cells would stay empty
    assert env.context_grid is None
    features = list(env.context_features)
    assert features == list(make("Stairs-v0", stair_randomization="stair").context_features)
    others = [i for i in range(17, 42) if i not in features]
    seen = []
    for i in range(100):
        obs, _ = env.reset(seed=i)
        h, length = env.stair_heights[0], env.stair_lengths[0]
        np.testing.assert_array_equal(obs[others], 0.0)
        # sample k at o_k (torso at x ~ 0) is on stair 1 (top h) before 0.3 + l, on stair 2 (top 2 h) after
        x = env.data.qpos[0]
        on_second = x + TERRAIN_OFFSETS[np.array(features) - 17] >= FIRST_STAIR_X + length
        np.testing.assert_allclose(obs[features], np.where(on_second, 2 * h, h), atol=1e-12)
        seen.append(obs[features])
    assert (np.std(seen, axis=0) > 0.03).all()


def _sphere_stairs_env() -> StairsEnv:
    class SphereStairs(StairsEnv):
        """Stairs plus a free test sphere, to watch collisions with the re-laid-out stairs."""

        def _build_spec(self):
            spec = super()._build_spec()
            ball = spec.worldbody.add_body(name="ball", pos=[-5, 0, 0.2])
            ball.add_freejoint()
            ball.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.05, 0, 0], contype=1, conaffinity=1)
            return spec

    return SphereStairs()


def test_body_rests_on_stair_top_after_relayout():
    env = _sphere_stairs_env()
    m, d = env.model, env.data
    adr = m.jnt_qposadr[m.body("ball").jntadr[0]]
    stair = 6  # about 3.5 m ahead, out of reach of the collapsing walker
    tops = []
    for seed in (0, 1, 2, 3):
        env.reset(seed=seed)
        start, end, top = stair_tops_from_lists(env)
        d.qpos[adr : adr + 3] = [(start[stair] + end[stair]) / 2, 0.0, top[stair] + 0.3]
        d.qpos[adr + 3 : adr + 7] = [1, 0, 0, 0]
        d.qvel[:] = 0
        mujoco.mj_forward(m, d)
        for _ in range(400):
            mujoco.mj_step(m, d)
        assert d.qpos[adr + 2] == pytest.approx(top[stair] + 0.05, abs=5e-3), (seed, top[stair])
        tops.append(top[stair])
    assert max(tops) - min(tops) > 0.1  # the layouts really differed


def test_refit_equals_fresh_compile():
    env = make("Stairs-v0")
    env.reset(seed=21)
    m = env.model
    spec = env._build_spec()
    body = m.body("stairs").id
    for g in np.flatnonzero(m.geom_bodyid == body):
        geom = spec.geom(m.geom(g).name)
        geom.pos, geom.size = m.geom_pos[g], m.geom_size[g]
    fresh = spec.compile()
    np.testing.assert_array_equal(fresh.bvh_child, m.bvh_child)
    np.testing.assert_allclose(m.bvh_aabb, fresh.bvh_aabb, atol=1e-9)
    np.testing.assert_allclose(m.geom_rbound, fresh.geom_rbound, atol=1e-9)
    np.testing.assert_allclose(m.geom_aabb, fresh.geom_aabb, atol=1e-9)


def _place_walker(env: StairsEnv, x: float, height_above: float) -> None:
    qpos = env.init_qpos.copy()
    qpos[0] = x
    qpos[1] = float(env.terrain_height(x)) + height_above
    env.set_state(qpos, np.zeros(env.model.nv))


def test_stairs_health_follows_stair_height_and_success():
    env = make("Stairs-v0")
    env.reset(seed=2)
    start = env.stair_starts
    # standing on stair index 12 (the 13th): healthy although metres above the floor; 13 stairs climbed
    _place_walker(env, start[12] + 0.3, 1.25)
    assert env.terrain_height(env.data.qpos[0]) > 1.0
    assert env.data.qpos[1] > 2.0  # an absolute height check (Walker2d's) would call this a fall
    _, _, terminated, _, info = env.step(np.zeros(6))
    assert not terminated and info["stairs_climbed"] == 13 and info["is_success"]
    assert info["forward_progress"] == pytest.approx(env.data.qpos[0] - env.init_qpos[0], abs=0.02)
    # crouched 0.5 m above the stair: fallen, although 1.5 m above the floor
    _place_walker(env, start[12] + 0.3, 0.5)
    assert env.data.qpos[1] > 0.8 and env.step(np.zeros(6))[2]
    # on stair index 3 (4 climbed): healthy, not yet a success (needs 10)
    _place_walker(env, start[3] + 0.3, 1.25)
    _, _, terminated, _, info = env.step(np.zeros(6))
    assert not terminated and info["stairs_climbed"] == 4 and not info["is_success"]


def test_stairs_health_function():
    qpos = np.zeros(9)
    terrain = np.zeros(27)
    terrain[0], terrain[1] = 0.7, 0.5  # under the torso, and 0.3 m behind it: the reference
    for z, ok in ((1.29, False), (1.31, True), (2.49, True), (2.51, False)):
        qpos[1] = z
        assert bool(stairs_healthy(qpos, terrain, (0.8, 2.0), (-1.0, 1.0))) is ok, z
    qpos[1] = 1.75
    for angle, ok in ((-1.01, False), (-0.99, True), (0.99, True), (1.01, False)):
        qpos[2] = angle
        assert bool(stairs_healthy(qpos, terrain, (0.8, 2.0), (-1.0, 1.0))) is ok, angle
    qpos[2] = 0.0
    batch = stairs_healthy(np.stack([qpos, qpos]), np.stack([terrain, terrain + 1.0]), (0.8, 2.0), (-1.0, 1.0))
    np.testing.assert_array_equal(batch, [True, False])


def test_stairs_health_reference_is_the_terrain_behind_the_torso():
    env = make("Stairs-v0")
    env.reset(seed=5)
    edge = env.stair_starts[4]
    low, high = env.terrain_height(edge - 0.01), env.terrain_height(edge + 0.01)
    qpos = env.init_qpos.copy()
    # torso 0.2 m past the edge, 0.85 m above the lower stair: healthy, as the reference 0.3 m behind
    # the torso is the lower stair, although the torso is less than 0.8 m above the stair under it
    qpos[0], qpos[1] = edge + 0.2, low + 0.85
    assert qpos[1] - high < 0.8
    env.set_state(qpos, np.zeros(env.model.nv))
    assert env.is_healthy
    qpos[0] = edge + 0.31  # now the reference is the higher stair
    env.set_state(qpos, np.zeros(env.model.nv))
    assert not env.is_healthy


def _walker_in_the_air(env: StairsEnv, x: float, vx: float) -> None:
    """The walker at rest pose 1.5 m above the terrain, moving forward at vx, joints still."""
    qpos = env.init_qpos.copy()
    qpos[0], qpos[1] = x, float(env.terrain_height(x)) + 1.5
    qvel = np.zeros(env.model.nv)
    qvel[0] = vx
    env.set_state(qpos, qvel)


def test_stairs_reward_closed_form_in_the_air():
    env = make("Stairs-v0")
    env.reset(seed=1)
    # zero torques, joints still, no contact: the walker moves rigidly, so v_x is exactly its initial vx
    _walker_in_the_air(env, 2.0, 1.3)
    _, reward, terminated, _, info = env.step(np.zeros(6))
    assert env.data.ncon == 0 and not terminated
    assert info["x_velocity"] == pytest.approx(1.3, abs=1e-9)
    assert reward == pytest.approx(1.3 + 0.01, abs=1e-9)
    assert info["reward_ctrl"] == 0.0 and info["reward_alive"] == 0.01
    # torques: the control cost is 0.5e-2 * sum(a^2) of the clipped action
    _walker_in_the_air(env, 2.0, 0.0)
    x0 = env.data.qpos[0]
    action = np.array([0.3, -0.2, 0.1, 0.0, 1.5, -4.0])
    _, reward, _, _, info = env.step(action)
    ctrl = STAIRS_CTRL_W * (0.09 + 0.04 + 0.01 + 0.0 + 1.0 + 1.0)
    assert info["reward_ctrl"] == pytest.approx(-ctrl, abs=1e-15)
    vx = (env.data.qpos[0] - x0) / 0.008
    assert info["x_velocity"] == pytest.approx(vx)
    assert reward == pytest.approx(vx - ctrl + 0.01, abs=1e-12)


def test_stairs_control_cost_of_the_untrained_policy():
    env = make("Stairs-v0")
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    costs = []
    for _ in range(2000):
        _, _, terminated, _, info = env.step(rng.standard_normal(6))  # unit Gaussian, clipped by the env
        costs.append(-info["reward_ctrl"])
        if terminated:
            env.reset()
    costs = np.array(costs)
    expected = STAIRS_CTRL_W * 6 * CLIPPED_SQUARE_MEAN  # 0.0155
    assert expected <= 0.05 and costs.max() <= STAIRS_CTRL_W * 6 + 1e-15
    # per-step sd is about 0.005, so the 2000-step mean is within 1.1e-4 (1 sd) of its expectation
    assert costs.mean() == pytest.approx(expected, abs=5e-4)


# ---------------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("env_id", IDS)
def test_bad_actions_raise(env_id):
    env = make(env_id)
    env.reset(seed=0)
    n = env.action_space.shape[0]
    ctrl = env.data.ctrl.copy()
    for bad in (np.zeros(n + 1), np.zeros((1, n)), np.zeros(0)):
        with pytest.raises(ValueError, match="shape"):
            env.step(bad)
    for value in (np.nan, np.inf, -np.inf):
        action = np.zeros(n)
        action[1] = value
        with pytest.raises(ValueError, match="finite"):
            env.step(action)
    np.testing.assert_array_equal(env.data.ctrl, ctrl)  # nothing reached the actuators
    assert np.isfinite(env.data.ctrl).all()


@pytest.mark.parametrize(
    ("cls", "kwargs", "match"),
    [
        (AntPositionEnv, {"goal_radius": 0.0}, "goal_radius"),
        (AntPositionEnv, {"goal_radius": -5.0}, "goal_radius"),
        (AntPositionEnv, {"success_distance": 0.0}, "success_distance"),
        (AntPositionEnv, {"ctrl_cost_weight": -1.0}, "ctrl_cost_weight"),
        (AntPositionEnv, {"contact_cost_weight": np.nan}, "contact_cost_weight"),
        (AntPositionEnv, {"healthy_z_range": (1.0, 0.2)}, "healthy_z_range"),
        (AntPositionEnv, {"reset_noise_scale": -0.1}, "reset_noise_scale"),
        (StairsEnv, {"ctrl_cost_weight": -0.5}, "ctrl_cost_weight"),
        (StairsEnv, {"healthy_angle_range": (1.0,)}, "healthy_angle_range"),
        (StairsEnv, {"alive_bonus": np.inf}, "alive_bonus"),
        (StairsEnv, {"n_stairs": 0}, "n_stairs"),
        (StairsEnv, {"height_range": (-0.05, 0.25)}, "height_range"),
        (StairsEnv, {"height_range": (0.25, 0.05)}, "height_range"),
        (StairsEnv, {"length_range": (-0.5, 0.6)}, "length_range"),
        (StairsEnv, {"length_range": (0.6, 0.5)}, "length_range"),
        (StairsEnv, {"length_range": (0.0, 0.5)}, "length_range"),
        (StairsEnv, {"n_stairs": 5, "success_stairs": 6}, "success_stairs"),
        (StairsEnv, {"stair_randomization": "episode"}, "stair_randomization.*'trajectory'.*'stair'.*'episode'"),
        (StairsEnv, {"stair_randomization": None}, "stair_randomization.*'trajectory'.*'stair'"),
        (StairsEnv, {"horizon": 0}, "horizon must be None .* or an integer >= 1"),
        (StairsEnv, {"horizon": 2.5}, "horizon"),
        (AntPositionEnv, {"horizon": -1}, "horizon"),
        (AntPositionEnv, {"horizon": True}, "horizon"),
    ],
)
def test_constructor_validation(cls, kwargs, match):
    with pytest.raises(ValueError, match=match):
        cls(**kwargs)


# Gymnasium Ant-v5 / Walker2d-v5 arguments the old subclasses accepted and ignored, and their neighbours
REFUSED = [
    (AntPositionEnv, "healthy_reward", 1.0),
    (AntPositionEnv, "forward_reward_weight", 1.0),
    (AntPositionEnv, "terminate_when_unhealthy", False),
    (AntPositionEnv, "contact_force_range", (-2.0, 2.0)),
    (AntPositionEnv, "frame_skip", 5),
    (AntPositionEnv, "xml_file", "ant.xml"),
    (StairsEnv, "healthy_reward", 1.0),
    (StairsEnv, "terminate_when_unhealthy", False),
    (StairsEnv, "frame_skip", 2),
    (StairsEnv, "no_such_argument", 0),
]


@pytest.mark.parametrize(("cls", "name", "value"), REFUSED)
def test_unused_keyword_arguments_raise_naming_them(cls, name, value):
    with pytest.raises(ValueError, match=f"unsupported keyword argument.*{name}"):
        cls(**{name: value})
    with pytest.raises(ValueError, match=name):  # also through gymnasium.make
        gym.make("AntPosition-v0" if cls is AntPositionEnv else "Stairs-v0", **{name: value})


def _first_step_info(env_id: str, action: np.ndarray | None = None, **kwargs) -> tuple[bool, dict]:
    env = make(env_id, **kwargs)
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(np.full(env.action_space.shape, 0.5) if action is None else action)
    return terminated, info


def test_ant_arguments_act():
    _, base = _first_step_info("AntPosition-v0")
    _, info = _first_step_info("AntPosition-v0", ctrl_cost_weight=0.1)
    assert info["reward_ctrl"] == pytest.approx(-0.1 * 8 * 0.25) and base["reward_ctrl"] == pytest.approx(-ANT_CTRL_W * 2)
    _, info = _first_step_info("AntPosition-v0", contact_cost_weight=1.0)
    assert info["reward_contact"] == pytest.approx(base["reward_contact"] / ANT_CONTACT_W)
    _, info = _first_step_info("AntPosition-v0", success_distance=10.0)
    assert info["is_success"] and not base["is_success"]
    terminated, _ = _first_step_info("AntPosition-v0", healthy_z_range=(0.2, 0.5))  # the torso starts at 0.55
    assert terminated
    env = make("AntPosition-v0", reset_noise_scale=0.0)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs[22:42], 0.0)


def test_stairs_arguments_act():
    zero = np.zeros(6)
    _, base = _first_step_info("Stairs-v0", zero)
    _, info = _first_step_info("Stairs-v0", zero, alive_bonus=0.5)
    assert info["reward_alive"] == 0.5 and base["reward_alive"] == 0.01
    _, info = _first_step_info("Stairs-v0", zero, forward_reward_weight=2.0)
    assert info["reward_forward"] == pytest.approx(2.0 * base["reward_forward"])
    _, info = _first_step_info("Stairs-v0", ctrl_cost_weight=1.0)
    assert info["reward_ctrl"] == pytest.approx(-6 * 0.25)
    terminated, _ = _first_step_info("Stairs-v0", zero, healthy_z_range=(1.3, 2.0))  # the torso starts at 1.25
    assert terminated and not _first_step_info("Stairs-v0", zero)[0]
    terminated, _ = _first_step_info("Stairs-v0", zero, healthy_angle_range=(0.5, 1.0))
    assert terminated
    env = make("Stairs-v0", reset_noise_scale=0.0)
    obs, _ = env.reset(seed=0)
    np.testing.assert_array_equal(obs[1:8], 0.0)
    np.testing.assert_array_equal(obs[8:17], 0.0)


@pytest.mark.parametrize("env_id", IDS)
@pytest.mark.parametrize("corruption", ["nan_qpos", "huge_qvel"])
def test_physics_blowup_ends_episode(env_id, corruption):
    env = make(env_id)
    env.reset(seed=0)
    env.step(np.zeros(env.action_space.shape))
    if corruption == "nan_qpos":
        env.data.qpos[2] = np.nan
    else:
        env.data.qvel[:] = 1e12
    obs, reward, terminated, _, info = env.step(np.zeros(env.action_space.shape))
    assert terminated and info["physics_unstable"]
    assert np.isfinite(obs).all() and np.isfinite(reward)
    key = "distance_to_goal" if env_id == "AntPosition-v0" else "forward_progress"
    assert np.isfinite(info[key]) and not info["is_success"]
    # a normal step afterwards reports stable physics again
    env.reset(seed=1)
    _, _, _, _, info = env.step(np.zeros(env.action_space.shape))
    assert not info["physics_unstable"]


# ----------------------------------------------------------------------------------------- horizon
@pytest.mark.parametrize("env_id", IDS)
def test_time_feature_wrapper_appends_the_remaining_time(env_id):
    limit = {"AntPosition-v0": 200, "Stairs-v0": 1000}[env_id]  # the registered episode lengths
    env = TimeFeatureWrapper(gym.make(env_id))
    obs, _ = env.reset(seed=0)
    plain, _ = gym.make(env_id).reset(seed=0)
    assert obs.shape == (plain.size + 1,) and obs[-1] == 1.0
    np.testing.assert_array_equal(obs[:-1], plain)
    for t in (1, 2, 3):
        obs = env.step(np.zeros(env.action_space.shape))[0]
        assert obs[-1] == pytest.approx(1.0 - t / limit, abs=1e-15)
