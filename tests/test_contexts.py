"""Context partitions and the restriction of VecEnv slots to their contexts."""

import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.env_util import make_vec_env

from sb3_dnc.dnc.contexts import (
    ContextRestrictedVecEnv,
    FunctionPartition,
    GridPartition,
    KMeansPartition,
    restrict_to_contexts,
    sample_initial_observations,
)
from tests.point_env import PointGoalEnv

BOX = spaces.Box(-3, 3, (4,))


def goal_angle_quadrant(observations):
    """Context = quadrant of the goal angle, computed independently of any partition code."""
    angle = np.arctan2(observations[:, 3], observations[:, 2])
    return ((angle + np.pi) // (np.pi / 2)).astype(int).clip(0, 3)


def test_kmeans_partition_is_reproducible_under_a_seed():
    venv = make_vec_env(PointGoalEnv, n_envs=2, seed=3)
    samples = sample_initial_observations(venv, 2000)
    first = KMeansPartition(BOX, 4, features=[2, 3], seed=7).fit(samples)
    second = KMeansPartition(BOX, 4, features=[2, 3], seed=7).fit(samples)
    np.testing.assert_array_equal(first.centers, second.centers)
    np.testing.assert_array_equal(first(samples), second(samples))


def test_kmeans_assigns_each_state_to_its_nearest_centre():
    rng = np.random.default_rng(0)
    samples = rng.uniform(-1, 1, (3000, 4))
    partition = KMeansPartition(BOX, 4, features=[2, 3], seed=0).fit(samples)
    # nearest centre in the standardized feature space, by hand
    features = samples[:, 2:]
    scaled = (features - features.mean(0)) / features.std(0)
    centres = (partition.centers - features.mean(0)) / features.std(0)
    nearest = np.argmin(((scaled[:, None, :] - centres[None]) ** 2).sum(-1), axis=1)
    np.testing.assert_array_equal(partition(samples), nearest)
    np.testing.assert_allclose(partition.weights, np.bincount(nearest, minlength=4) / len(samples))


def test_grid_partition_splits_along_the_axes():
    grid = GridPartition(BOX, [(2, 0.0), (3, 0.5)])
    obs = np.array([[0, 0, -1, 0], [0, 0, 1, 0], [0, 0, -1, 1], [0, 0, 1, 1]], dtype=float)
    np.testing.assert_array_equal(grid(obs), [0, 1, 2, 3])
    assert grid.n_contexts == 4


def test_dict_observations_cluster_on_chosen_keys():
    space = spaces.Dict({"observation": spaces.Box(-3, 3, (2,)), "desired_goal": spaces.Box(-3, 3, (2,))})
    venv = make_vec_env(PointGoalEnv, n_envs=2, seed=0, env_kwargs=dict(dict_observations=True))
    samples = sample_initial_observations(venv, 1000)
    partition = KMeansPartition(space, 4, features=["desired_goal"], seed=0).fit(samples)
    ids = partition(samples)
    assert set(ids) == {0, 1, 2, 3}
    # the position is always the origin: clustering on the goal must give compact angular sectors
    angles = np.arctan2(samples["desired_goal"][:, 1], samples["desired_goal"][:, 0])
    for context in range(4):
        members = angles[ids == context]
        spread = np.abs(np.angle(np.exp(1j * (members - np.angle(np.exp(1j * members).mean())))))
        assert spread.max() < np.pi / 2 + 0.2


def test_every_episode_of_a_slot_starts_in_its_context():
    venv = make_vec_env(PointGoalEnv, n_envs=8, seed=1, env_kwargs=dict(horizon=3))
    partition = FunctionPartition(BOX, 4, goal_angle_quadrant)
    slots = np.repeat(np.arange(4), 2)
    restricted = restrict_to_contexts(venv, partition, slots)
    obs = restricted.reset()
    starts = [obs]
    for _ in range(30):
        obs, _, dones, _ = restricted.step(np.zeros((8, 2), dtype=np.float32))
        assert dones.all() or not dones.any()
        if dones.all():
            starts.append(obs)
    assert len(starts) == 11
    for start in starts:
        np.testing.assert_array_equal(goal_angle_quadrant(start), slots)


def test_restriction_is_inserted_below_vec_normalize():
    from stable_baselines3.common.vec_env import VecNormalize

    normalized = VecNormalize(make_vec_env(PointGoalEnv, n_envs=4, seed=0))
    restricted = restrict_to_contexts(normalized, FunctionPartition(BOX, 4, goal_angle_quadrant), range(4))
    assert restricted is normalized and isinstance(normalized.venv, ContextRestrictedVecEnv)
    restricted.reset()
    np.testing.assert_array_equal(goal_angle_quadrant(normalized.get_original_obs()), np.arange(4))
    # restricting again updates the existing wrapper instead of stacking a second one
    restrict_to_contexts(normalized, FunctionPartition(BOX, 4, goal_angle_quadrant), [3, 2, 1, 0])
    assert not isinstance(normalized.venv.venv, ContextRestrictedVecEnv)


def test_unreachable_context_gives_a_clear_error():
    venv = make_vec_env(PointGoalEnv, n_envs=2, seed=0)
    partition = FunctionPartition(BOX, 2, lambda obs: np.zeros(len(obs), dtype=int))
    with pytest.raises(ValueError, match=r"Context\(s\) \[1\]"):
        partition.fit(sample_initial_observations(venv, 200))
    restricted = ContextRestrictedVecEnv(venv, partition, [0, 1], max_resets=20)
    with pytest.raises(RuntimeError, match="context 1 after 20 resets"):
        restricted.reset()


def test_more_contexts_than_distinct_initial_states_is_rejected():
    samples = np.tile(np.array([[0.0, 0.0, 1.0, 0.0]]), (100, 1))
    with pytest.raises(ValueError, match="distinct initial states"):
        KMeansPartition(BOX, 2, seed=0).fit(samples)


def test_bad_feature_indices_are_rejected():
    with pytest.raises(ValueError, match="out of range"):
        KMeansPartition(BOX, 2, features=[7]).fit(np.random.default_rng(0).normal(size=(50, 4)))
