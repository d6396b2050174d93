"""Episode starts drawn for many slots at once, and the context restriction's rejection sampling over all slots.

The expected starts are the tasks' documented definitions written out here slot by slot, one ``Generator.uniform``
call per drawn quantity in the order the tasks draw them; the vectorised starts must equal them bit for bit.
"""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
from dnc_envs import TASKS, make_batched_vec_env
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_dnc.dnc.contexts import (
    ContextRestrictedVecEnv,
    FunctionPartition,
    KMeansPartition,
    build_partition,
    restrict_to_contexts,
)
from tests.point_env import GoalFixedAfterResets, PointGoalEnv

N_SLOTS = 8
BOX = spaces.Box(-3.0, 3.0, (4,))


def picking_start(rng: np.random.Generator, model) -> tuple[np.ndarray, np.ndarray]:
    """The box uniform in (0.6, 0.2) +- 0.1 at z = 0.03, the shoulder at -1 rad, velocity noise +-0.005."""
    box_xy = np.array([0.6, 0.2]) + rng.uniform(-0.1, 0.1, 2)
    qvel = rng.uniform(-0.005, 0.005, model.nv)
    qvel[9:12] = 0.0  # the box's linear velocity
    qpos = model.qpos0.copy()
    qpos[1] = -1.0
    qpos[9:12] = [*box_xy, 0.03]
    return qpos, qvel


def lobbing_start(rng: np.random.Generator, model) -> tuple[np.ndarray, np.ndarray]:
    """Picking's arm and velocity noise, the box at (0.6, 0.2, 0.03), the goal's slides offset by U(-0.4, 0.4)^2."""
    qvel = rng.uniform(-0.005, 0.005, model.nv)
    qvel[9:12] = 0.0
    qpos = model.qpos0.copy()
    qpos[1] = -1.0
    qpos[9:12] = [0.6, 0.2, 0.03]
    qpos[16:18] += rng.uniform(-0.4, 0.4, 2)
    return qpos, qvel


def catching_start(rng: np.random.Generator, model) -> tuple[np.ndarray, np.ndarray]:
    """The authors' init_qpos (+1 on qpos[6], +1.5 on qpos[10]), the ball at (y, z) = (0.1, 1.7) + U(-0.2, 0.2)^2
    flying at (-7, 0, 0) m/s."""
    qpos = np.array([3.0, 0.1, 1.0, 0.707, 0.0, 0.0, 0.707, 0.0, -1.5, 0.0, 1.5, -2.8, 0.0, 0.0, 0.0, 0.0])
    qpos[6] += 1.0
    qpos[10] += 1.5
    qpos[1:3] = np.array([0.1, 1.7]) + rng.uniform(-0.2, 0.2, 2)
    qvel = np.zeros(model.nv)
    qvel[:3] = [-7.0, 0.0, 0.0]
    return qpos, qvel


def ant_start(rng: np.random.Generator, model) -> tuple[np.ndarray, np.ndarray]:
    """The goal at angle U(0, 2 pi) on the 5 m circle, written into the goal body; velocity noise +-0.005."""
    angle = rng.uniform(0.0, 2.0 * np.pi)
    qpos = model.numeric("init_qpos").data.copy()
    qpos[15:17] = 5.0 * np.array([np.cos(angle), np.sin(angle)])
    qvel = rng.uniform(-0.005, 0.005, model.nv)
    qvel[9:12] = 0.0  # the goal body's linear velocity
    return qpos, qvel


def stairs_start(rng: np.random.Generator, model) -> tuple[np.ndarray, np.ndarray]:
    """One rise U(0.05, 0.25) and one tread U(0.5, 0.6) per staircase, then Walker2d's noise +-5e-3 on qpos, qvel."""
    rng.uniform(0.05, 0.25, 1), rng.uniform(0.5, 0.6, 1)  # the staircase (checked in its own test)
    return model.qpos0 + rng.uniform(-5e-3, 5e-3, model.nq), rng.uniform(-5e-3, 5e-3, model.nv)


