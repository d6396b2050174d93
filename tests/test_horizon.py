"""Every task's horizon option: the episode's last step is a termination, which SB3 does not bootstrap."""

import dnc_envs  # noqa: F401  (registers the tasks)
import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env

HORIZON = 7
# every registered time limit (50 to 1000 steps) lies beyond HORIZON, and zero actions end no episode of these
# tasks within it (a still arm never holds the box, Catching never ends early, the walkers do not fall that fast)
IDS = ["Picking-v0", "Lobbing-v0", "Catching-v0", "AntPosition-v0", "Stairs-v0"]


def _episode_ends(env: gym.Env, steps: int, seed: int = 0) -> list[tuple[bool, bool]]:
    """(terminated, truncated) of each of ``steps`` zero-action steps after a seeded reset."""
    env.reset(seed=seed)
    zero = np.zeros(env.action_space.shape)
    return [tuple(bool(flag) for flag in env.step(zero)[2:4]) for _ in range(steps)]


@pytest.mark.parametrize("env_id", IDS)
def test_horizon_ends_the_episode_as_a_termination(env_id):
    env = gym.make(env_id, horizon=HORIZON)
    expected = [(False, False)] * (HORIZON - 1) + [(True, False)]
    assert _episode_ends(env, HORIZON) == expected
    assert _episode_ends(env, HORIZON, seed=1) == expected  # each episode counts from its own reset
    # without the option the time limit truncates, as before
    assert _episode_ends(gym.make(env_id, max_episode_steps=HORIZON), HORIZON) == expected[:-1] + [(False, True)]
    # through SB3 with a horizon equal to the time limit: done, and no TimeLimit.truncated, so no bootstrap
    for kwargs, truncated in (({"horizon": HORIZON}, False), ({}, True)):
        venv = make_vec_env(env_id, 1, seed=0, env_kwargs={"max_episode_steps": HORIZON, **kwargs})
        venv.reset()
        for t in range(HORIZON):
            _, _, dones, infos = venv.step(np.zeros((1, *venv.action_space.shape)))
            assert dones[0] == (t == HORIZON - 1)
        assert infos[0]["TimeLimit.truncated"] is truncated


@pytest.mark.parametrize("env_id", IDS)
def test_horizon_survives_pickling(env_id):
    import pickle

    env = pickle.loads(pickle.dumps(gym.make(env_id, horizon=HORIZON).unwrapped))
    assert env.horizon == HORIZON
    assert _episode_ends(env, HORIZON)[-1] == (True, False)
