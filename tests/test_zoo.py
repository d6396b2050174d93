"""Zoo-style training, enjoy, video, tuning and the shipped hyperparameter files (rl-zoo3 integration)."""

from __future__ import annotations

import glob
import os
import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import optuna
import pytest
import torch as th
import yaml
from filelock import FileLock
from gymnasium import spaces
from rl_zoo3 import ALGOS
from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecNormalize
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from sb3_dnc import DnC
from sb3_dnc.dnc.policies import MlpPolicy, MultiInputPolicy
from sb3_dnc.enjoy import has_display
from sb3_dnc.enjoy import main as enjoy_main
from sb3_dnc.hyperparams_opt import context_choices, sample_dnc_params
from sb3_dnc.methods import METHODS, learner_of
from sb3_dnc.shipped import hyperparams_file
from sb3_dnc.train import train, unknown_hyperparameters
from sb3_dnc.zoo import AutoPolicy, register

ROOT = Path(__file__).resolve().parents[1]
TASKS = ("Picking-v0", "Lobbing-v0", "Catching-v0", "AntPosition-v0", "Stairs-v0")
# Appendix A: steps per local iteration, iterations, distillation period, TRPO step size
APPENDIX_A = {
    "Picking-v0": (30000, 1000, 100, 0.01),
    "Lobbing-v0": (30000, 1000, 100, 0.02),
    "Catching-v0": (30000, 750, 100, 0.02),
    "AntPosition-v0": (50000, 750, 50, 0.01),
    "Stairs-v0": (50000, 1000, 100, 0.02),
}
# a tiny budget: 8 slots x 50 steps per iteration, 4 iterations, distillation every 2 (the TRPO learner's critic
# settings in local_kwargs, merged into the file's)
TINY_LOCAL_KWARGS = "local_kwargs:dict(batch_size=100, n_critic_updates=1)"
TINY = ["n_steps:50", "n_partition_samples:100", "distillation_period:2", TINY_LOCAL_KWARGS]
DNC_KEYS = [
    "eval/mean_reward",
    "eval/success_rate",
    "context_0/ep_rew_mean",
    "context_3/success_rate",
    "context_1/penalty",
    "dnc/pairwise_kl_mean",
    "dnc/pairwise_kl_max",
    "distillation/loss_before",
    "distillation/loss_after",
    "distillation/kl_to_central_mean",
]


