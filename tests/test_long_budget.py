"""The long budget of the long runs: millions of samples, at least 10 distillations, an evaluation at least every 5%
of the budget, and the same PPO settings for PPO and DnC-PPO."""

import pytest

from sb3_dnc.benchmark.__main__ import budget_overrides, parse_budget_settings, parse_learner_settings
from sb3_dnc.benchmark.budgets import LONG, get_budget
from sb3_dnc.benchmark.trial import TrialSettings, build_model


def test_antpositions_long_budget_meets_the_issues_numbers():
    budget = get_budget("long", "AntPosition-v0")
    assert budget.total_samples == 4 * 1024 * 1250 >= 5_000_000
    assert budget.iterations // budget.distillation_period >= 10
    assert budget.eval_every <= 0.05 * budget.iterations


def settings(method: str, overrides: dict | None = None) -> TrialSettings:
    cell = {"method": method, "penalty": 0.1, "n_contexts": 4, "partition": None, "evaluate": "central",
            "partition_name": "kmeans4"}
    return TrialSettings.from_config({"cell": cell, "task": "AntPosition-v0", "seed": 0, "budget": "long",
                                      "overrides": overrides or {}})


def test_ppo_and_dnc_ppo_get_the_same_stated_settings():
    ppo, dnc_ppo = build_model(settings("ppo"), None), build_model(settings("dnc_ppo"), None)
    stated = LONG["AntPosition-v0"].learner_settings["ppo"]
    for model in (ppo, *dnc_ppo.learners):
        assert (model.n_epochs, model.batch_size, model.gae_lambda) == (stated["n_epochs"], stated["batch_size"],
                                                                         stated["gae_lambda"])
        assert model.learning_rate == stated["learning_rate"]
    assert ppo.n_steps * ppo.n_envs == dnc_ppo.samples_per_iteration == 4096  # the same samples per iteration
    ppo.get_env().close()
    dnc_ppo.get_env().close()


def test_learner_settings_from_the_command_line_join_the_budgets_for_both_members_of_a_pair():
    overrides = budget_overrides(None, parse_learner_settings(["ppo.target_kl=0.01", "ppo.n_epochs=4"]))
    ppo, dnc_ppo = (build_model(settings(method, overrides), None) for method in ("ppo", "dnc_ppo"))
    stated = LONG["AntPosition-v0"].learner_settings["ppo"]
    for model in (ppo, *dnc_ppo.learners):
        assert (model.target_kl, model.n_epochs) == (0.01, 4)  # given
        assert (model.batch_size, model.gae_lambda) == (stated["batch_size"], stated["gae_lambda"])  # merged, kept
    ppo.get_env().close()
    dnc_ppo.get_env().close()


def test_learner_settings_that_a_member_of_the_pair_does_not_take_are_refused():
    with pytest.raises(ValueError, match="penalty_fraction in --learner-settings: not hyperparameters of the PPO"):
        parse_learner_settings(["ppo.penalty_fraction=0.5"])  # DnC-PPO's locals take it, SB3's PPO does not
    with pytest.raises(ValueError, match="expected LEARNER.KEY=VALUE"):
        parse_learner_settings(["target_kl=0.01"])
    with pytest.raises(ValueError, match="unknown learner 'sac'"):
        parse_learner_settings(["sac.tau=0.01"])


def test_budget_settings_replace_the_budgets_fields_for_a_trial():
    overrides = budget_overrides(None, {}, parse_budget_settings(["steps_per_context=512", "distillation_period=5"]))
    schedule = settings("dnc_ppo", overrides).schedule
    # 4 contexts x 512 steps; the other fields the long budget's
    assert (schedule.samples_per_iteration, schedule.distillation_period) == (2048, 5)
    assert (schedule.iterations, schedule.learner_settings) == (1250, LONG["AntPosition-v0"].learner_settings)
    with pytest.raises(ValueError, match="expected FIELD=VALUE with FIELD one of steps_per_context"):
        parse_budget_settings(["learner_settings={}"])
    with pytest.raises(ValueError, match="expected a number > 0"):
        parse_budget_settings(["iterations=0"])


def test_a_task_without_a_long_budget_is_refused():
    with pytest.raises(ValueError, match=r"The long budget is stated for AntPosition-v0, .* only, not Lobbing-v0"):
        get_budget("long", "Lobbing-v0")
