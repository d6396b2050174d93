"""Grids that outlive a machine: the resume store's checkpoints, a kill during a write, and a grid killed with SIGKILL
mid-run that continues from a copy of its store under a new --out (a fresh clone's situation)."""

import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd
import pytest
import torch as th

from sb3_dnc.benchmark.resume import LATEST, REPOSITORY_STORE, TrialState, TrialStore, check_store_spec
from sb3_dnc.benchmark.trial import (
    Checkpoints,
    TrialClock,
    TrialSettings,
    build_model,
    model_iterations,
    resume_seed,
    save_checkpoint,
    start_trial,
    trial_key,
)

TASK = "Pendulum-v1"


def config(method: str = "dnc", seed: int = 0) -> dict:
    return {"cell": {"method": method, "penalty": 0.1, "n_contexts": 4, "partition": None, "evaluate": "central",
                     "partition_name": "kmeans4"}, "task": TASK, "seed": seed, "budget": "smoke"}


def write(name: str, text: str):
    """A checkpoint's stand-in model: one file of the given text."""
    return lambda folder: Path(folder, name).write_text(text)


def parameters(model) -> list[th.Tensor]:
    policies = [model.policy, *(learner.policy for learner in getattr(model, "learners", []))]
    return [param.detach().clone() for policy in policies for param in policy.parameters()]


def test_a_store_keeps_the_latest_checkpoint_only(tmp_path):
    store = TrialStore(str(tmp_path), "trial")
    assert store.latest() is None and store.state() == TrialState()
    for iteration in (2, 4):
        store.save(TrialState(iteration, [{"iteration": iteration}]), write("model", str(iteration)))
    assert sorted(os.listdir(store.folder)) == [LATEST, "iteration_000004"]
    assert store.state() == TrialState(4, [{"iteration": 4}])
    assert Path(store.latest(), "model").read_text() == "4"
    store.save(TrialState(4, [{"iteration": 4}], finished=True), None)  # without a model: its state alone
    assert os.listdir(store.latest()) == ["state.json"] and store.state().finished


KILLED_WRITE = """
import os, signal, sys
from sb3_dnc.benchmark.resume import TrialState, TrialStore
def half_written(folder):
    with open(os.path.join(folder, "model"), "w") as handle:
        handle.write("half")
    os.kill(os.getpid(), signal.SIGKILL)  # killed in the middle of the checkpoint's files
TrialStore(sys.argv[1], "trial").save(TrialState(6, [{"iteration": 6}]), half_written)
"""


def test_a_kill_during_a_write_loses_that_checkpoint_only(tmp_path):
    store = TrialStore(str(tmp_path), "trial")
    store.save(TrialState(4, [{"iteration": 4}]), write("model", "4"))
    killed = subprocess.run([sys.executable, "-c", KILLED_WRITE, str(tmp_path)])
    assert killed.returncode == -signal.SIGKILL
    assert os.path.isdir(os.path.join(store.folder, "iteration_000006"))  # the half-written one is there...
    assert store.state() == TrialState(4, [{"iteration": 4}])  # ...and the latest is still the previous, whole
    assert Path(store.latest(), "model").read_text() == "4"
    store.save(TrialState(5, []), None)
    assert sorted(os.listdir(store.folder)) == [LATEST, "iteration_000005"]  # the next write clears the debris


def test_a_store_refuses_another_grid(tmp_path):
    check_store_spec(str(tmp_path), {"tasks": ["A-v0"], "seeds": [0]})
    check_store_spec(str(tmp_path), {"tasks": ["A-v0"], "seeds": [0]})  # the same grid again: accepted
    with pytest.raises(ValueError, match="another grid's"):
        check_store_spec(str(tmp_path), {"tasks": ["A-v0"], "seeds": [0, 1]})



