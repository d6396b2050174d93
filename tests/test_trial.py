"""The grid's trials: what each method is given, and how fresh the evaluated central policy is."""

from __future__ import annotations

import copy

import pytest
import torch as th
from sb3_contrib import TRPO

from sb3_dnc.benchmark.trial import (
    TrialClock,
    TrialSettings,
    build_model,
    evaluation_points,
    model_iterations,
    save_checkpoint,
    start_trial,
)
from sb3_dnc.dnc.penalty import action_distribution, kl_per_state
from sb3_dnc.dnc.policies import actor_parameters

TASK = "Pendulum-v1"  # |A| = 1
N_ACTION_DIMS = {"Pendulum-v1": 1, "Swimmer-v5": 2}


def settings(method: str, task: str = TASK) -> TrialSettings:
    cell = {"method": method, "penalty": 0.1, "n_contexts": 4, "partition": None, "evaluate": "central",
            "partition_name": "kmeans4"}
    return TrialSettings.from_config({"cell": cell, "task": task, "seed": 0, "budget": "smoke"})


def kl_of_locals_to(model, central) -> float:
    """Mean over contexts of E_{D_i} KL(pi_i || central) on each context's states of the last iteration."""
    total = 0.0
    with th.no_grad():
        for learner, local in zip(model.learners, model.local_policies):
            states = th.as_tensor(learner.rollout_buffer.observations).reshape(-1, *model.observation_space.shape)
            total += kl_per_state(action_distribution(local, states), action_distribution(central, states)).mean()
    return float(total) / model.n_contexts


@pytest.mark.parametrize("method", ["dnc", "centralized_dnc", "unconstrained_dnc"])
def test_the_evaluated_central_policy_is_distilled_from_the_current_locals(method):
    trial = settings(method)
    schedule = trial.schedule
    model = build_model(trial, None)
    assert schedule.distillation_period > 1 and schedule.iterations > schedule.distillation_period
    for iteration in range(1, schedule.iterations + 1):  # every iteration is a possible evaluation point
        before = copy.deepcopy(model.policy)
        model.learn(schedule.samples_per_iteration, reset_num_timesteps=False)
        assert model_iterations(model, trial) == iteration
        # the central policy was trained in this iteration, towards the local policies as this iteration left them
        assert any(not th.equal(a, b) for a, b in zip(actor_parameters(before), actor_parameters(model.policy)))
        assert kl_of_locals_to(model, model.policy) < kl_of_locals_to(model, before), iteration
    assert evaluation_points(schedule)[-1] == schedule.iterations


@pytest.mark.parametrize("task", ["Pendulum-v1", "Swimmer-v5"])
def test_every_method_takes_the_papers_step(task, tmp_path):
    trial = settings("trpo", task)
    trpo = build_model(trial, None)
    assert isinstance(trpo, TRPO)  # sb3-contrib's TRPO, given the paper's D_KL in its per-dimension convention
    assert trpo.target_kl == trial.schedule.target_kl  # one meaning of target_kl: the paper's D_KL
    assert trpo.per_dim_target_kl == pytest.approx(trial.schedule.target_kl / N_ACTION_DIMS[task])
    trpo.save(tmp_path / "trpo")
    loaded = type(trpo).load(tmp_path / "trpo", env=trpo.get_env())  # the saved value, not converted again
    assert loaded.target_kl == trpo.target_kl
    dnc = build_model(settings("dnc", task), None)
    assert dnc.local_kwargs["target_kl"] == trial.schedule.target_kl  # the learners bound the summed KL themselves
    assert all(learner.target_kl == trial.schedule.target_kl for learner in dnc.learners)
    assert dnc.central_schedule.between_distillations == "authors"
    assert dnc.critic_fit.concurrent is False  # one core per trial


def test_a_trial_continued_from_its_checkpoint_starts_from_its_model_and_clock(tmp_path):
    trial = settings("trpo")
    model = build_model(trial, None)
    model.learn(trial.schedule.samples_per_iteration)
    save_checkpoint(model, str(tmp_path))
    TrialClock.save({"wall_time_s": 1000.0, "cpu_time_s": 400.0}, str(tmp_path))
    continued, clock = start_trial(trial, str(tmp_path), None)
    assert continued.num_timesteps == trial.schedule.samples_per_iteration
    assert all(th.equal(a, b) for a, b in zip(model.policy.parameters(), continued.policy.parameters()))
    reading = clock.reading()
    assert 1000.0 <= reading["wall_time_s"] < 1100.0 and reading["cpu_time_s"] >= 400.0
    new, new_clock = start_trial(trial, None, None)  # a new trial: no samples, its clock from 0
    assert new.num_timesteps == 0 and new_clock.reading()["wall_time_s"] < 100.0


def test_a_trpo_model_saved_with_the_per_dimension_step_loads_as_the_papers(tmp_path):
    # before target_kl had one meaning, PaperTRPO kept sb3-contrib's per-dimension value and no convention
    trpo = build_model(settings("trpo", "Swimmer-v5"), None)
    d_kl = trpo.target_kl
    trpo.target_kl = d_kl / N_ACTION_DIMS["Swimmer-v5"]
    del trpo.target_kl_convention
    trpo.save(tmp_path / "old")
    loaded = type(trpo).load(tmp_path / "old", env=trpo.get_env())
    assert loaded.target_kl == pytest.approx(d_kl) and loaded.target_kl_convention == "paper"


def test_the_trpo_baseline_steps_within_its_per_dimension_bound():
    trial = settings("trpo", "Swimmer-v5")  # |A| = 2
    trpo = build_model(trial, None)
    trpo.learn(trial.schedule.samples_per_iteration)
    # sb3-contrib logs its own (per-dimension) KL of the accepted step; the model's target_kl is back to D_KL after
    assert 0 < trpo.logger.name_to_value["train/kl_divergence_loss"] <= trpo.per_dim_target_kl
    assert trpo.target_kl == trial.schedule.target_kl


def test_a_dnc_trial_evaluates_its_local_ensemble_on_the_same_episodes():
    from sb3_dnc.benchmark.trial import evaluate, make_eval_env
    from sb3_dnc.dnc.distillation import reset_actor

    trial = settings("dnc")
    model = build_model(trial, None)
    model.learn(trial.schedule.samples_per_iteration)
    eval_env = make_eval_env(trial)
    apart = evaluate(model, eval_env, trial)
    assert apart["pairwise_kl"] > 0 and apart["ensemble_to_central_kl"] > 0  # one update moved the locals apart
    # every local set to the central policy: the ensemble is the central policy, on the same episodes
    for local in model.local_policies:
        reset_actor(local, model.policy, log_std=True)
    same = evaluate(model, eval_env, trial)
    # (with sampled actions the ensemble draws context by context, so its noise differs from the central policy's)
    assert same["eval_ensemble_return"] == pytest.approx(same["eval_return"], abs=1e-9)
    assert same["pairwise_kl"] == pytest.approx(0.0, abs=1e-9)
    assert same["ensemble_to_central_kl"] == pytest.approx(0.0, abs=1e-9)
    assert same["central_std"] == pytest.approx(same["local_std"]) == pytest.approx(
        float(th.exp(model.policy.log_std).mean()))
    assert "eval_ensemble_return" not in evaluate(build_model(settings("trpo"), None), eval_env, settings("trpo"))
