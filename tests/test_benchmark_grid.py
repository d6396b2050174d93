"""The benchmark grid on Ray Tune at the smoke budget: console, report, resume and failing trials.

One grid (TRPO and DnC on Pendulum-v1, 2 seeds, DnC also with an invalid penalty that makes its trials raise)
is run once per module and shared by the tests, since starting Ray takes a while: first as the command a user
types (its console output is checked), then resumed twice in this process.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from collections.abc import Sequence

import matplotlib.image
import numpy as np
import pandas as pd
import pytest

# ray[tune] and matplotlib come with the test extras: a missing one must fail here, not skip the grid tests.
from sb3_dnc.benchmark.__main__ import main, run_parser
from sb3_dnc.benchmark.budgets import BUDGETS, PAPER_TASKS, REFERENCE_CONTEXTS, SMOKE_DEFAULT
from sb3_dnc.benchmark.grid import GridSpec, cells, run_grid
from sb3_dnc.benchmark.progress import GridProgress
from sb3_dnc.benchmark.trial import MARKER_FILE

TASK = "Pendulum-v1"
ARGS = ["--tasks", TASK, "--methods", "trpo", "dnc", "--penalties", "0.1", "-1", "--seeds", "0", "1",
        "--budget", "smoke", "--num-cpus", "2"]


def _invocations(out: str) -> dict[str, int]:
    """Starts of the trainable per trial folder (one marker line each)."""
    counts = {}
    for root, _, files in os.walk(os.path.join(out, "grid")):
        if MARKER_FILE in files:
            with open(os.path.join(root, MARKER_FILE)) as handle:
                counts[os.path.basename(root)] = len(handle.readlines())
    return counts


def _run_grids(out: str, temp_dir: str) -> dict:
    """
    The grid as a command (its own Ray), then in this process the same command again (a resume of the
    finished grid) and a resume with --restart-errored.
    """
    import ray

    command = [sys.executable, "-m", "sb3_dnc.benchmark", *ARGS, "--out", out, "--ray-temp-dir", temp_dir]
    console = subprocess.run(command, capture_output=True, text=True, timeout=900)
    assert console.returncode == 0, console.stdout[-3000:] + console.stderr[-3000:]
    ray.init(num_cpus=2, include_dashboard=False, _temp_dir=temp_dir, log_to_driver=False)
    try:
        first = _invocations(out)
        trials_first = pd.read_csv(os.path.join(out, "report", "trials.csv"))["trial_id"].tolist()
        assert main([*ARGS, "--out", out]) == 0  # the same command again resumes the finished grid
        resumed = _invocations(out)
        assert main([*ARGS, "--out", out, "--restart-errored", "--no-report"]) == 0
        restarted = _invocations(out)
    finally:
        ray.shutdown()
    return {"out": out, "first": first, "trials_first": trials_first, "resumed": resumed, "restarted": restarted,
            "console": console.stdout + console.stderr}


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    """
    The grid's folder and the trainable's invocation counts after each of the three runs.

    Under pytest-xdist every worker asks for it: the first runs the grids, the others wait on the lock and reuse them.
    """
    from filelock import FileLock

    base = tmp_path_factory.getbasetemp()  # under xdist its parent is common to all workers of this session
    shared = base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base
    summary = shared / "benchmark_grid.json"
    with FileLock(str(shared / "benchmark_grid.lock")):
        if not summary.is_file():
            out, temp_dir = str(shared / "benchmark_grid"), str(shared / "benchmark_ray")
            summary.write_text(json.dumps(_run_grids(out, temp_dir)))
    return json.loads(summary.read_text())


def _parse_table(markdown: str, heading: str) -> pd.DataFrame:
    """The Markdown table after ``heading`` as a frame of strings (rows by their first column)."""
    block = markdown.split(heading, 1)[1].strip().split("\n\n", 1)[0]
    lines = [line for line in block.splitlines() if line.startswith("|")]
    header = [cell.strip() for cell in lines[0].strip("|").split("|")]
    rows = [[cell.strip() for cell in line.strip("|").split("|")] for line in lines[2:]]
    return pd.DataFrame(rows, columns=header).set_index(header[0])


def test_report_tables_and_plots(grid):
    report = os.path.join(grid["out"], "report")
    for name in ("report.md", "curves.csv", "summary.csv", "trials.csv", f"curves_{TASK}.png"):
        assert os.path.getsize(os.path.join(report, name)) > 0, name
    with open(os.path.join(report, "report.md")) as handle:
        markdown = handle.read()
    returns = _parse_table(markdown.split("## Overall performance (Table 1)", 1)[1], "Final average return")
    assert list(returns.index) == ["TRPO", "DnC"]
    assert list(returns.columns) == [TASK]
    penalties = _parse_table(markdown.split("## Overall performance (Table 1)", 1)[1], "Best penalty")
    assert penalties.loc["DnC", TASK] == "0.1" and penalties.loc["TRPO", TASK] == "–"

    # Recompute every cell from the raw curves: the last evaluation of each finished trial, mean and sd over seeds;
    # Table 1's return is the one with sampled actions, the mean actions' follows it
    mean_actions = _parse_table(markdown.split("## Overall performance (Table 1)", 1)[1],
                                "Final average return with mean actions")
    curves = pd.read_csv(os.path.join(report, "curves.csv"))
    curves = curves[curves["status"] == "TERMINATED"]
    assert set(curves["seed"]) == {0, 1} and curves["iteration"].max() == 4
    finals = curves.sort_values("iteration").groupby(["label", "seed"]).tail(1)
    for shown, column in ((returns, "eval_return_stochastic"), (mean_actions, "eval_return")):
        for label in ("TRPO", "DnC"):
            values = finals[finals["label"] == label][column]
            assert len(values) == 2
            mean, sd = (float(x) for x in re.findall(r"-?\d+\.\d+", shown.loc[label, TASK]))
            assert mean == pytest.approx(values.mean(), abs=0.06)
            assert sd == pytest.approx(values.std(ddof=1), abs=0.06)
    # the two evaluations score different actions on the same episodes
    assert (finals["eval_return_stochastic"] != finals["eval_return"]).all()


def test_failing_trials_are_recorded_and_the_others_finish(grid):
    trials = pd.read_csv(os.path.join(grid["out"], "report", "trials.csv"))
    failed = trials[trials["status"] == "ERROR"]
    assert len(trials) == 6
    assert sorted(failed["penalty"]) == [-1.0, -1.0] and (failed["method"] == "dnc").all()
    assert failed["error"].str.contains("penalty").all()
    assert (trials[trials["penalty"] >= 0]["status"] == "TERMINATED").all()
    with open(os.path.join(grid["out"], "report", "report.md")) as handle:
        assert "## Failed trials" in handle.read()


def test_resume_skips_finished_and_failed_trials(grid):
    assert len(grid["first"]) == 6 and set(grid["first"].values()) == {1}
    assert grid["resumed"] == grid["first"]  # nothing was started again
    trials = pd.read_csv(os.path.join(grid["out"], "report", "trials.csv"))
    assert sorted(trials["trial_id"]) == sorted(grid["trials_first"])


def test_restart_errored_reruns_only_the_failed_trials(grid):
    counts = grid["restarted"]
    # Tune restarts an errored trial under a new trial id, hence in a new folder; the finished ones stay as they were.
    new = {name for name in counts if name not in grid["first"]}
    assert len(new) == 2 and all("p-1" in name for name in new)
    assert {name: counts[name] for name in grid["first"]} == grid["first"]


def test_a_different_grid_in_the_same_folder_is_refused(grid):
    spec = GridSpec(tasks=[TASK], methods=["trpo"], penalties=[0.1], seeds=[0], budget="smoke")
    with pytest.raises(ValueError, match="another grid"):
        run_grid(spec, grid["out"])


def test_cells_sweep_penalties_only_where_there_is_one():
    spec = GridSpec(tasks=[TASK], methods=["trpo", "unconstrained_dnc", "dnc"], penalties=[0.1, 1.0],
                    partitions=["kmeans2", "kmeans4", "grid4"], ablations=["final_local", "no_distillation"])
    got = {(c["method"], c["penalty"], c["partition_name"], c["evaluate"]) for c in cells(spec)}
    assert ("trpo", 0.0, "none", "central") in got and ("unconstrained_dnc", 0.0, "kmeans4", "central") in got
    assert {c for c in got if c[0] == "dnc" and c[3] == "central"} == {
        ("dnc", p, part, "central") for p in (0.1, 1.0) for part in ("kmeans2", "kmeans4", "grid4")}
    assert {c for c in got if c[3] == "local_ensemble"} == {
        (m, p, "kmeans4", "local_ensemble") for m in ("dnc", "dnc_no_distillation") for p in (0.1, 1.0)}
    assert len(got) == 2 + 6 + 4


def test_partition_and_oracle_tables_appear_when_run():
    from sb3_dnc.benchmark.report import markdown, row_label, summarize

    rows = []
    cells_run = [("dnc", "kmeans4", "central"), ("dnc", "kmeans2", "central"), ("dnc", "grid4", "central"),
                 ("dnc", "kmeans4", "local_ensemble"), ("dnc_no_distillation", "kmeans4", "local_ensemble"),
                 ("trpo", "none", "central")]
    for i, (method, partition, evaluate) in enumerate(cells_run):
        for penalty in (0.1, 1.0):
            for seed in (0, 1):
                rows.append(dict(task="Lobbing-v0", method=method, label=row_label(method, partition, evaluate),
                                 penalty=penalty, partition_name=partition, evaluate=evaluate, seed=seed,
                                 status="TERMINATED", final_return=10.0 * i + penalty + seed, final_success_rate=0.5,
                                 final_metric=0.3, error=""))
    text = markdown(pd.DataFrame(rows), summarize(pd.DataFrame(rows)))
    partitions = _parse_table(text.split("## Partitions (Appendix C)", 1)[1], "Final average return")
    assert list(partitions.index) == ["2 Contexts", "4 Contexts", "4 Contexts (Manual)"]
    assert partitions.loc["2 Contexts", "Lobbing-v0"] == "11.5 ± 0.71"  # best penalty 1.0: seeds 11.0 and 12.0
    final_local = _parse_table(text.split("### Final local policies", 1)[1], "Final average return")
    assert list(final_local.index) == ["Final Global Policy (DnC)", "Final Local Policies"]
    no_distillation = _parse_table(text.split("### No distillation", 1)[1], "Final average return")
    assert no_distillation.loc["No Distillation", "Lobbing-v0"] == "41.5 ± 0.71"


def test_every_evaluation_of_a_seed_plays_the_same_episodes():
    from sb3_dnc.benchmark.trial import TrialSettings, build_model, evaluate, make_eval_env

    def settings(seed: int) -> TrialSettings:
        cell = {"method": "trpo", "penalty": 0.0, "n_contexts": 1, "partition": None, "evaluate": "central",
                "partition_name": "none"}
        return TrialSettings.from_config({"cell": cell, "task": TASK, "seed": seed, "budget": "smoke"})

    model = build_model(settings(0), None)  # deterministic actions: the return depends on the episodes only
    eval_env = make_eval_env(settings(0))
    first = evaluate(model, eval_env, settings(0))["eval_return"]
    assert evaluate(model, eval_env, settings(0))["eval_return"] == first  # the env's RNG does not move on
    assert evaluate(model, make_eval_env(settings(0)), settings(0))["eval_return"] == first  # any trial of seed 0
    # Another seed draws other initial states (Pendulum's angle and speed are random), so other returns.
    assert evaluate(model, make_eval_env(settings(1)), settings(1))["eval_return"] != first


def test_report_keeps_only_the_selected_tasks():
    from sb3_dnc.benchmark.report import select_tasks

    trials = pd.DataFrame({"task": ["A-v0", "B-v0", "A-v0"], "seed": [0, 0, 1]})
    curves = pd.DataFrame({"task": ["B-v0", "A-v0", "A-v0", "B-v0"], "iteration": [0, 0, 2, 2]})
    kept_trials, kept_curves = select_tasks(trials, curves, ["A-v0"])
    assert kept_trials["seed"].tolist() == [0, 1]
    assert kept_curves["iteration"].tolist() == [0, 2] and set(kept_curves["task"]) == {"A-v0"}
    assert select_tasks(trials, curves, None)[0] is trials
    with pytest.raises(ValueError, match=r"C-v0.*they ran"):
        select_tasks(trials, curves, ["C-v0"])


@pytest.mark.parametrize("method", ["trpo", "dnc", "ppo", "dnc_ppo"])
def test_checkpoint_round_trip_continues_the_trial(method, tmp_path):
    import numpy as np

    from sb3_dnc.benchmark.trial import (
        TrialSettings,
        build_model,
        evaluate,
        load_checkpoint,
        make_eval_env,
        model_iterations,
        save_checkpoint,
    )

    config = {"cell": {"method": method, "penalty": 0.1, "n_contexts": 4, "partition": None, "evaluate": "central",
                       "partition_name": "kmeans4"}, "task": TASK, "seed": 0, "budget": "smoke"}
    settings = TrialSettings.from_config(config)
    model = build_model(settings, None)
    model.learn(2 * settings.schedule.samples_per_iteration)
    save_checkpoint(model, str(tmp_path))
    restored = load_checkpoint(settings, str(tmp_path), None)
    assert model_iterations(restored, settings) == 2
    obs = make_eval_env(settings).reset()
    stats = model.get_vec_normalize_env()
    np.testing.assert_allclose(restored.get_vec_normalize_env().obs_rms.mean, stats.obs_rms.mean)
    np.testing.assert_allclose(restored.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    assert np.isfinite(evaluate(restored, make_eval_env(settings), settings)["eval_return"])
    restored.learn(settings.schedule.samples_per_iteration, reset_num_timesteps=False)
    assert model_iterations(restored, settings) == 3


def test_console_prints_one_line_per_evaluation_and_failure(grid):
    lines = grid["console"].splitlines()
    assert len(lines) <= 20, grid["console"]
    assert not any("╭" in line or "Trial status" in line for line in lines), grid["console"]  # no Tune tables
    trials = pd.read_csv(os.path.join(grid["out"], "report", "trials.csv"))
    curves = pd.read_csv(os.path.join(grid["out"], "report", "curves.csv"))
    budget = REFERENCE_CONTEXTS * SMOKE_DEFAULT.steps_per_context * SMOKE_DEFAULT.iterations
    for trial in trials.itertuples():
        name = os.path.basename(trial.path)  # the trial's folder is named like the trial
        mine = [line for line in lines if line.startswith(f"{name} ")]
        if trial.status == "ERROR":
            assert len(mine) == 1 and "FAILED: ValueError" in mine[0] and "penalty" in mine[0], mine
            continue
        evaluations = curves[curves["trial_id"] == trial.trial_id].sort_values("iteration")
        assert len(mine) == len(evaluations) == 3, mine
        samples = [int(re.search(r"samples ([\d,]+)/", line).group(1).replace(",", "")) for line in mine]
        assert samples == evaluations["timesteps"].tolist()
        returns = [float(re.search(r"return (-?[\d.]+)", line).group(1)) for line in mine]
        assert returns == pytest.approx(evaluations["eval_return"].tolist(), abs=0.006)
        assert all(f"/{budget:,} " in line and "elapsed " in line and "grid ETA " in line for line in mine)
        events = [files for _, _, files in os.walk(os.path.join(grid["out"], "grid", name, "tensorboard"))]
        assert any(f.startswith("events.out.tfevents") for files in events for f in files), name
    (tensorboard,) = [line for line in lines if line.startswith("TensorBoard:")]
    assert f"--logdir {os.path.join(os.path.abspath(grid['out']), 'grid')} " in tensorboard
    assert "6 trials: 4 finished, 2 failed" in lines


class FakeTrial:
    """The attributes of a Tune trial that the progress lines read."""

    def __init__(self, trial_id: str, status: str, samples_done: int | None = None, method: str = "x") -> None:
        self.trial_id, self.status, self.config = trial_id, status, {"samples": 1000, "cell": {"method": method}}
        self.has_reported_at_least_once = samples_done is not None
        self.last_result = {"timesteps": samples_done}

    def __str__(self) -> str:
        return f"trial_{self.trial_id}"


def progress_at(now: list[float]):
    import io

    stream = io.StringIO()
    progress = GridProgress(lambda config: config["samples"], stream=stream, clock=lambda: now[0])
    progress.setup()
    return progress, stream


def test_progress_line_and_eta_count_from_this_run():
    now = [100.0]
    progress, stream = progress_at(now)
    # a trial finished in an earlier run, one running, one waiting
    trials = [FakeTrial("a", "TERMINATED", 1000), FakeTrial("b", "RUNNING"), FakeTrial("c", "PENDING")]
    progress.on_step_begin(0, trials)
    progress.on_trial_start(0, trials, trials[1])
    now[0] = 110.0
    progress.on_trial_result(1, trials, trials[1], {"timesteps": 500, "eval_return": -12.5})
    header, line = stream.getvalue().splitlines()
    assert header == "3 trials: 1 finished, 0 failed, 2 to run"
    # b: 500 samples in 10 s (the finished trial's 1000 do not count), 500 left take 10 s; then c's 1000 at b's rate
    assert line == "trial_b  samples 500/1,000  return -12.50  elapsed 0:00:10  grid ETA 0:00:30"
    # trial c resumes from its store: its replayed 400 samples were simulated before, not at this command's rate
    progress.on_trial_start(1, trials, trials[2])
    trials[2].status = "RUNNING"
    progress.on_trial_result(1, trials, trials[2], {"timesteps": 400, "eval_return": -3.0, "replayed": True})
    now[0] = 120.0
    progress.on_trial_result(1, trials, trials[2], {"timesteps": 600, "eval_return": -2.0, "replayed": False})
    replayed, live = stream.getvalue().splitlines()[2:]
    assert replayed == "trial_c  samples 400/1,000  return -3.00  (from the resume state)"
    # c: 200 samples in 10 s, 400 left take 20 s; b's 10 s since its report at 110 have passed
    assert live == "trial_c  samples 600/1,000  return -2.00  elapsed 0:00:20  grid ETA 0:00:20"


def test_eta_schedules_waiting_trials_at_their_methods_rates():
    now = [0.0]
    progress, stream = progress_at(now)
    trials = [FakeTrial("a", "RUNNING", method="x"), FakeTrial("b", "RUNNING", method="y"),
              FakeTrial("c", "PENDING", method="x"), FakeTrial("d", "PENDING", method="y")]
    progress.on_step_begin(0, trials)
    for trial in trials[:2]:
        progress.on_trial_start(0, trials, trial)
    now[0] = 10.0
    progress.on_trial_result(1, trials, trials[0], {"timesteps": 500, "eval_return": 0.0})
    # only x measured (50/s): every trial at it; a ends at 10 s, b at 20, c in a's place at 30, d in b's at 40
    assert stream.getvalue().splitlines()[-1].endswith("grid ETA 0:00:40")
    progress.on_trial_result(1, trials, trials[1], {"timesteps": 100, "eval_return": 0.0})
    # y at 10/s: a ends at 10 s and b at 90; c takes a's place (10 + 20 = 30), d then c's (30 + 100 = 130),
    # where one rate over all the samples (600 in 10 s) would say 3,400 / 60 = 57 s
    assert stream.getvalue().splitlines()[-1].endswith("grid ETA 0:02:10")


def test_eta_starts_a_waiting_trial_from_its_checkpoint():
    import io

    now = [0.0]
    stream = io.StringIO()
    starts = {"b": 600}  # b continues from a checkpoint at 600 of its 1,000 samples (another grid's store)
    progress = GridProgress(lambda config: config["samples"], stream=stream, clock=lambda: now[0],
                            start_samples=lambda config: starts.get(config["id"], 0))
    trials = [FakeTrial("a", "RUNNING"), FakeTrial("b", "PENDING")]
    for trial in trials:
        trial.config["id"] = trial.trial_id
    progress.on_step_begin(0, trials)
    progress.on_trial_start(0, trials, trials[0])
    now[0] = 10.0
    progress.on_trial_result(1, trials, trials[0], {"timesteps": 500, "eval_return": 0.0})
    # a at 50/s ends at 10 s; b's 400 samples left then take 8 s in a's place (from 0 it would say 0:00:30)
    assert stream.getvalue().splitlines()[-1].endswith("grid ETA 0:00:18")


def test_a_trials_start_samples_come_from_its_store_or_the_one_it_continues(tmp_path):
    from sb3_dnc.benchmark.grid import trial_start_samples
    from sb3_dnc.benchmark.resume import TrialState, TrialStore
    from sb3_dnc.benchmark.trial import trial_key

    own, other = str(tmp_path / "own"), str(tmp_path / "other")
    config = {"cell": {"method": "trpo", "penalty": 0.0, "n_contexts": 4, "partition": None, "evaluate": "central",
                       "partition_name": "none"}, "task": TASK, "seed": 0, "budget": "smoke",
              "resume_dir": own, "continue_from": other}
    assert trial_start_samples(config) == 0
    # the smoke budget on Pendulum-v1: 4 contexts' worth of 64 steps, 256 samples an iteration
    TrialStore(other, trial_key(config)).save(TrialState(3), None)
    assert trial_start_samples(config) == 3 * 256
    TrialStore(own, trial_key(config)).save(TrialState(5), None)  # the grid's own checkpoint comes first
    assert trial_start_samples(config) == 5 * 256


def _options_without_help(help_text: str) -> list[str]:
    """Option lines of an argparse help text that have no help text beside or below them."""
    lines = help_text.splitlines()
    missing = []
    for i, line in enumerate(lines):
        if re.match(r"^  -", line) and not re.search(r"\S\s{2,}\S", line.strip()):
            following = lines[i + 1] if i + 1 < len(lines) else ""
            if not re.match(r"^\s{6,}\S", following) or re.match(r"^  -", following):
                missing.append(line.strip())
    return missing


def test_help_explains_options_budgets_and_subcommands():
    text = run_parser().format_help()
    assert not _options_without_help(text), _options_without_help(text)
    flat = " ".join(text.split())
    assert "(default: [0.01, 0.1, 1.0])" in flat and "(default: cpu)" in flat and "(default: [0, 1, 2, 3, 4])" in flat
    assert "report OUT" in flat and "plot FOLDER" in flat
    for name, table in BUDGETS.items():
        if name == "long":  # stated per task: each task's samples per trial
            for task, budget in table.items():
                assert f"{task} {REFERENCE_CONTEXTS * budget.steps_per_context * budget.iterations:,}" in flat
            continue
        budgets = [table.get(task, SMOKE_DEFAULT) for task in PAPER_TASKS]
        samples = sorted({REFERENCE_CONTEXTS * b.steps_per_context * b.iterations for b in budgets})
        span = f"{samples[0]:,}" if len(samples) == 1 else f"{samples[0]:,} to {samples[-1]:,}"
        assert f"{name} " in flat and f"{span} samples per trial" in flat, (name, span)


def test_report_says_n_a_for_a_single_seed():
    from sb3_dnc.benchmark.report import markdown, summarize

    rows = [dict(task="Lobbing-v0", method="trpo", label="TRPO", penalty=0.0, partition_name="none",
                 evaluate="central", seed=0, status="TERMINATED", final_return=12.0, final_success_rate=0.5,
                 final_metric=0.25, error="")]
    text = markdown(pd.DataFrame(rows), summarize(pd.DataFrame(rows)))
    returns = _parse_table(text.split("## Overall performance (Table 1)", 1)[1], "Final average return")
    assert returns.loc["TRPO", "Lobbing-v0"] == "12.0 ± n/a"


def test_an_interim_report_counts_the_unfinished_trials_at_their_latest_evaluation():
    from sb3_dnc.benchmark.report import counted, summarize

    def trial(seed: int, status: str, final_return: float | None) -> dict:
        return dict(task="Lobbing-v0", method="trpo", label="TRPO", penalty=0.0, partition_name="none",
                    evaluate="central", seed=seed, status=status, final_return=final_return, final_success_rate=0.0,
                    final_metric=1.0, final_timesteps=None if final_return is None else 100, error="")

    trials = pd.DataFrame([trial(0, "TERMINATED", 10.0), trial(1, "RUNNING", 4.0), trial(2, "PENDING", None)])
    final = summarize(trials)
    assert final["n"].tolist() == [1] and final["final_return_mean"].tolist() == [10.0] and not final["interim"].any()
    interim = summarize(trials, interim=True)  # the running trial counts, the one not yet evaluated does not
    assert interim["n"].tolist() == [2] and interim["final_return_mean"].tolist() == [7.0] and interim["interim"].all()
    curves = pd.DataFrame(dict(status=["TERMINATED", "RUNNING"], timesteps=[100, 50]))
    assert counted(curves, False).tolist() == [True, False] and counted(curves, True).tolist() == [True, True]


def test_plot_redraws_a_report_folder_at_page_width(tmp_path, capsys):
    rows = [dict(task="Lobbing-v0", label=label, penalty=0.1, status="TERMINATED", seed=seed, timesteps=t,
                 eval_return=t / 100 + seed + k, eval_success_rate=0.1 * k, eval_metric=1.0 - t / 1e4)
            for k, label in enumerate(["TRPO", "DnC"]) for seed in (0, 1) for t in (0, 500, 1000)]
    pd.DataFrame(rows).to_csv(tmp_path / "curves.csv", index=False)
    pd.DataFrame([dict(task="Lobbing-v0", label=label, penalty=0.1, best=True) for label in ("TRPO", "DnC")]).to_csv(
        tmp_path / "summary.csv", index=False)
    assert main(["plot", str(tmp_path)]) == 0
    png = tmp_path / "curves_Lobbing-v0.png"
    assert capsys.readouterr().out.split() == [str(png)]
    height, width, _ = matplotlib.image.imread(png).shape
    assert width == 800 and height > width  # panels stacked at a page's width, not side by side
    with pytest.raises(SystemExit):
        main(["plot", str(tmp_path / "nothing")])
    assert "not a report folder" in capsys.readouterr().err


def test_legend_columns_fit_the_figure_width():
    from sb3_dnc.benchmark.report import legend_columns

    assert legend_columns(["TRPO", "DnC", "Distral", "Unconstrained", "Centralized DnC"]) == 3
    # 3 columns of 4 rows would be 20 + 46 + 21 characters wide (longest label + 5 each), 2 of 5 rows 20 + 46
    labels = ["DnC", "Distral", "Centralized DnC", "TRPO", "Unconstrained", "DnC without distillation [local ensemble]",
              "DnC [local ensemble]", "DnC (4 Contexts (Manual))", "DnC (2 Contexts)", "DnC (8 Contexts)"]
    assert legend_columns(labels) == 2
    assert legend_columns(["x" * 80, "y"]) == 1 and legend_columns(["TRPO"]) == 1


def test_report_says_which_methods_rise_above_the_untrained_policy():
    from sb3_dnc.benchmark.report import markdown, summarize

    # untrained 1, 2, 3 (sd 1) in both; DnC ends at 5, 6, 7 (gain 4 > sd 1), TRPO at 1.5, 2.5, 3.5 (gain 0.5).
    rows = [dict(task="Lobbing-v0", method=method, label=label, penalty=0.1 if method == "dnc" else 0.0,
                 partition_name="kmeans4" if method == "dnc" else "none", evaluate="central", seed=seed,
                 status="TERMINATED", final_return=final + seed, untrained_return=1.0 + seed, final_success_rate=0.0,
                 final_metric=0.0, error="")
            for method, label, final in (("dnc", "DnC", 5.0), ("trpo", "TRPO", 1.5)) for seed in (0, 1, 2)]

    def text_of(rows: list[dict]) -> str:
        return markdown(pd.DataFrame(rows), summarize(pd.DataFrame(rows)))

    table = _parse_table(text_of(rows).split("## Against the untrained policy", 1)[1], "at least 3 seeds.").set_index("Method")
    assert table.loc["DnC", "rises by more than the sds"] == "yes"
    assert table.loc["TRPO", "rises by more than the sds"] == "no"
    assert table.loc["DnC", "untrained"] == "2.00 ± 1.00" and table.loc["DnC", "gain"] == "4.00"
    assert "| Lobbing-v0 | DnC | TRPO | 3.50 | 1.00 | 1.00 | 3 | yes |" in text_of(rows)  # means 6 and 2.5
    two_seeds = [row for row in rows if row["seed"] < 2]  # the same gain with 2 seeds is not enough
    text = text_of(two_seeds)
    assert "| Lobbing-v0 | DnC | 1.50 ± 0.71 | 5.50 ± 0.71 | 4.00 | 2 | no |" in text


def test_report_sets_the_central_policy_against_its_local_ensemble():
    from sb3_dnc.benchmark.report import markdown, summarize

    # DnC's central policy 4, 5, 6 against its ensemble 6, 8, 10; TRPO has no ensemble and gets no row
    rows = [dict(task="Pusher-v5", method=method, label=label, penalty=0.1, partition_name="kmeans4" if ours else "none",
                 evaluate="central", seed=seed, status="TERMINATED", final_return=4.0 + seed, final_success_rate=0.0,
                 final_metric=0.0, error="", final_ensemble_return=6.0 + 2 * seed if ours else float("nan"),
                 final_central_std=0.5 if ours else float("nan"), final_local_std=0.25 if ours else float("nan"))
            for method, label, ours in (("dnc", "DnC", True), ("trpo", "TRPO", False)) for seed in (0, 1, 2)]
    text = markdown(pd.DataFrame(rows), summarize(pd.DataFrame(rows), select_on="mean"))
    section = text.split("## The central policy against its local ensemble", 1)[1]
    table = _parse_table(section, "evaluation episodes.").reset_index().set_index("Method")
    assert list(table.index) == ["DnC"]
    assert table.loc["DnC", "central, mean"] == "5.00 ± 1.00" and table.loc["DnC", "ensemble, mean"] == "8.00 ± 2.00"
    assert table.loc["DnC", "central std"] == "0.50 ± 0.00" and table.loc["DnC", "pairwise KL"] == "n/a ± n/a"


def test_a_resumed_trial_counts_its_time_on_from_the_checkpoint(tmp_path):
    import time

    from sb3_dnc.benchmark.trial import TrialClock

    assert TrialClock().reading()["wall_time_s"] < 5.0  # a new trial starts at 0
    assert TrialClock.resume(str(tmp_path)).reading()["wall_time_s"] < 5.0  # a checkpoint without a clock too
    TrialClock.save({"wall_time_s": 1000.0, "cpu_time_s": 400.0}, str(tmp_path))
    clock = TrialClock.resume(str(tmp_path))
    cpu_before = time.process_time()
    first = clock.reading()
    sum(i * i for i in range(300_000))  # spend some CPU time
    time.sleep(0.05)
    second = clock.reading()
    # wall: the checkpoint's 1000 s plus this process's time since the resume, not since 0
    assert 1000.0 <= first["wall_time_s"] < 1005.0 and second["wall_time_s"] - first["wall_time_s"] >= 0.05
    # CPU: the checkpoint's 400 s plus this process's CPU time
    assert first["cpu_time_s"] == pytest.approx(400.0 + cpu_before, abs=0.5)
    assert second["cpu_time_s"] > first["cpu_time_s"]


def test_every_trial_stores_the_rows_and_clock_it_reported(grid):
    from sb3_dnc.benchmark.resume import TrialStore

    finished = 0
    for trial in sorted(os.listdir(os.path.join(grid["out"], "grid"))):
        folder = os.path.join(grid["out"], "grid", trial)
        if not os.path.isfile(os.path.join(folder, "progress.csv")) or os.path.getsize(
                os.path.join(folder, "progress.csv")) == 0:
            continue  # the failing trials never report
        progress = pd.read_csv(os.path.join(folder, "progress.csv"))
        key = trial.rsplit("_", 2)[0]  # the trial's name less Tune's id
        state = TrialStore(os.path.join(grid["out"], "resume"), key).state()
        # the store's rows are the ones Tune recorded, with the times a continued trial counts on from
        assert state.finished and [row["iteration"] for row in state.rows] == progress["iteration"].tolist()
        assert [row["wall_time_s"] for row in state.rows] == pytest.approx(progress["wall_time_s"].tolist())
        assert [row["cpu_time_s"] for row in state.rows] == pytest.approx(progress["cpu_time_s"].tolist())
        assert progress["wall_time_s"].is_monotonic_increasing and progress["cpu_time_s"].is_monotonic_increasing
        finished += 1
    assert finished == 4  # trpo and dnc at penalty 0.1, seeds 0 and 1


def _curve_rows(method: str, label: str, seeds: Sequence[int], points: dict[int, Sequence[float]],
                task: str = "Lobbing-v0") -> list[dict]:
    """Curve rows of one method: ``points`` maps samples to the return of each seed (success and metric derived)."""
    ours = method == "dnc"
    return [dict(task=task, method=method, label=label, penalty=0.1 if ours else 0.0, step_size=float("nan"),
                 partition_name="kmeans4" if ours else "none", evaluate="central", configuration="paper", seed=seed,
                 status="TERMINATED", trial_id=f"{method}{seed}", timesteps=samples, eval_return=returns[i],
                 eval_return_stochastic=returns[i], eval_success_rate=returns[i] / 100, eval_metric=10 - returns[i],
                 wall_time_s=samples * (seed + 1) / 10.0 if samples else 1.0)
            for samples, returns in points.items() for i, seed in enumerate(seeds) if i < len(returns)]


def _trials_of(curves: pd.DataFrame) -> pd.DataFrame:
    last = curves.sort_values("timesteps").groupby("trial_id").last().reset_index()
    return last.assign(final_return=last["eval_return"], final_return_stochastic=last["eval_return_stochastic"],
                       final_success_rate=last["eval_success_rate"], final_metric=last["eval_metric"],
                       final_timesteps=last["timesteps"], error="")


def test_report_sets_dnc_against_its_baseline_at_every_evaluation():
    from sb3_dnc.benchmark.report import markdown, summarize

    # at 100 samples DnC 4, 5, 6 (sd 1) against TRPO 1, 2, 3 (sd 1): gap 3 > 1; at 200 DnC 10, 11 (seeds 0 and 1 so
    # far) against TRPO 1, 5, 9; at 300 TRPO alone, which the table leaves out
    curves = pd.DataFrame(_curve_rows("dnc", "DnC", (0, 1, 2), {0: (0, 0, 0), 100: (4, 5, 6), 200: (10, 11)})
                          + _curve_rows("trpo", "TRPO", (0, 1, 2), {0: (0, 0, 0), 100: (1, 2, 3), 200: (1, 5, 9),
                                                                   300: (2, 2, 2)}))
    trials = _trials_of(curves)
    text = markdown(trials, summarize(trials), curves=curves)
    section = text.split("## DnC against its baseline at every evaluation", 1)[1].split("##", 1)[0]
    lines = [line for line in section.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert len(lines) == 3  # 0, 100 and 200 samples: the ones both were evaluated at
    assert lines[1] == ("| 100 | 3 | 5.00 ± 1.00 | 2.00 ± 1.00 | 0.05 ± 0.01 | 0.02 ± 0.01 | 5.00 ± 1.00 | "
                        "8.00 ± 1.00 | yes |")
    # at 200 DnC has seeds 0 and 1 only: paired with TRPO's seeds 0 and 1 (1, 5: 3 ± 2.83), not its three (5 ± 4);
    # a gap of 7.5 with 2 seeds is not a verdict
    assert lines[2].startswith("| 200 | 2 | 10.5 ± 0.71 | 3.00 ± 2.83 |") and lines[2].endswith("| no |")
    assert lines[0].endswith("| no |")  # equal at 0 samples
    assert "DnC against TRPO" in section and "| DnC distance_to_target | TRPO distance_to_target |" in section


def test_report_gives_each_methods_samples_per_second():
    from sb3_dnc.benchmark.report import markdown, summarize

    # seed s's clock reads samples (s + 1) / 10 s: 10, 5 and 3.33 samples per second at every evaluation
    curves = pd.DataFrame(_curve_rows("dnc", "DnC", (0, 1, 2), {0: (0, 0, 0), 3600: (1, 1, 1)})
                          + _curve_rows("trpo", "TRPO", (0,), {0: (0,), 7200: (1,)}))
    trials = _trials_of(curves)
    text = markdown(trials, summarize(trials), curves=curves)
    section = text.split("## Samples per second", 1)[1]
    rates = np.array([10.0, 5.0, 10 / 3])
    hours = 3600 * np.arange(1, 4) / 10 / 3600
    assert (f"| Lobbing-v0 | DnC | {rates.mean():.0f} ± {rates.std(ddof=1):.0f} | {hours.mean():.2f} ± "
            f"{hours.std(ddof=1):.2f} | 3,600 | 3 |") in section
    assert "| Lobbing-v0 | TRPO | 10 ± n/a | 0.20 ± n/a | 7,200 | 1 |" in section
    assert "## Samples per second" not in markdown(trials, summarize(trials))  # no curves, no clocks to read


def test_a_cells_curves_are_its_own_penalty_and_step_size():
    from sb3_dnc.benchmark.report import cell_curves

    # TRPO swept over two step sizes: the row selected at 0.01 draws and compares its own curve, not the mean of both
    curves = pd.DataFrame([dict(task="Lobbing-v0", label="TRPO", penalty=0.0, step_size=step, seed=0, status="TERMINATED",
                                timesteps=t, eval_return=step * 1000 + t) for step in (0.01, 0.02) for t in (0, 100)])
    row = pd.Series(dict(task="Lobbing-v0", label="TRPO", penalty=0.0, step_size=0.01))
    assert cell_curves(curves, row, interim=False)["eval_return"].tolist() == [10.0, 110.0]
    unswept = row.drop("step_size")  # a budget's step size (none swept): every row of the cell
    assert len(cell_curves(curves, unswept, interim=False)) == 4
    assert cell_curves(curves, row.replace({"Lobbing-v0": "Pusher-v5"}), interim=False).empty
