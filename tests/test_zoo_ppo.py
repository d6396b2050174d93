"""rl-zoo3 with the PPO-learner methods: shipped files, samplers, training and tuning from the command line."""

from __future__ import annotations

import glob
from pathlib import Path

import optuna
import pandas as pd
import pytest
import yaml
from rl_zoo3 import ALGOS
from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER, HYPERPARAMS_SAMPLER
from stable_baselines3.common.env_util import make_vec_env
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from sb3_dnc.dnc.penalized_ppo import PenalizedPPO
from sb3_dnc.hyperparams_opt import convert_dnc_ppo_params, sample_dnc_ppo_params
from sb3_dnc.methods import METHODS, learner_of
from sb3_dnc.shipped import hyperparams_file
from sb3_dnc.train import unknown_hyperparameters
from sb3_dnc.zoo import register
from tests.test_dnc import merged
from tests.test_zoo import APPENDIX_A, TASKS, run

PPO_METHODS = sorted(method for method in METHODS if learner_of(method).name == "ppo")
DISTILLING_PERIODICALLY = ("dnc_ppo", "centralized_dnc_ppo", "unconstrained_dnc_ppo")
TINY = ["n_steps:32", "n_partition_samples:100", "distillation_period:2", "local_kwargs:dict(n_epochs=2, batch_size=64)"]


def test_the_ppo_methods() -> None:
    expected = ["centralized_dnc_ppo", "distral_ppo", "dnc_no_distillation_ppo", "dnc_ppo", "ppo", "unconstrained_dnc_ppo"]
    assert expected == PPO_METHODS


@pytest.mark.parametrize("algo", PPO_METHODS)
def test_ppo_hyperparameter_files_follow_appendix_a(algo: str) -> None:
    entries = yaml.safe_load(hyperparams_file(algo).read_text())
    assert set(entries) == {*TASKS, "default"}
    for env_id, entry in entries.items():
        assert not unknown_hyperparameters(algo, entry), (env_id, unknown_hyperparameters(algo, entry))
        assert eval(entry["policy_kwargs"])["net_arch"] == dict(pi=[150, 100, 50], vf=[150, 100, 50])
        own = entry if algo == "ppo" else entry["local_kwargs"]
        assert not {"target_kl", "n_critic_updates"} & (set(entry) | set(own))  # TRPO's, not PPO's
        assert entry["learning_rate"] == 3e-4
        assert (own["n_epochs"], own["clip_range"]) == (10, 0.2)
        if env_id == "default":
            assert own["batch_size"] == 64
            continue
        steps, iterations, period, _ = APPENDIX_A[env_id]
        assert entry["normalize"] is True and entry["n_timesteps"] == 4 * steps * iterations
        assert own["batch_size"] == 1000 and steps % 1000 == 0  # whole minibatches of every context's batch
        if algo == "ppo":
            assert entry["n_steps"] * entry["n_envs"] == 4 * steps  # N times the per-context batch
        else:
            assert entry["n_contexts"] == 4 and entry["n_steps"] * (entry["n_envs"] // entry["n_contexts"]) == steps
            if algo in DISTILLING_PERIODICALLY:
                assert entry["distillation_period"] == period


def test_register_fills_rl_zoo3_tables_for_the_ppo_methods() -> None:
    register()
    for name in PPO_METHODS:
        assert ALGOS[name] is METHODS[name]
    assert HYPERPARAMS_SAMPLER["dnc_ppo"] is sample_dnc_ppo_params
    assert HYPERPARAMS_CONVERTER["distral_ppo"] is convert_dnc_ppo_params


def test_ppo_sampler_puts_the_learners_own_hyperparameters_in_local_kwargs() -> None:
    values = {"learning_rate": 1e-4, "n_epochs": 5, "clip_range": 0.3, "n_contexts": 2, "penalty": 0.01,
              "distillation_period": 10}
    params = sample_dnc_ppo_params(optuna.trial.FixedTrial(values), n_actions=1, n_envs=8, additional_args={})
    expected = {"learning_rate": 1e-4, "n_contexts": 2, "penalty": 0.01, "distillation_period": 10,
                "local_kwargs": {"n_epochs": 5, "clip_range": 0.3}}
    assert params == expected and convert_dnc_ppo_params(values) == expected
    model = METHODS["dnc_ppo"]("MlpPolicy", make_vec_env("Pendulum-v1", n_envs=8), n_steps=8, n_partition_samples=16,
                               **merged(params, local_kwargs=dict(batch_size=16)))
    assert all(type(learner) is PenalizedPPO for learner in model.learners)
    assert (model.learners[0].n_epochs, model.learners[0].clip_range(1.0)) == (5, 0.3)


def test_train_dnc_ppo_from_the_command_line(tmp_path: Path) -> None:
    result = run(["-m", "sb3_dnc.train", "--algo", "dnc_ppo", "--env", "Pendulum-v1", "-n", "1024", "--seed", "0",
                  "--num-threads", "1", "-f", "logs", "-tb", "tb", "-params", *TINY], cwd=tmp_path)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    config = yaml.load((tmp_path / "logs/dnc_ppo/Pendulum-v1_1/Pendulum-v1/config.yml").read_text(),
                       Loader=yaml.UnsafeLoader)
    # -params merged into the file's default entry, key by key
    assert dict(config)["local_kwargs"] == {"n_epochs": 2, "batch_size": 64, "clip_range": 0.2}
    (event_file,) = glob.glob(str(tmp_path / "tb/Pendulum-v1/DnC_1/events.out.tfevents.*"))
    keys = set(EventAccumulator(event_file).Reload().Tags()["scalars"])
    assert {"context_0/penalty", "context_3/approx_kl", "dnc/pairwise_kl_mean", "distillation/loss_after"} <= keys
    model = METHODS["dnc_ppo"].load(tmp_path / "logs/dnc_ppo/Pendulum-v1_1/Pendulum-v1.zip", device="cpu")
    assert model.local_learner == "ppo" and model.learners[0].n_epochs == 2 and model.num_timesteps == 1024
    assert model.learners[0].batch_size == 64


def test_optimize_dnc_ppo(tmp_path: Path) -> None:
    result = run(["-m", "sb3_dnc.train", "--algo", "distral_ppo", "--env", "Pendulum-v1", "-n", "512", "-optimize",
                  "--n-trials", "2", "--n-evaluations", "1", "--eval-episodes", "1", "--no-optim-plots", "--seed", "0",
                  "--num-threads", "1", "-f", "logs", "-params", "n_steps:32", "n_partition_samples:100",
                  "local_kwargs:dict(batch_size=64)"], cwd=tmp_path)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "Number of finished trials:  2" in result.stdout
    (report,) = glob.glob(str(tmp_path / "logs/distral_ppo/report_Pendulum-v1_*.csv"))
    trials = pd.read_csv(report)
    assert (trials["state"] == "COMPLETE").all()
    # PPO's step instead of TRPO's, and no distillation period: Distral distils every iteration
    columns = {column for column in trials.columns if column.startswith("params_")}
    assert columns == {f"params_{name}" for name in ("learning_rate", "n_epochs", "clip_range", "n_contexts", "penalty")}