def run(args: list[str], cwd: Path, timeout: int = 240) -> subprocess.CompletedProcess:
    """
    Run a command line of the project (python ...) in cwd, with one torch thread, as on a machine without a
    display: no ``DISPLAY`` nor ``WAYLAND_DISPLAY``, rendering off-screen with EGL.
    """
    env = {key: value for key, value in os.environ.items() if key not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env.update(MUJOCO_GL="egl", OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    return subprocess.run([sys.executable, *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def session_folder(tmp_path_factory) -> Path:
    """A temporary folder of this test session, common to all its pytest-xdist workers."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


@pytest.fixture(scope="session")
def trained(tmp_path_factory) -> Path:
    """
    One tiny zoo-style training run of DnC on Picking-v0 with evaluation and TensorBoard.

    Under pytest-xdist every worker asks for it: the first trains, the others wait on the lock and reuse it.
    """
    shared = session_folder(tmp_path_factory)
    folder = shared / "zoo_run"
    with FileLock(str(shared / "zoo_run.lock")):
        if not (folder / "done").is_file():
            _train_tiny(folder)
            (folder / "done").touch()
    return folder


def _train_tiny(folder: Path) -> None:
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir()
    result = run(
        [str(ROOT / "train.py"), "--algo", "dnc", "--env", "Picking-v0", "-n", "1600", "--seed", "0", "--num-threads", "1",
         "--eval-freq", "800", "--eval-episodes", "1", "-f", "logs", "-tb", "tb", "-params", *TINY],
        cwd=folder,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]


def test_train_writes_model_and_tensorboard_keys(trained: Path) -> None:
    assert (trained / "logs/dnc/Picking-v0_1/Picking-v0.zip").is_file()
    assert (trained / "logs/dnc/Picking-v0_1/Picking-v0/vecnormalize.pkl").is_file()  # normalize: true
    config = yaml.load((trained / "logs/dnc/Picking-v0_1/Picking-v0/config.yml").read_text(), Loader=yaml.UnsafeLoader)
    local_kwargs = dict(config)["local_kwargs"]
    assert local_kwargs["target_kl"] == 0.01  # the project's Picking-v0 entry was used without --conf-file
    assert (local_kwargs["batch_size"], local_kwargs["n_critic_updates"]) == (100, 1)  # -params merged into it
    (event_file,) = glob.glob(str(trained / "tb/Picking-v0/DnC_1/events.out.tfevents.*"))
    accumulator = EventAccumulator(event_file)
    accumulator.Reload()
    missing = sorted(set(DNC_KEYS) - set(accumulator.Tags()["scalars"]))
    assert not missing, f"TensorBoard keys missing: {missing}"
    model = DnC.load(trained / "logs/dnc/Picking-v0_1/Picking-v0.zip", device="cpu")
    assert model.n_contexts == 4 and model.num_timesteps == 1600


def test_enjoy_runs_headless_without_a_window(trained: Path) -> None:
    # the quickstart's command, no --no-render: without a display it must not open a window (GLFW aborts)
    steps = gym.spec("Picking-v0").max_episode_steps + 1  # at least one whole episode
    result = run([str(ROOT / "enjoy.py"), "--algo", "dnc", "--env", "Picking-v0", "-n", str(steps)], cwd=trained)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "no display (DISPLAY unset, MUJOCO_GL=egl), so no window: running as --no-render" in result.stdout
    assert "Loading logs/dnc/Picking-v0_1/Picking-v0.zip" in result.stdout  # -f logs by default
    assert "Episode Reward" in result.stdout
    assert "no episode finished" not in result.stdout


def test_enjoy_says_when_no_episode_finished(trained: Path) -> None:
    result = run([str(ROOT / "enjoy.py"), "--algo", "dnc", "--env", "Picking-v0", "--no-render", "-n", "3"], cwd=trained)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    limit = gym.spec("Picking-v0").max_episode_steps
    assert "Episode Reward" not in result.stdout
    assert (f"no episode finished within the 3 steps of -n (Picking-v0 episodes last up to {limit} steps)"
            in result.stdout)
    assert "no display" not in result.stdout  # --no-render given: nothing to explain


def test_enjoy_help_lists_the_wrapper_and_rl_zoo3_options(capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        enjoy_main(["--help"])
    assert exit_info.value.code == 0
    out = " ".join(capsys.readouterr().out.split())
    assert "--record-video record an mp4 with rl-zoo3's record_video" in out
    assert "--no-render" in out and "--n-timesteps" in out  # rl-zoo3's enjoy options follow
    with pytest.raises(SystemExit):
        enjoy_main(["--record-video", "--help"])
    assert "--output-folder" in capsys.readouterr().out  # record_video's options instead


@pytest.mark.parametrize(
    ("environ", "platform", "expected"),
    [({}, "linux", False), ({"MUJOCO_GL": "egl"}, "linux", False), ({"DISPLAY": ":0"}, "linux", True),
     ({"WAYLAND_DISPLAY": "wayland-0"}, "linux", True), ({"DISPLAY": ""}, "linux", False), ({}, "darwin", True),
     ({}, "win32", True)],
)
def test_has_display(environ: dict, platform: str, expected: bool) -> None:
    assert has_display(environ, platform) is expected


def test_record_video_headless(trained: Path) -> None:
    result = run(["-m", "sb3_dnc.enjoy", "--record-video", "--algo", "dnc", "--env", "Picking-v0", "-n", "30", "-o", "videos"],
                 cwd=trained)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    videos = list((trained / "videos").glob("*.mp4"))
    assert videos and videos[0].stat().st_size > 1000


def test_optimize_two_trials_with_journal_storage(tmp_path: Path) -> None:
    storage = tmp_path / "dnc_study.log"
    result = run(
        ["-m", "sb3_dnc.train", "--algo", "dnc", "--env", "Pendulum-v1", "-n", "800", "-optimize", "--n-trials", "2",
         "--n-evaluations", "1", "--eval-episodes", "1", "--no-optim-plots", "--seed", "0", "--num-threads", "1",
         "--storage", str(storage), "--study-name", "pendulum", "-f", "logs",
         "-params", "n_steps:50", "n_partition_samples:100", TINY_LOCAL_KWARGS],
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "Number of finished trials:  2" in result.stdout
    study = optuna.load_study(
        study_name="pendulum",
        storage=optuna.storages.JournalStorage(optuna.storages.journal.JournalFileBackend(str(storage))),
    )
    assert len(study.trials) == 2
    assert {"penalty", "distillation_period", "target_kl", "n_contexts"} <= set(study.trials[0].params)


def test_bad_algo_is_an_argparse_error(capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        train(["--algo", "dnx", "--env", "Pendulum-v1"])
    assert exit_info.value.code == 2
    assert "argument --algo: invalid choice: 'dnx'" in capsys.readouterr().err


def test_bad_hyperparameter_is_a_usage_error(capsys) -> None:
    with pytest.raises(SystemExit) as exit_info:
        train(["--algo", "distral", "--env", "Pendulum-v1", "-params", "penaltty:0.1"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "unknown hyperparameter(s) for --algo distral: 'penaltty' (did you mean 'penalty'?)" in err


@pytest.mark.parametrize("algo", sorted(m for m in METHODS if learner_of(m).name == "trpo"))  # PPO: test_zoo_ppo
def test_hyperparameter_files_follow_appendix_a(algo: str) -> None:
    entries = yaml.safe_load(hyperparams_file(algo).read_text())
    assert set(entries) == {*TASKS, "default"}
    for env_id, entry in entries.items():
        assert not unknown_hyperparameters(algo, entry), (env_id, unknown_hyperparameters(algo, entry))
        assert eval(entry["policy_kwargs"])["net_arch"] == dict(pi=[150, 100, 50], vf=[150, 100, 50])
        assert entry["n_envs"] % 8 == 0  # every context count of the sampler divides it
        if env_id == "default":
            continue
        steps, iterations, period, step_size = APPENDIX_A[env_id]
        own = entry if algo == "trpo" else entry["local_kwargs"]  # a DnC method's learner takes it in local_kwargs
        assert entry["normalize"] is True and own["target_kl"] == step_size
        assert entry["n_timesteps"] == 4 * steps * iterations
        if algo == "trpo":
            assert entry["n_steps"] * entry["n_envs"] == 4 * steps  # N times the per-context batch
        else:
            assert entry["n_contexts"] == 4
            assert entry["n_steps"] * (entry["n_envs"] // entry["n_contexts"]) == steps
            if algo in ("dnc", "centralized_dnc", "unconstrained_dnc"):
                assert entry["distillation_period"] == period


def test_register_fills_rl_zoo3_tables() -> None:
    register()
    for name, algorithm in METHODS.items():
        assert ALGOS[name] is algorithm
    assert HYPERPARAMS_SAMPLER["dnc"] is sample_dnc_params


def test_sampler_contexts_divide_n_envs() -> None:
    assert context_choices(8) == [2, 4, 8] and context_choices(12) == [2, 4] and context_choices(6) == [2]
    with pytest.raises(ValueError, match="multiple of 8"):
        context_choices(3)
    trial = optuna.trial.FixedTrial({"target_kl": 0.02, "n_contexts": 8, "penalty": 0.003, "distillation_period": 25})
    params = sample_dnc_params(trial, n_actions=1, n_envs=8, additional_args={})
    assert params == {"local_kwargs": {"target_kl": 0.02}, "n_contexts": 8, "penalty": 0.003, "distillation_period": 25}
    DnC("MlpPolicy", make_vec_env("Pendulum-v1", n_envs=8), n_steps=8, n_partition_samples=16, **params)


class DictPoint(gym.Env):
    """A 1-d point with a goal, as a Dict observation (the shape of a goal env)."""

    observation_space = spaces.Dict({"observation": spaces.Box(-1, 1, (1,)), "desired_goal": spaces.Box(-1, 1, (1,))})
    action_space = spaces.Box(-1, 1, (1,))

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.goal = self.np_random.uniform(-1, 1, 1).astype(np.float32)
        return {"observation": np.zeros(1, np.float32), "desired_goal": self.goal}, {}

    def step(self, action):
        obs = {"observation": np.clip(action, -1, 1).astype(np.float32), "desired_goal": self.goal}
        return obs, -float(abs(action[0] - self.goal[0])), False, False, {}


def test_default_entry_policy_follows_the_observation_space() -> None:
    th.set_num_threads(1)
    dict_env = VecNormalize(make_vec_env(DictPoint, n_envs=8))
    model = ALGOS["dnc"](policy=AutoPolicy, env=dict_env, n_steps=8, n_partition_samples=50)
    assert type(model.policy) is MultiInputPolicy
    model.learn(64)
    box_model = ALGOS["trpo"](policy=AutoPolicy, env="Pendulum-v1", n_steps=64, batch_size=64)
    assert type(box_model.policy) is MlpPolicy


def test_train_with_the_authors_file_trains_the_central_policy_by_rl(tmp_path: Path) -> None:
    conf = ROOT / "sb3_dnc" / "hyperparams" / "authors" / "dnc.yml"
    result = run(
        # two iterations (the second's log has the first's central update): 8 slots x (50 steps of the locals
        # and the central policy's whole 100-step episodes after 50 // 4: 12 + 99 steps) = 1,288 samples each
        [str(ROOT / "train.py"), "--algo", "dnc", "--env", "Catching-v0", "-n", str(2 * 1288), "--seed", "0",
         "--num-threads", "1", "--conf-file", str(conf), "-f", "logs", "--eval-freq", "-1", "-params", *TINY],
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    # the central policy's own learner logged its update (the central_rl step of the authors' code)
    assert "central/" in result.stdout and "kl_divergence_loss" in result.stdout


@pytest.mark.parametrize("algo", sorted(METHODS))
def test_every_methods_entries_are_its_constructors_and_cover_the_tasks(algo: str) -> None:
    entries = yaml.safe_load(hyperparams_file(algo).read_text())
    assert set(entries) == {*TASKS, "default"}
    for env_id, entry in entries.items():
        assert not unknown_hyperparameters(algo, entry), (env_id, unknown_hyperparameters(algo, entry))
        if env_id != "default":
            steps, iterations, _, _ = APPENDIX_A[env_id]
            assert entry["n_timesteps"] == 4 * steps * iterations


def test_train_a_learner_added_to_the_registry(tmp_path: Path) -> None:
    # A2C: the third learner, registered in sb3_dnc.methods only; its zoo method, file and sampler follow
    result = run(
        [str(ROOT / "train.py"), "--algo", "distral_a2c", "--env", "Pendulum-v1", "-n", "512", "--seed", "0",
         "--num-threads", "1", "-f", "logs", "--eval-freq", "-1", "-params", "n_steps:16", "n_partition_samples:64"],
        cwd=tmp_path,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    (config,) = (tmp_path / "logs" / "distral_a2c").glob("Pendulum-v1_*/Pendulum-v1/config.yml")
    used = dict(yaml.unsafe_load(config.read_text()))
    assert used["distillation_kwargs"]["n_epochs"] == 1 and "distillation_period" not in used  # Distral's, derived
    assert used["learning_rate"] == 7e-4  # the A2C learner's file


def test_batched_env_takes_true_or_the_vec_env_class_arguments() -> None:
    import functools

    from dnc_envs.batched import batched_vec_env_cls

    from sb3_dnc.zoo import batched_env_class

    assert batched_env_class(True, "Picking-v0") is batched_vec_env_cls
    bound = batched_env_class({"backend": "mujoco", "n_threads": 1}, "Picking-v0")
    assert isinstance(bound, functools.partial) and bound.func is batched_vec_env_cls
    assert bound.keywords == {"backend": "mujoco", "n_threads": 1}
    with pytest.raises(ValueError, match="one of the project's tasks"):
        batched_env_class(True, "Pendulum-v1")
    with pytest.raises(ValueError, match="expected true or a dict of backend, device, n_threads"):
        batched_env_class({"backend": "warp", "worlds": 8}, "Picking-v0")
    with pytest.raises(ValueError, match="backend must be one of"):
        batched_env_class({"backend": "gpu"}, "Picking-v0")
    with pytest.raises(ValueError, match="is a choice of backend='warp'"):
        batched_env_class({"device": "cuda"}, "Picking-v0")
