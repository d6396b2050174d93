"""The central policy's RL step (``central_rl``) collects whole episodes through DnC's one rollout loop: callbacks see
its steps, its episodes reach the episode statistics, a callback can stop training during them, and every recorded
episode is whole (it ends at its end, never at a cut)."""

import numpy as np
import pytest
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.env_util import make_vec_env

from sb3_dnc import DnC
from tests.point_env import PointGoalEnv

SMALL = dict(n_steps=20, n_partition_samples=200, distillation_period=1, central_rl={"n_steps": 10},
             local_kwargs=dict(n_critic_updates=1), policy_kwargs=dict(net_arch=[8]), seed=0)


class Count(BaseCallback):
    """Counts on_step calls and rollout starts; stops training at its ``stop_at``-th step."""

    def __init__(self, stop_at: int | None = None) -> None:
        super().__init__()
        self.steps, self.rollouts, self.stop_at = 0, 0, stop_at

    def _on_rollout_start(self) -> None:
        self.rollouts += 1

    def _on_step(self) -> bool:
        self.steps += 1
        return self.stop_at is None or self.steps < self.stop_at


def test_callbacks_and_episode_statistics_see_the_central_rollouts():
    model = DnC("MlpPolicy", make_vec_env(PointGoalEnv, n_envs=4, seed=0), **SMALL)
    # whole episodes of 20 steps after at least 10: 10 + 20 - 1 = 29 steps per slot (each records one episode)
    assert model.samples_per_iteration == 4 * (20 + 29)
    count = Count()
    model.learn(2 * model.samples_per_iteration, callback=count)
    # per iteration: 20 steps of the locals' rollouts and 29 of the central policy's, each a rollout of its own
    assert count.steps == 2 * 49 and count.rollouts == 2 * 2 and model.num_timesteps == 2 * 196
    # episodes of 20 steps, every slot started anew each iteration: the locals' end 4 per iteration, the central
    # policy's recorded ones 4 (its idle slots' next episodes are under way at the end)
    assert sum(len(learner.ep_info_buffer) for learner in model.learners) == 8
    assert len(model.central_step.learner.ep_info_buffer) == 8
    assert len(model.ep_info_buffer) == 16


@pytest.mark.parametrize(("least", "episodes_per_slot"), [(10, 1), (20, 1), (25, 2)])
def test_the_central_rollouts_record_whole_episodes(least, episodes_per_slot):
    model = DnC("MlpPolicy", make_vec_env(PointGoalEnv, n_envs=4, seed=0),
                **dict(SMALL, central_rl={"n_steps": least}))
    assert model.samples_per_iteration == 4 * (20 + least + 19)
    model.learn(model.samples_per_iteration)
    buffer = model.central_step.learner.rollout_buffer
    # one env's buffer: each slot's episodes in turn, every one 20 steps from its start to its end
    assert buffer.n_envs == 1 and buffer.buffer_size == 4 * episodes_per_slot * 20
    assert np.flatnonzero(buffer.episode_starts[:, 0]).tolist() == list(range(0, buffer.buffer_size, 20))
    # GAE stops at each episode's end: the last step's advantage is its reward (the cut's value in it) minus its value
    ends = np.arange(19, buffer.buffer_size, 20)
    np.testing.assert_allclose(buffer.advantages[ends, 0], buffer.rewards[ends, 0] - buffer.values[ends, 0],
                               rtol=1e-5, atol=1e-6)


def test_a_callback_stops_training_during_the_central_rollouts():
    model = DnC("MlpPolicy", make_vec_env(PointGoalEnv, n_envs=4, seed=0), **SMALL)
    count = Count(stop_at=25)  # the 5th step of the first central rollout
    model.learn(3 * model.samples_per_iteration, callback=count)
    assert count.steps == 25 and model.num_timesteps == 25 * 4
    assert model.central_step.learner._n_updates == 0  # the interrupted rollout was not trained on


class EarlyEndEnv(PointGoalEnv):
    """PointGoal whose episodes end (terminate) after a random 5 to 20 steps, drawn at every reset."""

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = super().reset(seed=seed, options=options)
        self.length = int(self.np_random.integers(5, 21))
        return obs, info

    def step(self, action):
        obs, reward, _, truncated, info = super().step(action)
        terminated = self.t >= self.length and not truncated
        return obs, reward, terminated, truncated, info


def test_episodes_of_every_length_are_recorded_whole():
    model = DnC("MlpPolicy", make_vec_env(EarlyEndEnv, n_envs=4, seed=0), **dict(SMALL, central_rl={"n_steps": 12}))
    assert model.samples_per_iteration == 4 * (20 + 12 + 19)  # the loop's length does not depend on the draws
    lengths = []
    for _ in range(3):
        episodes = model.central_step.learner.ep_info_buffer
        episodes.clear()
        model.learn(model.samples_per_iteration, reset_num_timesteps=False)
        buffer = model.central_step.learner.rollout_buffer
        starts = [*np.flatnonzero(buffer.episode_starts[:, 0]).tolist(), buffer.buffer_size]
        recorded = np.diff(starts).tolist()
        # every recorded stretch is one of the episodes the Monitor saw end during the central rollouts: none is cut
        assert sorted(recorded) == sorted(int(info["l"]) for info in episodes)
        # every slot records at least 12 steps and stops at the first end after them: 12 to 12 + 19 steps each
        assert 4 * 12 <= buffer.buffer_size <= 4 * (12 + 19)
        lengths += recorded
    assert min(lengths) >= 5 and max(lengths) <= 20 and len(set(lengths)) > 3  # whole episodes, of many lengths