def test_a_store_refuses_its_grid_after_an_edit_of_the_budget(tmp_path, monkeypatch):
    from sb3_dnc.benchmark import budgets
    from sb3_dnc.benchmark.grid import GridSpec, store_record

    spec = GridSpec(tasks=["AntPosition-v0"], methods=["ppo"], budget="long")
    record = store_record(spec)
    assert record["budgets"]["AntPosition-v0"]["learner_settings"]["ppo"]["n_epochs"] == 10  # budgets.LONG_PPO
    check_store_spec(str(tmp_path), record)
    edited = budgets.with_overrides(budgets.LONG["AntPosition-v0"], learner_settings={"ppo": {"n_epochs": 5}})
    monkeypatch.setitem(budgets.LONG, "AntPosition-v0", edited)
    with pytest.raises(ValueError, match="budget has been edited"):
        check_store_spec(str(tmp_path), store_record(spec))


def test_a_store_from_before_the_budgets_were_recorded_takes_them_once(tmp_path):
    old = {"tasks": ["A-v0"], "seeds": [0]}
    check_store_spec(str(tmp_path), old)
    check_store_spec(str(tmp_path), {**old, "budgets": {"A-v0": {"iterations": 4}}})  # accepted, recorded
    with open(os.path.join(tmp_path, "grid_spec.json")) as handle:
        assert json.load(handle)["budgets"] == {"A-v0": {"iterations": 4}}
    with pytest.raises(ValueError, match="another grid's"):
        check_store_spec(str(tmp_path), {**old, "budgets": {"A-v0": {"iterations": 8}}})


def test_trial_keys_name_the_trial_and_differ_between_trials():
    assert trial_key(config()) == "dnc_kmeans4_central_Pendulum-v1_p0.1_s0"
    assert trial_key(config(seed=1)) != trial_key(config()) != trial_key(config("dnc_ppo"))
    assert os.path.join("benchmarks", "resume") == REPOSITORY_STORE


def test_trial_keys_name_the_settings_given_to_the_trials_own_learner():
    given = {"learner_settings": {"ppo": {"target_kl": 0.01, "n_epochs": 4}}}
    assert trial_key({**config("dnc_ppo"), "overrides": given}) == \
        "dnc_ppo_kmeans4_central_Pendulum-v1_p0.1_n_epochs4_target_kl0.01_s0"
    # TRPO's learners are not PPO's: the key, and so its checkpoints, are those of the grid without the settings
    assert trial_key({**config(), "overrides": given}) == trial_key(config())


def test_checkpoints_follow_the_clock_between_evaluations(tmp_path):
    settings = TrialSettings.from_config(config())
    model = build_model(settings, None)
    often = Checkpoints(TrialStore(str(tmp_path), "often"), model, settings, TrialClock(), TrialState(), every_s=0)
    often.learn_until(3)  # every iteration's checkpoint but the evaluation's own (the evaluation writes that)
    assert model_iterations(model, settings) == 3 and often.store.state().iteration == 2
    rarely = Checkpoints(TrialStore(str(tmp_path), "rarely"), model, settings, TrialClock(), TrialState(), 1e9)
    rarely.learn_until(4)
    assert rarely.store.latest() is None
    rarely.seconds_per_iteration = 10.0
    assert rarely.next_chunk(1000) == 1000 and rarely.next_chunk(3) == 3
    rarely.every_s = 100.0  # half a period's iterations between looks at the clock, at least one
    assert rarely.next_chunk(1000) == 5
    rarely.seconds_per_iteration = 500.0
    assert rarely.next_chunk(1000) == 1


@pytest.mark.parametrize("method", ["dnc", "dnc_ppo"])
def test_a_resume_starts_from_the_checkpoint_and_two_resumes_train_alike(method, tmp_path):
    settings = TrialSettings.from_config(config(method))
    model = build_model(settings, None)
    model.learn(2 * settings.schedule.samples_per_iteration)
    save_checkpoint(model, str(tmp_path))
    TrialClock.save({"wall_time_s": 0.0, "cpu_time_s": 0.0}, str(tmp_path))
    runs = []
    for _ in range(2):
        continued, _ = start_trial(settings, str(tmp_path), None, iteration=2)
        assert all(th.equal(a, b) for a, b in zip(parameters(model), parameters(continued)))
        continued.learn(2 * settings.schedule.samples_per_iteration, reset_num_timesteps=False)
        assert model_iterations(continued, settings) == 4
        runs.append(parameters(continued))
    assert all(th.equal(a, b) for a, b in zip(*runs))  # seeded by trial seed and iteration: reproducible
    assert resume_seed(settings, 2) != resume_seed(settings, 3)  # a later checkpoint draws other episodes