EXPECTED_STARTS = {"Picking-v0": picking_start, "Lobbing-v0": lobbing_start, "Catching-v0": catching_start,
                   "AntPosition-v0": ant_start, "Stairs-v0": stairs_start}


def task_and_sim(env_id: str, n: int = N_SLOTS):
    venv = make_batched_vec_env(env_id, n, seed=0, n_threads=1)
    return venv.unwrapped._task, venv.unwrapped._sim


def test_every_task_has_an_expected_start():
    assert set(EXPECTED_STARTS) == set(TASKS)


@pytest.mark.parametrize("env_id", list(TASKS))
def test_vectorised_starts_equal_the_per_slot_definition(env_id):
    task, sim = task_and_sim(env_id)
    slots = np.array([0, 2, 3, 7])
    rngs = [np.random.default_rng(seed) for seed in (5, 6, 7, 8)]
    twins = [copy.deepcopy(rng) for rng in rngs]
    for _ in range(3):  # each slot's generator goes on from where its last start left it
        qpos, qvel = task.start_states(slots, rngs, sim)
        assert qpos.shape == (len(slots), sim.model.nq) and qvel.shape == (len(slots), sim.model.nv)
        for row, twin in enumerate(twins):
            expected_qpos, expected_qvel = EXPECTED_STARTS[env_id](twin, sim.model)
            np.testing.assert_array_equal(qpos[row], expected_qpos)
            np.testing.assert_array_equal(qvel[row], expected_qvel)


@pytest.mark.parametrize("env_id, low, high", [
    ("Picking-v0", [0.5, 0.1], [0.7, 0.3]),  # box x, y: qpos[9:11]
    ("Lobbing-v0", [-0.4, -0.4], [0.4, 0.4]),  # goal offset: qpos[16:18]
    ("Catching-v0", [-0.1, 1.5], [0.3, 1.9]),  # ball y, z: qpos[1:3]
])
def test_start_positions_fill_their_documented_squares(env_id, low, high):
    task, sim = task_and_sim(env_id)
    columns = {"Picking-v0": slice(9, 11), "Lobbing-v0": slice(16, 18), "Catching-v0": slice(1, 3)}[env_id]
    rngs = [np.random.default_rng(seed) for seed in range(N_SLOTS)]
    points = np.concatenate([task.start_states(np.arange(N_SLOTS), rngs, sim)[0][:, columns] for _ in range(64)])
    assert (points >= low).all() and (points <= high).all()
    # 512 uniform points reach within 2% of the width of every side
    width = np.subtract(high, low)
    np.testing.assert_array_less(points.min(axis=0) - low, 0.02 * width)
    np.testing.assert_array_less(high - points.max(axis=0), 0.02 * width)


