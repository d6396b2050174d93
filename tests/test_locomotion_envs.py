"""Tests of the locomotion tasks AntPosition-v0 and Stairs-v0 (dnc_envs.ant_position, dnc_envs.stairs)."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering; must precede the first mujoco import

import dnc_envs  # noqa: F401  (registers the task ids)
import gymnasium as gym
import mujoco
import numpy as np
import pytest
from dnc_envs.ant_position import AntPositionEnv
from dnc_envs.stairs import FIRST_STAIR_X, LANDING_LENGTH, TERRAIN_OFFSETS, StairsEnv
from gymnasium.utils.env_checker import check_env

IDS = ["AntPosition-v0", "Stairs-v0"]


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


@pytest.mark.parametrize(("env_id", "obs_dim", "act_dim"), [("AntPosition-v0", 112, 8), ("Stairs-v0", 42, 6)])
def test_dimensions(env_id, obs_dim, act_dim):
    env = gym.make(env_id)
    assert env.observation_space.shape == (obs_dim,)
    assert env.action_space.shape == (act_dim,)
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
def test_ant_goal_on_circle_and_in_observation():
    env = make("AntPosition-v0")
    goals = []
    for i in range(300):
        obs, info = env.reset(seed=i)
        goal = env.goal
        np.testing.assert_allclose(np.linalg.norm(goal), 5.0, atol=1e-12)
        np.testing.assert_array_equal(obs[list(env.context_features)], goal)
        np.testing.assert_allclose(obs[109:111], goal - env.data.body("torso").xpos[:2])
        assert obs[111] == pytest.approx(1.0)
        assert info["distance_to_goal"] == pytest.approx(np.linalg.norm(goal - env.data.body("torso").xpos[:2]))
        goals.append(goal)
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


def test_ant_goal_radius_argument():
    env = make("AntPosition-v0", goal_radius=2.5)
    for i in range(20):
        env.reset(seed=i)
        assert np.linalg.norm(env.goal) == pytest.approx(2.5)


def test_ant_at_goal_at_rest_scores_close_to_one():
    env = make("AntPosition-v0")
    env.reset(seed=3)
    goal = env.goal.copy()
    initial_distance = np.linalg.norm(goal - env.data.body("torso").xpos[:2])
    qpos = env.init_qpos.copy()
    qpos[:2] = goal
    env.set_state(qpos, np.zeros(env.model.nv))
    zero = np.zeros(8)
    for _ in range(20):  # let it settle onto its legs
        _, reward, terminated, _, info = env.step(zero)
    assert not terminated
    distance = np.linalg.norm(goal - env.data.qpos[:2])
    contact = np.linalg.norm(np.clip(env.data.cfrc_ext[1:], -1.0, 1.0))
    expected = 1.0 - distance / initial_distance - 0.001 * contact
    assert reward == pytest.approx(expected, abs=1e-9)
    assert reward > 0.98
    assert info["distance_to_goal"] == pytest.approx(distance) and info["is_success"]


def test_ant_reward_terms_far_from_goal():
    env = make("AntPosition-v0")
    _, info0 = env.reset(seed=4)
    action = np.full(8, 0.5)
    _, reward, _, _, info = env.step(action)
    assert info["reward_ctrl"] == pytest.approx(-0.01 * np.linalg.norm(action))
    # torso position = the free joint's x, y (xpos lags one substep behind qpos after mj_step)
    d = np.linalg.norm(env.goal - env.data.qpos[:2])
    assert info["reward_distance"] == pytest.approx(1 - d / info0["distance_to_goal"])
    assert reward == pytest.approx(info["reward_distance"] + info["reward_ctrl"] + info["reward_contact"])
    assert abs(reward) < 0.1 and not info["is_success"]
    # out-of-range actions are clipped before control and cost
    _, _, _, _, info = env.step(np.full(8, 3.0))
    assert info["reward_ctrl"] == pytest.approx(-0.01 * np.sqrt(8))
    np.testing.assert_array_equal(env.data.ctrl, np.ones(8))


# ------------------------------------------------------------------------------------------- Stairs
def test_stairs_layout_ranges_over_many_resets():
    env = make("Stairs-v0")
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
    assert env.stair_heights.std() > 0.03  # actually random, not constant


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
    env = make("Stairs-v0")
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
    assert env._terrain_at(env.data.qpos[0]) > 1.0
    _, _, terminated, _, info = env.step(np.zeros(6))
    assert not terminated and info["stairs_climbed"] == 13 and info["is_success"]
    assert info["forward_progress"] == pytest.approx(env.data.qpos[0] - env.init_qpos[0], abs=0.02)
    # crouched 0.5 m above the stair: fallen
    _place_walker(env, start[12] + 0.3, 0.5)
    assert env.step(np.zeros(6))[2]
    # on stair index 3 (4 climbed): healthy, not yet a success (needs 10)
    _place_walker(env, start[3] + 0.3, 1.25)
    _, _, terminated, _, info = env.step(np.zeros(6))
    assert not terminated and info["stairs_climbed"] == 4 and not info["is_success"]


def test_stairs_reward_terms():
    env = make("Stairs-v0")
    env.reset(seed=1)
    x0 = env.data.qpos[0]
    action = np.array([0.3, -0.2, 0.1, 0.0, 0.5, -0.4])
    _, reward, _, _, info = env.step(action)
    vx = (env.data.qpos[0] - x0) / env.dt
    assert info["x_velocity"] == pytest.approx(vx)
    assert reward == pytest.approx(vx - 0.5 * np.linalg.norm(action) + 0.01)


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
        (StairsEnv, {"n_stairs": 0}, "n_stairs"),
        (StairsEnv, {"height_range": (-0.05, 0.25)}, "height_range"),
        (StairsEnv, {"height_range": (0.25, 0.05)}, "height_range"),
        (StairsEnv, {"length_range": (-0.5, 0.6)}, "length_range"),
        (StairsEnv, {"length_range": (0.6, 0.5)}, "length_range"),
        (StairsEnv, {"length_range": (0.0, 0.5)}, "length_range"),
        (StairsEnv, {"n_stairs": 5, "success_stairs": 6}, "success_stairs"),
    ],
)
def test_constructor_validation(cls, kwargs, match):
    with pytest.raises(ValueError, match=match):
        cls(**kwargs)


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
