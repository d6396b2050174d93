"""The paper and authors configurations in the grid: what each trial is given, its samples, the TRPO step-size
sweep, the evaluation with sampled actions and the report's selection over penalties and step sizes."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch as th

from sb3_dnc.benchmark.grid import GridSpec, cells, param_space
from sb3_dnc.benchmark.report import summarize, table
from sb3_dnc.benchmark.trial import (
    TrialSettings,
    build_model,
    evaluate,
    make_eval_env,
    model_iterations,
    samples_per_iteration,
)
from sb3_dnc.configurations import get_configuration
from sb3_dnc.dnc.local_learner import constructor_parameters, get_local_learner
from sb3_dnc.dnc.penalty import KLOnOthersPenalty
from sb3_dnc.dnc.variants import get_variant
from sb3_dnc.methods import METHODS, is_dnc

TASK = "Pendulum-v1"


def settings(method: str, configuration: str = "paper", step_size: float | None = None) -> TrialSettings:
    cell = {"method": method, "penalty": 0.1, "n_contexts": 4, "partition": None, "evaluate": "central",
            "partition_name": "kmeans4", "step_size": step_size}
    return TrialSettings.from_config({"cell": cell, "task": TASK, "seed": 0, "budget": "smoke",
                                      "configuration": configuration})


def test_authors_configuration_gives_dnc_the_authors_options_and_every_policy_the_std_floor():
    dnc = build_model(settings("dnc", "authors"), None)
    assert dnc.central_rl and dnc.central_schedule.first_distillation == "authors" and dnc.penalty_form == "authors"
    assert dnc.central_schedule.between_distillations == "authors" and dnc.policy.min_std == 0.01
    assert all(learner.kl_direction == "old_new" for learner in [*dnc.learners, dnc.central_step.learner])
    dnc_ppo = build_model(settings("dnc_ppo", "authors"), None)  # PPO learners have no trust region
    assert dnc_ppo.central_rl and not {"kl_direction", "cg_max_steps", "line_search_max_iter"} & set(dnc_ppo.local_kwargs)
    assert all(local.min_std == 0.01 for local in dnc.local_policies)
    centralized = build_model(settings("centralized_dnc", "authors"), None)
    assert centralized.central_rl and centralized.penalty_form == "paper"  # the form is the pairwise penalty's
    trpo = build_model(settings("trpo", "authors"), None)
    assert trpo.policy.min_std == 0.01
    # rllab's TRPO and GAE, no VecNormalize, for DnC's learners and the baseline alike
    for learner in (trpo, dnc.learners[0], dnc.central_step.learner):
        assert (learner.cg_max_steps, learner.line_search_max_iter, learner.gae_lambda) == (10, 15, 1.0)
    assert trpo.get_vec_normalize_env() is None and dnc.get_vec_normalize_env() is None
    paper = build_model(settings("dnc"), None)
    assert not paper.central_rl and paper.central_schedule.first_distillation == "paper"
    assert paper.policy.min_std is None
    assert paper.get_vec_normalize_env() is not None and paper.learners[0].gae_lambda == 0.95


def test_authors_configuration_gives_picking_the_pick_scripts_discount():
    authors = get_configuration("authors")
    assert authors.method_options("dnc", "Picking-v0")["gamma"] == 1.0
    assert authors.method_options("trpo", "Picking-v0")["gamma"] == 1.0
    assert "gamma" not in authors.method_options("trpo", "Lobbing-v0")


def test_a_central_rl_trial_counts_the_central_samples_in_its_iterations():
    trial = settings("dnc", "authors")
    budget = trial.schedule.samples_per_iteration  # smoke: 4 x 64
    # 4 contexts x 64 steps, then the central policy's whole episodes on 4 slots: 64 // 4 steps each, and up to
    # 50 - 1 more to the end of the smoke budget's 50-step episode under way
    assert samples_per_iteration(trial) == budget + 4 * (64 // 4 + 49) == 516
    assert trial.total_samples == trial.schedule.iterations * 516
    assert samples_per_iteration(settings("dnc")) == samples_per_iteration(settings("trpo", "authors")) == budget
    model = build_model(trial, None)
    assert model.samples_per_iteration == 516
    model.learn(2 * samples_per_iteration(trial))
    assert model.num_timesteps == 2 * 516 and model_iterations(model, trial) == 2 == model._n_updates


def test_step_sizes_sweep_the_trpo_baseline_only():
    spec = GridSpec(tasks=[TASK], methods=["trpo", "dnc"], penalties=[0.1], seeds=[0], step_sizes=[0.005, 0.02],
                    configuration="authors")
    grid = cells(spec)
    assert sorted((c["method"], c["step_size"]) for c in grid) == [("dnc", None), ("trpo", 0.005), ("trpo", 0.02)]
    assert param_space(spec, "store", 60)["configuration"] == "authors"
    trial = settings("trpo", step_size=0.005)
    assert trial.schedule.target_kl == 0.005
    assert build_model(trial, None).target_kl == pytest.approx(0.005)  # Pendulum: |A| = 1


@pytest.mark.parametrize("bad, message", [(dict(configuration="rllab"), "Unknown configuration 'rllab'"),
                                          (dict(step_sizes=[0.01, -1.0]), "step sizes must be positive")])
def test_bad_grid_options_are_refused(bad, message):
    with pytest.raises(ValueError, match=message):
        GridSpec(tasks=[TASK], **bad).validate()


def test_the_sampled_actions_evaluation_is_reproducible_and_leaves_trainings_stream_alone():
    trial = settings("trpo")
    model = build_model(trial, None)
    eval_env = make_eval_env(trial)
    th.manual_seed(123)
    first = evaluate(model, eval_env, trial)
    after_evaluation = th.rand(1)
    second = evaluate(model, eval_env, trial)
    returns = ("eval_return", "eval_return_std", "eval_return_stochastic", "eval_return_stochastic_std")
    assert [first[key] for key in returns] == [second[key] for key in returns]  # same episodes, same samples
    th.manual_seed(123)
    assert th.equal(th.rand(1), after_evaluation)  # the global stream is where it was without the evaluation
    assert first["eval_return_stochastic"] != first["eval_return"]


def test_authors_configuration_names_only_options_that_exist():
    authors = get_configuration("authors")
    assert authors.method_options("dnc", "")["penalty_form"] == "authors"
    assert "central_rl" not in authors.method_options("dnc_no_distillation", "")  # its central is never trained
    assert get_variant("dnc").penalty_class("authors") is KLOnOthersPenalty
    # the learner's options reach DnC's TRPO learners in local_kwargs, the baseline as its own arguments
    dnc = authors.method_options("dnc", "")
    assert dnc["local_kwargs"] == dict(cg_max_steps=10, line_search_max_iter=15, kl_direction="old_new")
    assert dnc["distillation_kwargs"] == dict(first_distillation="authors", between_distillations="authors")
    trpo = authors.method_options("trpo", "")
    assert (trpo["cg_max_steps"], trpo["line_search_max_iter"]) == (10, 15) and "kl_direction" not in trpo
    assert "local_kwargs" not in authors.method_options("dnc_ppo", "")  # PPO learners take none of TRPO's
    for method in METHODS:  # every option is a constructor argument, and every learner option the learner's
        options = authors.method_options(method, "Picking-v0")
        assert set(options) <= constructor_parameters(METHODS[method]), method
        if is_dnc(method):
            learner = get_local_learner(METHODS[method].default_local_learner)
            assert set(options.get("local_kwargs", {})) <= constructor_parameters(learner), method


def trials_frame(rows: list[tuple[str, float, float | None, float, float]]) -> pd.DataFrame:
    """Finished trials (method, penalty, step size, final stochastic return, seed) of one task."""
    records = []
    for method, penalty, step_size, value, seed in rows:
        label = {"trpo": "TRPO", "dnc": "DnC"}[method]
        records.append(dict(task=TASK, label=label, configuration="paper", method=method, partition_name="kmeans4",
                            evaluate="central", penalty=penalty, step_size=np.nan if step_size is None else step_size,
                            seed=seed, status="TERMINATED", final_return=value - 100,
                            final_return_stochastic=value, final_success_rate=np.nan, final_metric=np.nan))
    return pd.DataFrame(records)


def test_the_report_selects_the_best_penalty_and_step_size_on_the_sampled_actions_return():
    trials = trials_frame([
        ("trpo", 0.0, 0.005, 10.0, 0), ("trpo", 0.0, 0.005, 14.0, 1),   # mean 12
        ("trpo", 0.0, 0.02, 20.0, 0), ("trpo", 0.0, 0.02, 16.0, 1),     # mean 18: selected
        ("dnc", 0.01, None, 30.0, 0), ("dnc", 0.01, None, 20.0, 1),     # mean 25: selected
        ("dnc", 0.1, None, 21.0, 0), ("dnc", 0.1, None, 23.0, 1),       # mean 22
    ])
    summary = summarize(trials)
    best = summary[summary["best"]].set_index("label")
    assert best.loc["TRPO", "step_size"] == 0.02 and best.loc["DnC", "penalty"] == 0.01
    rows = [("TRPO", "TRPO"), ("DnC", "DnC")]
    assert "D_KL 0.02" in table(summary, rows, [TASK], "penalty")
    shown = table(summary, rows, [TASK], "final_return_stochastic")
    assert f"18.0 ± {np.std([20.0, 16.0], ddof=1):.2f}" in shown and "25.0 ± 7.07" in shown


@pytest.mark.parametrize("configuration, truncated", [("paper", True), ("authors", False)])
def test_authors_configuration_ends_the_project_tasks_at_their_horizon(configuration, truncated):
    from sb3_dnc.benchmark.trial import make_env

    trial = TrialSettings.from_config({"cell": {
        "method": "trpo", "penalty": 0.0, "n_contexts": 1, "partition": None, "evaluate": "central",
        "partition_name": "none"}, "task": "Catching-v0", "seed": 0, "budget": "smoke",
        "configuration": configuration})
    env = make_env(trial.spec, 2, 0, trial.schedule, trial.options)  # smoke: 50-step episodes
    env.reset()
    ends = []
    for step in range(1, 51):
        _, _, dones, infos = env.step(np.zeros((2, *env.action_space.shape)))
        ends += [(step, info.get("TimeLimit.truncated", False)) for done, info in zip(dones, infos) if done]
    env.close()
    at_limit = [flag for step, flag in ends if step == 50]
    assert at_limit and all(flag is truncated for flag in at_limit)


@pytest.mark.parametrize("method", ["dnc", "trpo"])
def test_authors_hyperparameter_files_are_the_paper_files_under_the_authors_configuration(method):
    from importlib import resources

    import dnc_envs  # noqa: F401  (registers the tasks)
    import gymnasium as gym
    import yaml

    from sb3_dnc.configurations import hyperparameter_entry
    from sb3_dnc.shipped import hyperparams_file
    from sb3_dnc.train import unknown_hyperparameters

    paper = yaml.safe_load(hyperparams_file(method).read_text())
    authors = yaml.safe_load((resources.files("sb3_dnc") / "hyperparams" / "authors" / f"{method}.yml").read_text())
    assert list(authors) == list(paper)
    configuration = get_configuration("authors")
    for task, entry in paper.items():
        steps = None if task == "default" else gym.spec(task).max_episode_steps
        assert authors[task] == hyperparameter_entry(configuration, method, entry, None if task == "default" else task,
                                                     steps), task
        assert unknown_hyperparameters(method, authors[task]) == [], task
        if task != "default":
            assert authors[task]["env_kwargs"] == {"horizon": steps} and authors[task]["normalize"] is False
            gym.make(task, **authors[task]["env_kwargs"]).close()  # the task takes the option
    if method == "dnc":  # the paper's iterations: per slot, one context's batch (n_steps // 4) and the rest of the
        # episode under way (T - 1 = 49 steps on Picking), whole episodes of the central policy, more per iteration
        picking = authors["Picking-v0"]
        assert picking["n_timesteps"] == 1000 * 8 * (15_000 + 3_750 + 49) and picking["penalty"] == pytest.approx(0.0375)


def test_the_report_can_select_on_the_mean_actions_return():
    # final_return (mean actions) is final_return_stochastic - 100 per trial, except DnC at 0.1, made the best
    trials = trials_frame([
        ("dnc", 0.01, None, 30.0, 0), ("dnc", 0.01, None, 20.0, 1),     # sampled mean 25: best on sampled
        ("dnc", 0.1, None, 21.0, 0), ("dnc", 0.1, None, 23.0, 1),       # sampled mean 22
    ])
    trials.loc[trials["penalty"] == 0.1, "final_return"] = [50.0, 52.0]  # mean actions: 51 against -75
    sampled = summarize(trials)
    assert sampled[sampled["best"]]["penalty"].tolist() == [0.01]
    mean = summarize(trials, select_on="mean")
    assert mean[mean["best"]]["penalty"].tolist() == [0.1] and mean.attrs["selection"] == "final_return"
    with pytest.raises(ValueError, match=r"Unknown select_on 'median'; expected one of \['sampled', 'mean'\]"):
        summarize(trials, select_on="median")


def test_the_authors_options_one_at_a_time():
    """Each single-option configuration is the paper's with one field of the authors'; together they are the authors'."""
    from dataclasses import fields, replace

    from sb3_dnc.configurations import CONFIGURATIONS

    paper, authors = CONFIGURATIONS["paper"], CONFIGURATIONS["authors"]
    singles = {name: c for name, c in CONFIGURATIONS.items() if name.startswith("authors_")}
    names = [f.name for f in fields(paper) if f.name != "name"]
    differing = [n for n in names if getattr(paper, n) != getattr(authors, n)]
    assert sorted(singles) == sorted(f"authors_{n}" for n in differing) and len(differing) >= 8
    combined = paper
    for name, single in singles.items():
        changed = [n for n in names if getattr(single, n) != getattr(paper, n)]
        assert changed == [name.removeprefix("authors_")]
        combined = replace(combined, **{changed[0]: getattr(single, changed[0])})
    assert replace(combined, name="authors") == authors