GRID = ["--tasks", TASK, "--methods", "dnc", "--penalties", "0.1", "--seeds", "0", "--budget", "smoke",
        "--iterations", "10", "--num-cpus", "1", "--checkpoint-minutes", "0"]


def _grid(out: str, store: str, temp_dir: str, **kwargs) -> subprocess.Popen:
    command = [sys.executable, "-m", "sb3_dnc.benchmark", *GRID, "--out", out, "--resume", store,
               "--ray-temp-dir", temp_dir]
    return subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, **kwargs)


def _progress(out: str) -> pd.DataFrame:
    grid = os.path.join(out, "grid")
    (trial,) = [name for name in os.listdir(grid) if os.path.isdir(os.path.join(grid, name))]
    return pd.read_csv(os.path.join(grid, trial, "progress.csv"))


def test_a_grid_killed_mid_run_continues_from_a_copy_of_its_store(tmp_path):
    temp_dir = tempfile.mkdtemp(prefix="ray")  # Ray's socket paths must stay short: not under tmp_path
    try:
        _kill_and_continue(tmp_path, temp_dir)
    finally:
        shutil.rmtree(temp_dir, ignore_errors=True)


def _kill_and_continue(tmp_path, temp_dir: str) -> None:
    store = str(tmp_path / "store")
    first = _grid(str(tmp_path / "first"), store, temp_dir, start_new_session=True)
    latest = os.path.join(store, trial_key(config()), LATEST)
    deadline = time.time() + 300
    while time.time() < deadline and first.poll() is None:
        if os.path.isfile(latest) and Path(latest).read_text() >= "iteration_000005":
            break
        time.sleep(0.2)
    assert first.poll() is None, first.communicate()[0][-3000:]
    os.killpg(first.pid, signal.SIGKILL)  # the driver, Ray and the trial's worker, mid-iteration
    first.wait()
    killed_at = TrialStore(store, trial_key(config())).state()
    assert 5 <= killed_at.iteration < 10 and not killed_at.finished
    # a fresh clone: the store alone, copied to another place, and a new --out
    clone = str(tmp_path / "clone_store")
    shutil.copytree(store, clone)
    second = _grid(str(tmp_path / "second"), clone, temp_dir)
    console = second.communicate(timeout=600)[0]
    assert second.returncode == 0, console[-3000:]
    rows = _progress(str(tmp_path / "second"))
    # every evaluation once, in order; those before the kill as the first machine reported them
    assert rows["iteration"].tolist() == [0, 2, 4, 6, 8, 10]
    before = killed_at.rows
    assert rows["eval_return"].tolist()[:len(before)] == pytest.approx([row["eval_return"] for row in before])
    assert rows["timesteps"].iloc[-1] == 10 * 4 * 64
    assert rows["wall_time_s"].is_monotonic_increasing  # the clock counts on from the checkpoint
    assert not os.path.exists(clone)  # done: the store has left the repository, the report is written
    final = TrialStore(str(tmp_path / "second" / "final_checkpoints"), trial_key(config())).state()
    assert final.finished and final.iteration == 10  # ... with the trial's final checkpoint, in OUT
    assert os.path.isfile(os.path.join(tmp_path, "second", "report", "trials.csv"))
    with open(os.path.join(tmp_path, "second", "grid_spec.json")) as handle:
        assert json.load(handle)["tasks"] == [TASK]


