"""Torch's threads: every usable CPU for DnC's updates (the env is idle then), the user's own for every rollout."""

import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_dnc import DnC
from sb3_dnc.dnc.threads import torch_threads, usable_cpus
from tests.point_env import PointGoalEnv


def test_torch_threads_sets_and_restores():
    before = th.get_num_threads()
    with torch_threads(before + 1):
        assert th.get_num_threads() == before + 1
    assert th.get_num_threads() == before
    with torch_threads(None):
        assert th.get_num_threads() == before


def test_updates_use_every_cpu_and_rollouts_the_users_threads(monkeypatch):
    model = DnC("MlpPolicy", make_vec_env(PointGoalEnv, n_envs=4, seed=0), n_steps=8, n_partition_samples=100,
                distillation_period=1, central_rl={"n_steps": 4}, policy_kwargs=dict(net_arch=[8]), seed=0)
    seen = {"updates": set(), "rollouts": set()}
    for learner in (*model.learners, model.central_step.learner):
        train, add = learner.train, learner.add_step
        monkeypatch.setattr(learner, "train", lambda *a, train=train, **k: seen["updates"].add(th.get_num_threads())
                            or train(*a, **k))
        monkeypatch.setattr(learner, "add_step", lambda *a, add=add, **k: seen["rollouts"].add(th.get_num_threads())
                            or add(*a, **k))
    user = th.get_num_threads()  # the test session's 1 (tests/conftest.py)
    model.learn(2 * model.samples_per_iteration)
    assert seen == {"updates": {usable_cpus()}, "rollouts": {user}} and th.get_num_threads() == user
    model.update_threads = 1  # e.g. a grid trial on one core
    seen["updates"].clear()
    model.learn(model.samples_per_iteration, reset_num_timesteps=False)
    assert seen["updates"] == {1}
