"""The benchmark grid's ``--backend`` and ``--device``: checked before any trial, recorded for resumes, and a
smoke-budget DnC trial trained on MuJoCo Warp's CPU device from the command line."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile

import pytest

from sb3_dnc.benchmark.budgets import SMOKE_DEFAULT
from sb3_dnc.benchmark.grid import SPEC_FILE, GridSpec, param_space, run_grid
from sb3_dnc.benchmark.trial import TrialSettings, build_model, make_eval_env, make_train_env, samples_per_iteration

TASK = "AntPosition-v0"  # no meshes: the quickest of the paper's tasks for Warp to compile
WARP_ARGS = ["--tasks", TASK, "--methods", "dnc", "--penalties", "0.1", "--seeds", "0", "--budget", "smoke",
             "--iterations", "2", "--num-cpus", "1", "--backend", "warp", "--device", "cpu", "--worlds", "8", "--no-report"]


@pytest.mark.parametrize("spec, message", [
    (dict(tasks=["Pendulum-v1", TASK], backend="warp"), "not Pendulum-v1"),
    (dict(tasks=[TASK], backend="jax"), "Unknown backend 'jax'"),
    (dict(tasks=[TASK], device="tpu"), "Unknown device 'tpu'"),
    # the smoke budget's 256 samples per iteration: 6 slots do not split them, 4 is the nearest that does
    (dict(tasks=[TASK], worlds=6), "nearest below is 4"),
    (dict(tasks=[TASK], worlds=2), "over 4 context"),
])
def test_a_backend_or_device_the_grid_cannot_run_is_refused_before_any_trial(spec, message):
    with pytest.raises(ValueError, match=message):
        GridSpec(methods=["dnc"], seeds=[0], budget="smoke", **spec).validate()


def test_a_cuda_grid_asks_tune_for_one_gpu_per_trial():
    assert GridSpec(tasks=[TASK], device="cuda").resources == {"cpu": 1, "gpu": 1}
    assert GridSpec(tasks=[TASK]).resources == {"cpu": 1}
    space = param_space(GridSpec(tasks=[TASK], backend="warp", device="cuda"), "store", 60)
    assert (space["backend"], space["device"]) == ("warp", "cuda")


@pytest.mark.parametrize("method", ["trpo", "dnc"])
def test_worlds_take_the_same_batch_in_fewer_steps_per_slot(method):
    cell = {"method": method, "penalty": 0.1, "n_contexts": 4 if method == "dnc" else 1, "partition": None,
            "evaluate": "central"}
    settings = TrialSettings.from_config({"cell": cell, "task": "Pendulum-v1", "seed": 0, "budget": "smoke",
                                          "worlds": 8})
    model = build_model(settings, None)
    try:
        assert model.get_env().num_envs == 8
        assert model.n_steps * 8 == 4 * SMOKE_DEFAULT.steps_per_context == samples_per_iteration(settings)
    finally:
        model.get_env().close()


@pytest.mark.warp
def test_a_smoke_grid_on_warp_runs_its_trial_and_a_resume_keeps_the_backend(tmp_path):
    pytest.importorskip("mujoco_warp", reason='MuJoCo Warp is not installed: pip install "sb3-dnc[gpu]"')
    from dnc_envs.warp_simulation import WarpSimulation

    out = str(tmp_path / "grid")
    ray_dir = tempfile.mkdtemp(prefix="ray", dir="/tmp")  # Ray's socket paths must stay short
    command = [sys.executable, "-m", "sb3_dnc.benchmark", *WARP_ARGS, "--out", out, "--ray-temp-dir", ray_dir]
    try:
        console = subprocess.run(command, capture_output=True, text=True, timeout=600,
                                 env={**os.environ, "MUJOCO_GL": "egl"})
    finally:
        shutil.rmtree(ray_dir, ignore_errors=True)
    assert console.returncode == 0, console.stdout[-3000:] + console.stderr[-3000:]
    assert "1 trial: 1 finished, 0 failed" in console.stdout, console.stdout[-3000:]
    with open(os.path.join(out, SPEC_FILE)) as handle:
        stored = json.load(handle)
    assert (stored["backend"], stored["device"], stored["worlds"]) == ("warp", "cpu", 8)
    # the same grid on the default backend is another grid: refused, not resumed with different physics
    with pytest.raises(ValueError, match="another grid"):
        run_grid(GridSpec(tasks=[TASK], methods=["dnc"], penalties=[0.1], seeds=[0], budget="smoke",
                          overrides={"iterations": 2}, worlds=8), out)
    # what the trial trained and evaluated on
    cell = {"method": "dnc", "penalty": 0.1, "n_contexts": 4, "partition": None, "evaluate": "central"}
    settings = TrialSettings.from_config({"cell": cell, "task": TASK, "seed": 0, "budget": "smoke",
                                          **{key: stored[key] for key in ("backend", "device", "worlds")}})
    train, evaluation = make_train_env(settings), make_eval_env(settings)
    try:
        assert isinstance(train.unwrapped._sim, WarpSimulation) and train.num_envs == 8
        assert not isinstance(evaluation.unwrapped._sim, WarpSimulation)
    finally:
        train.close()
        evaluation.close()
