"""Starts screened before they are simulated: the tasks' previews, and the context restriction handing its test to
the batched VecEnv (``condition_starts``, the protocol ``ScreenedStarts``) so that rejected starts cost array
operations only.

What must hold: a preview's known entries are the simulated start's observation, exactly; a preview changes no
episode; screening draws the same episodes as plain rejection sampling; what the screening cannot judge goes to
the restriction's rounds; a lifted restriction and a partition's sampling see the whole distribution.
"""

from __future__ import annotations

import copy

import gymnasium as gym
import numpy as np
import pytest
from dnc_envs import TASKS, make_batched_vec_env
from dnc_envs.batched import BatchedVecEnv
from dnc_envs.task import Episodes, uniforms
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecMonitor

from sb3_dnc.dnc.contexts import (
    FunctionPartition,
    KMeansPartition,
    ScreenedStarts,
    build_partition,
    restrict_to_contexts,
    screened_starts,
    unrestricted,
)

N_SLOTS = 8


def batched(env_id: str, n: int = N_SLOTS, seed: int = 0, **kwargs):
    return make_batched_vec_env(env_id, n, seed=seed, n_threads=1, **kwargs)


class Unscreened(BatchedVecEnv):
    """The batched VecEnv with its screening withdrawn: no :class:`ScreenedStarts`, so a restriction of it
    falls back to plain rounds of ``env_method("reset")``."""

    condition_starts = None


def unscreened(env_id: str, n: int = N_SLOTS, seed: int = 0):
    """:func:`batched`'s VecEnv (the same episodes for the same seed) without screening."""
    venv = VecMonitor(Unscreened(gym.make(env_id, render_mode="rgb_array"), n, n_threads=1))
    venv.seed(seed)
    return venv


def test_the_batched_env_screens_starts_and_the_restriction_finds_it_below_its_wrappers():
    screened, plain = batched("Catching-v0"), unscreened("Catching-v0")
    assert isinstance(unrestricted(screened), ScreenedStarts) and not isinstance(unrestricted(plain), ScreenedStarts)
    assert screened_starts(screened) is not None and screened_starts(plain) is None
    assert screened_starts(screened).condition_starts.__func__ is BatchedVecEnv.condition_starts  # VecMonitor's venv


@pytest.mark.parametrize("env_id", list(TASKS))
def test_a_preview_is_the_simulated_start_where_it_is_known(env_id):
    venv = batched(env_id)
    venv.reset()
    raw = unrestricted(venv)
    task = raw._task
    rngs = [np.random.default_rng(seed) for seed in range(N_SLOTS)]
    draws = uniforms(rngs, task.start_draws)
    preview = task.preview(draws)
    known = np.isfinite(preview)
    features = list(venv.get_attr("context_features", indices=[0])[0])
    assert known[:, features].all()  # the context features never need the physics
    # the same numbers as the slots' next start: set each slot's generator to a twin of the one drawn from
    twins = [np.random.default_rng(seed) for seed in range(N_SLOTS)]
    raw._rngs[:] = twins
    observations = np.stack([obs for obs, _ in venv.env_method("reset")])
    np.testing.assert_array_equal(preview[known], observations[known])


@pytest.mark.parametrize("env_id", ["AntPosition-v0", "Stairs-v0", "Lobbing-v0"])
def test_a_preview_changes_no_episode(env_id):
    venv = batched(env_id)
    obs = venv.reset()
    raw = unrestricted(venv)
    attributes = raw._task.episode_attributes
    before = {name: np.array(venv.get_attr(name)) for name in attributes}
    fields = {name: raw._sim.batch.expand(name).copy() for name in ("geom_pos", "geom_size")}
    raw._task.preview(uniforms([np.random.default_rng(9)] * N_SLOTS, raw._task.start_draws))
    for name, values in before.items():
        np.testing.assert_array_equal(np.array(venv.get_attr(name)), values)
    for name, values in fields.items():
        np.testing.assert_array_equal(raw._sim.batch.expand(name), values)
    np.testing.assert_array_equal(raw._episodes.observe(), obs)  # Lobbing's goal offset is observed


def restricted_pair(env_id: str, n: int = 16):
    """The same restricted VecEnv twice, screened and not (:class:`Unscreened`), with one partition."""
    screened, plain = batched(env_id, n, seed=3), unscreened(env_id, n, seed=3)
    partition = build_partition(None, screened, 4, n_samples=800, seed=0)
    contexts = np.arange(n) // (n // 4)
    return (restrict_to_contexts(screened, partition, contexts), restrict_to_contexts(plain, partition, contexts),
            partition, contexts)