def test_the_authors_configuration_gives_the_critics_the_time_left():
    """rllab's baseline saw the time step; under `authors` the tasks' observations carry the remaining time."""
    from sb3_dnc.benchmark.trial import TrialSettings, make_eval_env, make_train_env

    cell = {"method": "dnc", "penalty": 0.1, "n_contexts": 4, "partition": None, "evaluate": "central",
            "partition_name": "kmeans4"}
    sizes = {}
    for name in ("paper", "authors"):
        settings = TrialSettings.from_config({"cell": cell, "task": "Catching-v0", "seed": 0, "budget": "smoke",
                                              "configuration": name})
        train, evaluation = make_train_env(settings), make_eval_env(settings)
        sizes[name] = (train.observation_space.shape[0], evaluation.observation_space.shape[0])
        first = train.reset()
        if name == "authors":  # the feature is 1 at the start and falls by 1 / the time limit per step
            assert np.allclose(first[:, -1], 1.0)
            after = train.step(np.zeros((train.num_envs, *train.action_space.shape), np.float32))[0]
            limit = 50  # the smoke budget's episode cap
            assert np.allclose(after[:, -1], 1.0 - 1.0 / limit)
        train.close()
        evaluation.close()
    assert sizes["authors"] == (sizes["paper"][0] + 1, sizes["paper"][1] + 1)