def test_status_prints_each_stored_trial_from_the_store_alone(tmp_path, capsys):
    from sb3_dnc.benchmark.__main__ import main

    store = str(tmp_path)
    row = {"timesteps": 8192, "eval_return": 12.345, "eval_success_rate": 0.25, "eval_metric": 1.5, "wall_time_s": 5400}
    TrialStore(store, "ppo_s0").save(TrialState(2, [{"timesteps": 0}, row]), write("model", ""))
    TrialStore(store, "trpo_s0").save(TrialState(4, [row, row], finished=True), None)
    TrialStore(store, "dnc_s0")  # no checkpoint yet: not listed
    assert main(["status", store]) == 0
    assert capsys.readouterr().out.splitlines() == [
        "ppo_s0  running   iteration 2  last evaluation: samples 8,192  return 12.35  success 0.25  metric 1.500  "
        "hours 1.50",
        "trpo_s0  finished  iteration 4  last evaluation: samples 8,192  return 12.35  success 0.25  metric 1.500  "
        "hours 1.50",
    ]
    with pytest.raises(SystemExit):  # not a store: the parser's error
        main(["status", str(tmp_path / "nowhere")])


def test_status_with_a_seed_lines_up_that_seeds_evaluations_by_samples(tmp_path, capsys):
    from sb3_dnc.benchmark.__main__ import main

    store = str(tmp_path)
    first = {"timesteps": 0, "eval_return": 1.0, "eval_success_rate": 0.0, "eval_metric": 5.0}
    later = {"timesteps": 4096, "eval_return": 20.5, "eval_success_rate": 0.25, "eval_metric": 1.25}
    TrialStore(store, "ppo_none_central_T-v0_p0_s0").save(TrialState(2, [first, later]), None)
    TrialStore(store, "dnc_ppo_kmeans4_central_T-v0_p0.1_s0").save(TrialState(1, [first]), None)
    TrialStore(store, "ppo_none_central_T-v0_p0_s1").save(TrialState(2, [later]), None)  # another seed: left out
    assert main(["status", store, "--seed", "0"]) == 0
    table = capsys.readouterr().out.splitlines()[3:]  # after the three trials' lines
    assert table[0].split() == ["samples", "dnc_ppo", "ppo"]  # sorted trial keys, named by method
    assert table[2].split() == ["0", "1.00", "0.00", "5.000", "1.00", "0.00", "5.000"]
    assert table[3].split() == ["4,096", "20.50", "0.25", "1.250"]  # DnC-PPO has not reached it: its cells empty
    assert table[3].index("20.50") > len(table[0]) - 26  # ... so PPO's figures stand in PPO's column


def test_a_grid_carries_another_grids_trials_on_to_a_larger_budget(tmp_path):
    import ray

    from sb3_dnc.benchmark.__main__ import main

    temp_dir = tempfile.mkdtemp(prefix="ray")
    first, second = str(tmp_path / "first_store"), str(tmp_path / "second_store")
    grid = ["--tasks", TASK, "--methods", "dnc_ppo", "--penalties", "0.1", "--seeds", "0", "--budget", "smoke",
            "--num-cpus", "1", "--no-report"]
    ray.init(num_cpus=1, include_dashboard=False, _temp_dir=temp_dir, log_to_driver=False)
    try:
        assert main([*grid, "--iterations", "4", "--out", str(tmp_path / "a"), "--resume", first,
                     "--keep-resume-state"]) == 0
        done = TrialStore(first, trial_key(config("dnc_ppo"))).state()
        assert done.finished and done.iteration == 4  # kept: the grid ran with --keep-resume-state
        assert main([*grid, "--iterations", "8", "--out", str(tmp_path / "b"), "--resume", second,
                     "--continue-from", first]) == 0
    finally:
        ray.shutdown()
        shutil.rmtree(temp_dir, ignore_errors=True)
    rows = _progress(str(tmp_path / "b"))
    # the first grid's evaluations, then the second's from its iteration 4 on: one curve of 8 iterations
    assert rows["iteration"].tolist() == [0, 2, 4, 6, 8]
    assert rows["eval_return"].tolist()[:3] == pytest.approx([row["eval_return"] for row in done.rows])
    assert rows["timesteps"].iloc[-1] == 8 * 4 * 64
    assert rows["wall_time_s"].is_monotonic_increasing
    assert rows["replayed"].tolist() == [True, True, True, False, False]
