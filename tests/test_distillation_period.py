"""``distillation_period="auto"``: the constructor's default chooses R from the first run's budget, so that a user's
``DnC("MlpPolicy", env).learn(N)`` distils (and resets) at least 3 times; an explicit R is never changed."""

import warnings

import numpy as np
import pytest
import torch as th
from stable_baselines3.common.env_util import make_vec_env

from sb3_dnc import DnC, shipped
from sb3_dnc.benchmark.trial import TrialSettings, build_model
from sb3_dnc.dnc.distillation import auto_period
from sb3_dnc.dnc.policies import actor_parameters
from sb3_dnc.methods import METHODS, method_parts
from tests.point_env import PointGoalEnv

# 4 slots x 32 steps = 128 samples per iteration
SMALL = dict(n_steps=32, n_partition_samples=400, policy_kwargs=dict(net_arch=[16, 16]),
             local_kwargs=dict(n_critic_updates=1), distillation_kwargs=dict(n_epochs=2, batch_size=64))


def point_env(seed: int = 0):
    return make_vec_env(PointGoalEnv, n_envs=4, seed=seed)


@pytest.mark.parametrize("iterations, expected", [(1, 1), (2, 1), (7, 1), (19, 1), (20, 2), (25, 2), (999, 99),
                                                  (1000, 100), (5000, 100)])
def test_auto_period_is_a_tenth_of_the_iterations_between_1_and_100(iterations, expected):
    assert auto_period(iterations) == expected


@pytest.mark.parametrize("iterations", range(3, 2500, 7))
def test_auto_period_distils_at_least_three_times_under_either_first_distillation(iterations):
    period = auto_period(iterations)
    assert iterations // period >= 3  # Algorithm 1: after iterations R, 2R, ...
    assert 1 + (iterations - 1) // period >= 3  # the authors': after iterations 1, R + 1, ...


def test_the_default_distils_a_short_run_and_trains_the_central_policy():
    model = DnC("MlpPolicy", point_env(), seed=0, **SMALL)
    assert model.distillation_period == "auto" and model.resolved_distillation_period is None
    initial = [p.detach().clone() for p in actor_parameters(model.policy)]
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the default warns of no short budget
        model.learn(7 * 128)  # 7 iterations: R = 1
    assert model.resolved_distillation_period == 1 and model.n_distillations == 7
    moved = [not th.equal(a, b) for a, b in zip(initial, actor_parameters(model.policy), strict=True)]
    assert all(moved)  # every actor tensor the distillation fits (the central critic is trained by nothing here)


def test_a_run_of_30_iterations_gets_r_3():
    model = DnC("MlpPolicy", point_env(), seed=0, **SMALL)
    model.learn(30 * 128 - 5)  # SB3 runs whole iterations: ceil to 30
    assert model.resolved_distillation_period == 3 and model.n_distillations == 10


def test_an_explicit_period_is_never_changed_and_still_warns():
    model = DnC("MlpPolicy", point_env(), distillation_period=5, seed=0, **SMALL)
    assert model.resolved_distillation_period == 5
    with pytest.warns(UserWarning, match="distillation_period=5 .* reset 0 time"):
        model.learn(4 * 128)
    assert model.distillation_period == 5 and model.resolved_distillation_period == 5 and model.n_distillations == 0


def test_a_new_run_chooses_again_a_continued_run_and_a_loaded_model_keep(tmp_path):
    model = DnC("MlpPolicy", point_env(), seed=0, **SMALL)
    model.learn(10 * 128)  # R = 1
    model.learn(40 * 128, reset_num_timesteps=False)  # a continued run keeps it (40 iterations alone would give 4)
    assert model.resolved_distillation_period == 1 and model.n_distillations == 50
    model.save(tmp_path / "auto")
    loaded = DnC.load(tmp_path / "auto", env=point_env(seed=1))
    assert loaded.distillation_period == "auto" and loaded.resolved_distillation_period == 1
    loaded.learn(40 * 128)  # a loaded model's first run keeps its R
    assert loaded.resolved_distillation_period == 1 and loaded.n_distillations == 90
    loaded.learn(40 * 128)  # a new run of it chooses again: 40 iterations give 4
    assert loaded.resolved_distillation_period == 4 and loaded.n_distillations == 100


def test_the_period_is_logged(tmp_path):
    from stable_baselines3.common.logger import configure

    model = DnC("MlpPolicy", point_env(), seed=0, **SMALL)
    model.set_logger(configure(str(tmp_path), ["csv"]))
    model.learn(30 * 128)
    logged = np.genfromtxt(tmp_path / "progress.csv", delimiter=",", names=True)
    assert set(logged["distillationperiod"]) == {3.0}


def test_bad_periods_are_refused():
    for period in (0, "sometimes", 2.5):
        with pytest.raises(ValueError, match="distillation_period must be an integer >= 1 iteration or 'auto'"):
            DnC("MlpPolicy", point_env(), distillation_period=period, **SMALL)


@pytest.mark.parametrize("method", sorted(m for m in METHODS if method_parts(m)[0] is not None
                                          and method_parts(m)[0].tunes_distillation_period))
def test_every_shipped_entry_states_its_period(method):
    """The shipped files keep Appendix A's explicit R, so DnC("Picking-v0").learn() and the zoo are unchanged."""
    for task, entry in shipped.method_entries(method).items():
        assert isinstance(entry["distillation_period"], int) and entry["distillation_period"] >= 1, (method, task)


def test_the_grid_gives_its_budgets_period():
    cell = {"method": "dnc", "penalty": 0.1, "n_contexts": 4, "partition": None, "evaluate": "central",
            "partition_name": "kmeans4"}
    settings = TrialSettings.from_config({"cell": cell, "task": "Pendulum-v1", "seed": 0, "budget": "smoke"})
    model = build_model(settings, None)
    assert model.distillation_period == settings.schedule.distillation_period == model.resolved_distillation_period
    model.get_env().close()