@pytest.mark.parametrize("env_id", ["AntPosition-v0", "Stairs-v0", "Picking-v0"])
def test_screening_draws_the_episodes_of_plain_rejection_sampling(env_id):
    screened, plain, partition, contexts = restricted_pair(env_id)
    calls, plain_calls = [], []
    method, plain_method = unrestricted(screened).env_method, unrestricted(plain).env_method
    unrestricted(screened).env_method = lambda *a, **k: calls.append(a[0]) or method(*a, **k)
    unrestricted(plain).env_method = lambda *a, **k: plain_calls.append(a[0]) or plain_method(*a, **k)
    actions = np.zeros((screened.num_envs, *screened.action_space.shape))
    for _ in range(4):
        a, b = screened.reset(), plain.reset()
        np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(partition(a), contexts)
        np.testing.assert_array_equal(screened.step(actions)[0], plain.step(actions)[0])
    assert calls == []  # every rejected start was screened out before it was simulated
    assert plain_calls and set(plain_calls) == {"reset"}  # the unscreened twin's rounds simulated them


def test_screening_with_the_time_feature_sees_a_start_time_of_one():
    venv = batched("Catching-v0", time_feature=True)
    raw = unrestricted(venv)
    seen = []

    def condition(slots, previews):
        seen.append(previews.copy())
        return np.ones(len(slots), dtype=bool)

    raw.condition_starts(condition)
    obs = venv.reset()
    (previews,) = seen
    assert previews.shape == obs.shape
    np.testing.assert_array_equal(previews[:, -1], 1.0)
    np.testing.assert_array_equal(previews[:, :-1], obs[:, :-1])  # Catching's observation is all state


def test_a_slot_draws_at_most_max_draws_candidates_and_keeps_the_last():
    venv = batched("AntPosition-v0", 2)
    venv.reset()
    raw = unrestricted(venv)
    twins = [copy.deepcopy(rng) for rng in raw._rngs]
    judged = []

    def reject_all(slots, previews):
        judged.append(len(slots))
        return np.zeros(len(slots), dtype=bool)

    raw.condition_starts(reject_all, max_draws=5)
    venv.reset()
    assert judged == [2, 2, 2, 2, 2]  # the first draw and 4 more; the fifth is judged and taken regardless
    size = raw._task.start_draws
    for slot, twin in enumerate(twins):
        for _ in range(4):
            twin.random(size)  # the four rejected candidates
        last = twin.random(size)
        goal = 5.0 * np.array([np.cos(2 * np.pi * last[0]), np.sin(2 * np.pi * last[0])])
        np.testing.assert_allclose(venv.get_attr("goal", indices=[slot])[0], goal, rtol=1e-12)
    with pytest.raises(ValueError, match="max_draws must be >= 1"):
        raw.condition_starts(reject_all, max_draws=0)


def test_what_the_screening_cannot_judge_goes_to_the_rounds():
    # k-means on the whole observation: the ant's preview leaves most entries unknown, so nothing is judged
    venv = batched("AntPosition-v0", 8, seed=5)
    partition = build_partition(None, venv, 2, context_features=None, n_samples=200, seed=0)
    contexts = np.arange(8) // 4
    venv = restrict_to_contexts(venv, partition, contexts)
    raw = unrestricted(venv)
    calls = []
    method = raw.env_method
    raw.env_method = lambda *a, **k: calls.append(a[0]) or method(*a, **k)
    for _ in range(3):
        np.testing.assert_array_equal(partition(venv.reset()), contexts)
    assert calls and set(calls) == {"reset"}  # the rounds redrew the wrong starts


def test_a_lifted_restriction_and_a_partitions_sample_see_every_context():
    screened, _, partition, contexts = restricted_pair("AntPosition-v0", n=32)
    restriction = screened
    while not hasattr(restriction, "lifted"):
        restriction = restriction.venv
    with restriction.lifted():
        started = partition(screened.reset())
    assert (started != contexts).sum() > 8  # about 3/4 of 32 slots start outside their own context
    np.testing.assert_array_equal(partition(screened.reset()), contexts)
    # every slot tied to context 0: a screened sample would hold context 0 only
    restrict_to_contexts(screened, partition, np.zeros(32, dtype=int))
    refit = build_partition(None, screened, 4, n_samples=800, seed=0)
    np.testing.assert_allclose(refit.weights, 0.25, atol=0.06)


def test_assign_known_judges_only_rows_with_known_features():
    space = spaces.Box(-10.0, 10.0, (3,))
    points = np.array([[0.0, 0.0, 5.0], [0.1, 0.0, -5.0], [4.0, 4.0, 5.0], [4.1, 4.0, -5.0]])
    partition = KMeansPartition(space, 2, features=[0, 1], seed=0).fit(points)
    rows = np.array([[0.0, 0.1, np.nan], [np.nan, 4.0, 1.0], [4.0, 3.9, 0.0]])
    ids = partition.assign_known(rows)
    assert ids[1] == -1  # its feature 0 is unknown
    assert ids[0] == partition(points[:1])[0] and ids[2] == partition(points[2:3])[0] and ids[0] != ids[2]
    user = FunctionPartition(space, 2, lambda obs: (obs[:, 0] > 2).astype(int))
    np.testing.assert_array_equal(user.assign_known(points), -1)  # a user's function is never judged


def test_episodes_refuse_a_bound_below_one():
    venv = batched("Catching-v0", 2)
    episodes = unrestricted(venv)._episodes
    assert isinstance(episodes, Episodes)
    with pytest.raises(ValueError, match="max_draws must be >= 1"):
        episodes.condition_starts(None, 0)