def test_ant_goals_lie_on_the_circle_at_uniform_angles():
    task, sim = task_and_sim("AntPosition-v0")
    rngs = [np.random.default_rng(seed) for seed in range(N_SLOTS)]
    goals = np.concatenate([task.start_states(np.arange(N_SLOTS), rngs, sim)[0][:, 15:17] for _ in range(64)])
    np.testing.assert_allclose(np.linalg.norm(goals, axis=1), 5.0, rtol=1e-12)
    counts = np.bincount(((np.arctan2(goals[:, 1], goals[:, 0]) + np.pi) // (np.pi / 2)).astype(int), minlength=4)
    assert counts.min() > 512 / 4 * 0.7, counts  # every quadrant near its share of 128


@pytest.mark.parametrize("stair_randomization", ["trajectory", "stair"])
def test_every_slot_gets_its_own_staircase_in_its_model(stair_randomization):
    venv = make_batched_vec_env("Stairs-v0", 4, seed=2, n_threads=1,
                                env_kwargs={"stair_randomization": stair_randomization})
    venv.reset()
    raw, model = venv.unwrapped, venv.unwrapped._sim.model
    heights = np.array(venv.get_attr("stair_heights"))
    lengths = np.array(venv.get_attr("stair_lengths"))
    assert ((heights >= 0.05) & (heights <= 0.25)).all() and ((lengths >= 0.5) & (lengths <= 0.6)).all()
    per_slot = [len(np.unique(row)) for row in heights]
    assert per_slot == ([1] * 4 if stair_randomization == "trajectory" else [20] * 4)
    assert len(np.unique(heights[:, 0])) == 4  # the slots' staircases differ
    geoms = [model.geom(f"stair_{i}_geom").id for i in range(20)]
    sizes, positions = raw._sim.batch.expand("geom_size"), raw._sim.batch.expand("geom_pos")
    for slot in range(4):
        # each stair a box from the floor to its top, its front edge at 0.3 m plus the treads before it
        np.testing.assert_allclose(sizes[slot, geoms, 2], np.cumsum(heights[slot]) / 2)
        np.testing.assert_allclose(sizes[slot, geoms, 0], lengths[slot] / 2)
        fronts = positions[slot, geoms, 0] - sizes[slot, geoms, 0]
        np.testing.assert_allclose(fronts, 0.3 + np.concatenate(([0.0], np.cumsum(lengths[slot])[:-1])))
        np.testing.assert_allclose(venv.get_attr("stair_starts", indices=[slot])[0], fronts)


@pytest.mark.parametrize("env_id", list(TASKS))
def test_a_slot_start_depends_on_its_seed_only(env_id):
    venv = make_batched_vec_env(env_id, 6, seed=0, n_threads=1)
    venv.reset()
    ((alone, _),) = venv.env_method("reset", seed=11, indices=[4])
    together = venv.env_method("reset", seed=11, indices=[5, 0, 4])  # in any order, with other slots
    np.testing.assert_array_equal(together[2][0], alone)
    observation, _ = gym.make(env_id).reset(seed=11)
    np.testing.assert_array_equal(observation, alone)


def kmeans_context(partition: KMeansPartition, observations: np.ndarray) -> np.ndarray:
    """The nearest centre by scikit-learn's own prediction, not the partition's code."""
    features = observations[:, list(partition.features)]
    return partition.kmeans.predict(partition.scaler.transform(features))


def test_restricted_batched_starts_lie_in_their_contexts_also_after_automatic_resets():
    venv = make_batched_vec_env("Catching-v0", N_SLOTS, seed=1, n_threads=2, env_kwargs={"max_episode_steps": 3})
    partition = build_partition(None, venv, 4, n_samples=400, seed=0)
    contexts = np.arange(N_SLOTS) // 2
    venv = restrict_to_contexts(venv, partition, contexts)
    obs = venv.reset()
    np.testing.assert_array_equal(kmeans_context(partition, obs), contexts)
    actions = np.zeros((N_SLOTS, *venv.action_space.shape))
    for step in range(9):
        obs, _, dones, _ = venv.step(actions)
        if step % 3 == 2:  # the time limit ends every slot's episode together
            assert dones.all()
            np.testing.assert_array_equal(kmeans_context(partition, obs), contexts)


class RecordingVecEnv(DummyVecEnv):
    """A DummyVecEnv that records the slots of every ``env_method("reset")`` call."""

    def __init__(self, env_fns) -> None:
        super().__init__(env_fns)
        self.reset_calls: list[list[int]] = []

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        if method_name == "reset":
            self.reset_calls.append(list(self._get_indices(indices)))
        return super().env_method(method_name, *method_args, indices=indices, **method_kwargs)


def goal_quadrant(observations: np.ndarray) -> np.ndarray:
    angle = np.arctan2(observations[:, 3], observations[:, 2])
    return ((angle + np.pi) // (np.pi / 2)).astype(int).clip(0, 3)


def point_envs(n: int, env_class=PointGoalEnv, seed: int = 4, **kwargs) -> RecordingVecEnv:
    venv = RecordingVecEnv([lambda: env_class(**kwargs) for _ in range(n)])
    venv.seed(seed)
    return venv


def test_generic_vec_env_redraws_every_wrong_slot_in_one_call_per_round():
    contexts = np.arange(N_SLOTS) % 4
    restricted = ContextRestrictedVecEnv(point_envs(N_SLOTS), FunctionPartition(BOX, 4, goal_quadrant), contexts)
    obs = restricted.reset()
    np.testing.assert_array_equal(goal_quadrant(obs), contexts)
    # the same draws one slot at a time, as the restriction made them before: the same starts
    twin = point_envs(N_SLOTS)
    expected = twin.reset()
    wrong = np.flatnonzero(goal_quadrant(expected) != contexts)
    tries = {}
    for slot in wrong:
        tries[slot] = 0
        while goal_quadrant(expected[[slot]])[0] != contexts[slot]:
            expected[slot] = twin.env_method("reset", indices=[int(slot)])[0][0]
            tries[slot] += 1
    np.testing.assert_array_equal(obs, expected)
    # round r resets exactly the slots that needed more than r - 1 redraws
    calls = restricted.venv.reset_calls
    assert len(calls) == max(tries.values())
    for r, call in enumerate(calls):
        assert call == [slot for slot in wrong if tries[slot] > r]


def test_an_unreachable_context_fails_after_max_resets_of_each_slot():
    # after each env's first reset the goal is always (1, 0): angle 0, context 2
    venv = point_envs(4, env_class=GoalFixedAfterResets, free_resets=1)
    restricted = ContextRestrictedVecEnv(venv, FunctionPartition(BOX, 4, goal_quadrant), [0, 1, 2, 3], max_resets=5)
    with pytest.raises(RuntimeError, match="in context 0 after 5 resets of slot 0"):
        restricted.reset()
    resets = venv.get_attr("n_resets")
    assert [resets[0], resets[1], resets[3]] == [6, 6, 6]  # the VecEnv's reset, then 5 redraws each
    assert resets[2] <= 2


class NaNAfterFirstReset(PointGoalEnv):
    """Its first reset is normal; every later one returns a NaN goal."""

    def __init__(self) -> None:
        super().__init__()
        self.resets = 0

    def reset(self, *, seed=None, options=None):
        obs, info = super().reset(seed=seed, options=options)
        self.resets += 1
        if self.resets > 1:
            obs[2] = np.nan
        return obs, info


def test_a_non_finite_redraw_names_the_first_wrong_slot():
    contexts = np.arange(N_SLOTS) % 4
    first = point_envs(N_SLOTS).reset()
    wrong = np.flatnonzero(goal_quadrant(first) != contexts)
    assert wrong.size  # the seed leaves some slot to redraw
    restricted = ContextRestrictedVecEnv(point_envs(N_SLOTS, NaNAfterFirstReset),
                                         FunctionPartition(BOX, 4, goal_quadrant), contexts)
    with pytest.raises(ValueError, match=rf"non-finite observation .* slot {wrong[0]}, at a rejection-sampling reset"):
        restricted.reset()


def test_a_slot_that_warned_before_stepping_is_reset_again():
    """A redraw skips the reset of a slot that has not stepped, unless MuJoCo warned in it since its reset."""
    dummy = make_vec_env("Picking-v0", n_envs=2, seed=3)
    batched = make_batched_vec_env("Picking-v0", 2, seed=3, n_threads=1)
    dummy.reset(), batched.reset()
    data = dummy.get_attr("data", indices=[0])[0]
    for venv in (dummy, batched):
        # a start MuJoCo refuses (it warns and resets the state), then a redraw without a step between
        venv.env_method("set_state", data.qpos.copy(), np.full(data.qvel.shape, 1e12), indices=[0])
        venv.env_method("reset", indices=[0])
    actions = np.zeros((2, 7))
    obs_d, _, _, infos_d = dummy.step(actions)
    obs_b, _, _, infos_b = batched.step(actions)
    assert not infos_d[0]["physics_unstable"] and not infos_b[0]["physics_unstable"]
    np.testing.assert_array_equal(obs_b, obs_d)
