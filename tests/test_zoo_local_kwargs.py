"""rl-zoo3 replaces a hyperparameter entry's ``local_kwargs`` whole with a stored trial's or ``-params``'; the project's
experiment manager merges them key by key (file < trial < command line), so tuning ``target_kl`` keeps the file's
``batch_size`` and ``n_critic_updates``."""

import argparse
from pathlib import Path

import yaml

import sb3_dnc  # noqa: F401  (registers the methods' classes and the tasks)
from sb3_dnc.zoo import ProjectExperimentManager, register


def manager(tmp_path: Path, hyperparams=None, trial_id=None) -> ProjectExperimentManager:
    config = tmp_path / "dnc.yml"
    config.write_text(yaml.safe_dump({"Pendulum-v1": {
        "n_envs": 4, "n_timesteps": 1000, "policy": "MlpPolicy", "n_contexts": 4,
        "local_kwargs": {"target_kl": 0.01, "batch_size": 64, "n_critic_updates": 3}}}))
    register()
    return ProjectExperimentManager(argparse.Namespace(), "dnc", "Pendulum-v1", str(tmp_path / "logs"),
                                    hyperparams=hyperparams, config=str(config), storage="study.log" if trial_id
                                    is not None else None, study_name="s" if trial_id is not None else None,
                                    trial_id=trial_id, verbose=0)


def test_the_command_lines_local_kwargs_merge_into_the_files(tmp_path):
    hyperparams, _ = manager(tmp_path, hyperparams={"local_kwargs": {"target_kl": 0.04}}).read_hyperparameters()
    assert hyperparams["local_kwargs"] == {"target_kl": 0.04, "batch_size": 64, "n_critic_updates": 3}


def test_a_stored_trials_local_kwargs_merge_under_the_command_lines(tmp_path, monkeypatch):
    from rl_zoo3.exp_manager import ExperimentManager

    trial = {"penalty": 0.3, "local_kwargs": {"target_kl": 0.02, "n_critic_updates": 5}}
    monkeypatch.setattr(ExperimentManager, "load_trial", lambda self, *args, **kwargs: dict(trial))
    given = {"local_kwargs": {"n_critic_updates": 7}}
    hyperparams, _ = manager(tmp_path, hyperparams=given, trial_id=1).read_hyperparameters()
    assert hyperparams["penalty"] == 0.3
    assert hyperparams["local_kwargs"] == {"target_kl": 0.02, "batch_size": 64, "n_critic_updates": 7}


def test_without_local_kwargs_given_the_files_stay(tmp_path):
    hyperparams, _ = manager(tmp_path, hyperparams={"penalty": 0.5}).read_hyperparameters()
    assert hyperparams["local_kwargs"] == {"target_kl": 0.01, "batch_size": 64, "n_critic_updates": 3}


def test_a_learners_hyperparameter_given_flat_names_local_kwargs(capsys):
    import pytest

    from sb3_dnc.train import train

    with pytest.raises(SystemExit) as exit_info:
        train(["--algo", "dnc_ppo", "--env", "Pendulum-v1", "-params", "n_epochs:3"])
    assert exit_info.value.code == 2
    assert "'n_epochs' (a hyperparameter of the ppo learner: -params \"local_kwargs:dict(n_epochs=...)\")" in \
        capsys.readouterr().err
