"""Reports of a grid: the paper's tables (Table 1, Appendix C and D) in Markdown, learning curves and CSV.

Everything is read back from Tune's experiment folder (``ExperimentAnalysis`` / ``ResultGrid`` and the trials'
progress dataframes), so a report can be written at any time, also of an interrupted grid.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd

from sb3_dnc.benchmark.budgets import TASK_METRICS, resolve_task
from sb3_dnc.benchmark.grid import DEFAULT_PARTITION, TABLE1_METHODS, experiment_dir
from sb3_dnc.dnc.variants import VARIANTS
from sb3_dnc.methods import ABLATIONS, LEARNERS, METHODS, PARTITIONED_VARIANT, method_label, paper_learner, uses_penalty

PARTITION_NAMES = {"kmeans2": "2 Contexts", "kmeans4": "4 Contexts", "grid4": "4 Contexts (Manual)", "kmeans8": "8 Contexts"}
CONFIG_COLUMNS = ["budget", "configuration", "task", "method", "label", "penalty", "step_size", "partition_name",
                  "n_contexts", "evaluate", "seed"]
CURVE_COLUMNS = ["iteration", "timesteps", "eval_return", "eval_return_std", "eval_return_stochastic",
                 "eval_return_stochastic_std", "eval_success_rate", "eval_metric", "wall_time_s", "cpu_time_s",
                 "eval_ensemble_return", "eval_ensemble_return_stochastic", "eval_ensemble_success_rate",
                 "central_std", "local_std", "ensemble_to_central_kl", "pairwise_kl"]
FINAL_COLUMNS = {"eval_return": "final_return", "eval_return_stochastic": "final_return_stochastic",
                 "eval_success_rate": "final_success_rate", "eval_metric": "final_metric",
                 # a DnC trial's local ensemble on the same episodes, and the policies' diagnostics (trial.evaluate)
                 "eval_ensemble_return": "final_ensemble_return",
                 "eval_ensemble_return_stochastic": "final_ensemble_return_stochastic",
                 "eval_ensemble_success_rate": "final_ensemble_success_rate",
                 "central_std": "final_central_std", "local_std": "final_local_std",
                 "ensemble_to_central_kl": "final_ensemble_to_central_kl", "pairwise_kl": "final_pairwise_kl"}
UNTRAINED = "untrained_return"  # the trial's evaluation at 0 samples: the policy before any update
UNTRAINED_COLUMNS = {"eval_return": UNTRAINED, "eval_return_stochastic": f"{UNTRAINED}_stochastic"}
FINISHED = "TERMINATED"


def row_label(method: str, partition_name: str, evaluate: str, configuration: str = "paper") -> str:
    """
    The report's row name of a cell: the method, its partition if not the default, the evaluated policy and the
    configuration if not the paper's.

    :param method: METHODS key
    :param partition_name: key of ``grid.PARTITIONS`` ("none" for TRPO)
    :param evaluate: "central" or "local_ensemble"
    :param configuration: "paper" or "authors"
    :return: e.g. "DnC", "DnC (8 Contexts)", "DnC [local ensemble]", "DnC {authors}"
    """
    label = method_label(method)
    if partition_name not in ("none", DEFAULT_PARTITION):
        label += f" ({PARTITION_NAMES.get(partition_name, partition_name)})"
    if evaluate == "local_ensemble":
        label += " [local ensemble]"
    if configuration != "paper":
        label += f" {{{configuration}}}"
    return label


def load_grid(out: str) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    Every trial of the grid in ``out`` and every point of its learning curve.

    :param out: the grid's folder (the run's --out)
    :return: ``trials`` (one row per trial: config, status, error, final metrics) and ``curves`` (one row per
        evaluation: config and the reported metrics)
    """
    from ray.tune import ExperimentAnalysis, ResultGrid

    analysis = ExperimentAnalysis(experiment_dir(out))
    trial_rows, curve_frames = [], []
    for trial, result in zip(analysis.trials, ResultGrid(analysis)):
        row = _config_row(trial.config)
        row.update(trial_id=trial.trial_id, status=trial.status, path=result.path,
                   error=_first_line(result.error) if result.error else "")
        frame = result.metrics_dataframe
        if frame is not None and len(frame):
            frame = frame.reindex(columns=CURVE_COLUMNS).assign(trial_id=trial.trial_id, **row_without_id(row))
            curve_frames.append(frame)
            last = frame.iloc[-1]
            row.update({final: float(last[key]) for key, final in FINAL_COLUMNS.items()})
            row.update(final_iteration=int(last["iteration"]), final_timesteps=int(last["timesteps"]))
            first = frame.iloc[0]
            for column, untrained in UNTRAINED_COLUMNS.items():
                row[untrained] = float(first[column]) if int(first["timesteps"]) == 0 else np.nan
        trial_rows.append(row)
    trials = pd.DataFrame(trial_rows)
    curves = pd.concat(curve_frames, ignore_index=True) if curve_frames else pd.DataFrame(columns=CURVE_COLUMNS)
    return trials, curves


def row_without_id(row: dict) -> dict:
    return {key: row[key] for key in CONFIG_COLUMNS + ["status"]}


def _config_row(config: dict) -> dict:
    cell = config["cell"]
    configuration = config.get("configuration", "paper")  # grids before configurations ran the paper's
    step_size = cell.get("step_size")
    return {"budget": config["budget"], "configuration": configuration, "task": config["task"],
            "method": cell["method"],
            "label": row_label(cell["method"], cell["partition_name"], cell["evaluate"], configuration),
            "penalty": float(cell["penalty"]), "step_size": np.nan if step_size is None else float(step_size),
            "partition_name": cell["partition_name"], "n_contexts": int(cell["n_contexts"]),
            "evaluate": cell["evaluate"], "seed": int(config["seed"])}


def _first_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return next((line for line in reversed(text) if line.strip()), type(error).__name__)[:200]


SELECT_ON = ("sampled", "mean")  # the return the selection and comparisons use: sampled actions or mean actions


def summarize(trials: pd.DataFrame, select_on: str = "sampled", interim: bool = False) -> pd.DataFrame:
    """
    Mean, sd (over seeds, ddof=1; NaN for one seed, shown as "n/a") and count of the final metrics of the finished
    trials per (task, row, penalty, step size), with ``best`` marking, per (task, row), the penalty and step size
    of the highest mean final return (Section 6's selection), read from :func:`selection_column`.

    :param trials: from :func:`load_grid`
    :param select_on: "sampled" (the return with sampled actions, the authors' diagnostics; grids evaluated before
        it existed fall back to mean actions) or "mean" (with mean actions, which at small budgets separates the
        methods where the policies' noise swamps the sampled return)
    :param interim: also every unfinished trial that has evaluated, at its latest evaluation (an unfinished grid)
    :return: one row per (task, label, penalty, step size); ``summary.attrs["selection"]`` names the column used; its
        ``interim`` column says whether unfinished trials count
    """
    if select_on not in SELECT_ON:
        raise ValueError(f"Unknown select_on {select_on!r}; expected one of {list(SELECT_ON)}")
    done = trials[counted(trials, interim)] if len(trials) else trials
    if not len(done) or "final_return" not in done:
        return pd.DataFrame(columns=["task", "label", "penalty", "step_size", "n", "best"])
    done = done.assign(step_size=done["step_size"].fillna(-1.0) if "step_size" in done else -1.0)
    if "configuration" not in done:
        done = done.assign(configuration="paper")
    keys = ["task", "label", "configuration", "method", "partition_name", "evaluate", "penalty", "step_size"]
    rows = []
    for key, group in done.groupby(keys, sort=False):
        row = dict(zip(keys, key), n=len(group))
        for column in [*FINAL_COLUMNS.values(), *UNTRAINED_COLUMNS.values()]:
            values = group[column].astype(float) if column in group else pd.Series(np.nan, index=group.index)
            row[f"{column}_mean"] = values.mean()
            row[f"{column}_sd"] = values.std(ddof=1)  # NaN for a single seed: there is no spread to show
        rows.append(row)
    summary = pd.DataFrame(rows)
    summary["interim"] = interim
    summary["step_size"] = summary["step_size"].where(summary["step_size"] >= 0)  # -1 stood for the budget's
    stochastic = summary["final_return_stochastic_mean"]
    column = "final_return_stochastic" if select_on == "sampled" and stochastic.notna().any() else "final_return"
    summary.attrs["selection"] = column
    ranked = summary[f"{column}_mean"].fillna(-np.inf)
    best = ranked.groupby([summary["task"], summary["label"]]).idxmax()
    summary["best"] = False
    summary.loc[best.values, "best"] = True
    return summary


def counted(frame: pd.DataFrame, interim: bool) -> pd.Series:
    """Which trials (or curve rows) a report counts: the finished ones, and with ``interim`` every one evaluated."""
    finished = frame["status"] == FINISHED
    return finished | frame["timesteps" if "timesteps" in frame else "final_timesteps"].notna() if interim else finished


def selection_column(summary: pd.DataFrame) -> str:
    """The final return the selection and the comparisons use (:func:`summarize`'s ``select_on``)."""
    return summary.attrs.get("selection", "final_return")


def fmt(value: float) -> str:
    """A number with 1 decimal from 10 up, 2 below (as the paper's tables, a little finer for small values)."""
    if value is None or not np.isfinite(value):
        return "n/a"
    return f"{value:.1f}" if abs(value) >= 10 else f"{value:.2f}"


def table(summary: pd.DataFrame, rows: list[tuple[str, str]], tasks: list[str], column: str = "final_return",
          header: str = "Method") -> str:
    """
    A Markdown table in the paper's layout: rows methods, columns tasks, ``mean ± sd`` at the best penalty.

    :param summary: from :func:`summarize`
    :param rows: (row name shown, label in the summary)
    :param tasks: the columns
    :param column: "final_return", "final_success_rate", "final_metric" or "penalty" (the best penalty)
    :param header: the first column's header
    :return: the Markdown table
    """
    best = summary[summary["best"]] if len(summary) else summary
    n_max = int(best["n"].max()) if len(best) else 0
    lines = [f"| {header} | " + " | ".join(tasks) + " |", "|---|" + "---:|" * len(tasks)]
    for shown, label in rows:
        cells = []
        for task in tasks:
            match = best[(best["task"] == task) & (best["label"] == label)]
            cells.append(_cell(match.iloc[0], column, n_max) if len(match) else "–")
        lines.append(f"| {shown} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _cell(row: pd.Series, column: str, n_max: int) -> str:
    if column == "penalty":
        if np.isfinite(row.get("step_size", np.nan)):
            return f"D_KL {row['step_size']:g}"
        return f"{row['penalty']:g}" if uses_penalty(row["method"]) else "–"
    if not np.isfinite(row[f"{column}_mean"]):
        return "n/a"
    text = f"{fmt(row[f'{column}_mean'])} ± {fmt(row[f'{column}_sd'])}"
    return text if row["n"] >= n_max else f"{text} (n={int(row['n'])})"


def main_rows(summary: pd.DataFrame) -> list[tuple[str, str]]:
    """Table 1's rows: the methods at the default partition, central policy, in the paper's order."""
    order = [m for m in TABLE1_METHODS] + [m for m in METHODS if m not in TABLE1_METHODS]
    present = set(summary["label"]) if len(summary) else set()
    configurations = list(dict.fromkeys(summary["configuration"])) if "configuration" in summary else ["paper"]
    # baselines ("none") get the same label
    labels = [row_label(m, DEFAULT_PARTITION, "central", c) for c in configurations for m in order]
    return [(label, label) for label in labels if label in present]


def partition_rows(summary: pd.DataFrame) -> list[tuple[str, str]]:
    """Appendix C's rows (DnC with 2, 4, 8 k-means contexts and the manual grid), if more than one was run."""
    present = set(summary["label"]) if len(summary) else set()
    dnc = paper_learner().method(VARIANTS[PARTITIONED_VARIANT])
    rows = [(name, row_label(dnc, key, "central")) for key, name in PARTITION_NAMES.items()]
    rows = [row for row in rows if row[1] in present]
    return rows if len(rows) > 1 else []


def oracle_tables(summary: pd.DataFrame, tasks: list[str]) -> list[str]:
    """Appendix D's tables (final local policies; no distillation), for the ablations that were run."""
    present = set(summary["label"]) if len(summary) else set()
    learner = paper_learner()
    trained = {name: learner.method(VARIANTS[variant]) for name, (variant, _) in ABLATIONS.items()}
    dnc = row_label(learner.method(VARIANTS[PARTITIONED_VARIANT]), DEFAULT_PARTITION, "central")
    out = []
    pairs = [("Final local policies", "Final Global Policy (DnC)", "Final Local Policies",
              row_label(trained["final_local"], DEFAULT_PARTITION, "local_ensemble")),
             ("No distillation", "Distillation (DnC)", "No Distillation",
              row_label(trained["no_distillation"], DEFAULT_PARTITION, "local_ensemble"))]
    for title, dnc_name, name, label in pairs:
        if label in present:
            rows = [(dnc_name, dnc), (name, label)]
            out.append(f"### {title} (Appendix D)\n\nFinal average return\n\n{table(summary, rows, tasks)}\n\n"
                       f"Best penalty\n\n{table(summary, rows, tasks, 'penalty')}")
    return out


def metric_names(tasks: list[str]) -> str:
    """Which last-step info entry is each task's metric, for the tasks that have one."""
    named = [f"{task}: {TASK_METRICS[resolve_task(task).budget_key]}" for task in tasks
             if resolve_task(task).budget_key in TASK_METRICS]
    return "the last step's info entry; " + ", ".join(named) if named else "none of these tasks has one"


def markdown(trials: pd.DataFrame, summary: pd.DataFrame, title: str | None = None,
             curves: pd.DataFrame | None = None) -> str:
    """
    The whole Markdown report: status, Table 1 (return, penalty, success, metric), Appendix C and D, the
    comparisons, failures.

    :param trials: from :func:`load_grid`
    :param summary: from :func:`summarize`
    :param title: the heading
    :param curves: from :func:`load_grid`; without them the tables at every evaluation and of samples per second
        are left out
    :return: the Markdown text
    """
    curves = pd.DataFrame(columns=CURVE_COLUMNS) if curves is None else curves
    tasks = list(dict.fromkeys(trials["task"])) if len(trials) else []
    rows = main_rows(summary)
    final = selection_column(summary) if len(summary) else "final_return"
    status = trials["status"].value_counts().to_dict() if len(trials) else {}
    parts = [f"# {title or 'DnC benchmark grid'}",
             "Trials: " + ", ".join(f"{count} {state.lower()}" for state, count in sorted(status.items())),
             f"Final average return of the last evaluation (full task distribution, {_actions(final)}), mean ± sd "
             "over seeds (sd n/a for a single seed) at the best penalty (and, where swept, TRPO step size) per "
             "method and task (best = highest mean final return, Section 6's selection; a swept step size is shown "
             "as D_KL).",
             f"## Overall performance (Table 1)\n\nFinal average return\n\n{table(summary, rows, tasks, final)}",
             f"Best penalty\n\n{table(summary, rows, tasks, 'penalty')}",
             *([f"Final average return with mean actions\n\n{table(summary, rows, tasks)}"]
               if final != "final_return" else []),
             "Success rate (`info['is_success']`, else `info['success']`, at episode end)\n\n"
             f"{table(summary, rows, tasks, 'final_success_rate')}",
             f"Task metric ({metric_names(tasks)})\n\n{table(summary, rows, tasks, 'final_metric')}"]
    if partition_rows(summary):
        prow = partition_rows(summary)
        parts.append(f"## Partitions (Appendix C)\n\nFinal average return\n\n{table(summary, prow, tasks, header='DnC')}"
                     f"\n\nBest penalty\n\n{table(summary, prow, tasks, 'penalty', header='DnC')}")
    for comparison in (against_untrained(summary, rows, tasks), dnc_vs_baseline(summary, tasks),
                       at_every_evaluation(curves, summary, tasks), central_vs_ensemble(summary, rows, tasks),
                       samples_per_second(curves, summary, rows, tasks)):
        if comparison:
            parts.append(comparison)
    oracle = oracle_tables(summary, tasks)
    if oracle:
        parts.append("## Oracle-based ablations (Appendix D)\n\n" + "\n\n".join(oracle))
    failed = trials[trials["status"] == "ERROR"] if len(trials) else trials
    if len(failed):
        lines = ["| Task | Method | Penalty | Seed | Error |", "|---|---|---:|---:|---|"]
        lines += [f"| {r.task} | {r.label} | {r.penalty:g} | {r.seed} | {r.error.replace('|', '/')} |"
                  for r in failed.itertuples()]
        parts.append("## Failed trials\n\n" + "\n".join(lines))
    return "\n\n".join(parts) + "\n"


def against_untrained(summary: pd.DataFrame, rows: list[tuple[str, str]], tasks: list[str]) -> str:
    """
    Per task and method, whether the final return rises above the untrained policy's (the same trials' evaluation
    at 0 samples) by more than the seeds' spread (both sds), with at least 3 seeds.

    :param summary: from :func:`summarize`
    :param rows: (row name shown, label in the summary)
    :param tasks: the tasks
    :return: a Markdown table, or "" when no trial was evaluated at 0 samples
    """
    best = summary[summary["best"]] if len(summary) else summary
    final = selection_column(summary) if len(summary) else "final_return"
    untrained = UNTRAINED + final.removeprefix("final_return")
    lines = ["| Task | Method | untrained | final | gain | seeds | rises by more than the sds |",
             "|---|---|---:|---:|---:|---:|---|"]
    for task in tasks:
        for shown, label in rows:
            match = best[(best["task"] == task) & (best["label"] == label)]
            if not len(match) or not np.isfinite(match.iloc[0].get(f"{untrained}_mean", np.nan)):
                continue
            row = match.iloc[0]
            gain = row[f"{final}_mean"] - row[f"{untrained}_mean"]
            rises = gain > max(row[f"{final}_sd"], row[f"{untrained}_sd"]) and row["n"] >= 3
            lines.append(f"| {task} | {shown} | {fmt(row[f'{untrained}_mean'])} ± {fmt(row[f'{untrained}_sd'])} | "
                         f"{fmt(row[f'{final}_mean'])} ± {fmt(row[f'{final}_sd'])} | {fmt(gain)} | "
                         f"{int(row['n'])} | {'yes' if rises else 'no'} |")
    if len(lines) == 2:
        return ""
    return (f"## Against the untrained policy\n\nFinal average return ({_actions(final)}) against the same trials' "
            "evaluation at 0 samples, best penalty; yes needs at least 3 seeds.\n\n" + "\n".join(lines))


def _actions(column: str) -> str:
    return "sampled actions" if column.endswith("stochastic") else "mean actions"


def dnc_vs_baseline(summary: pd.DataFrame, tasks: list[str]) -> str:
    """
    Per task, whether DnC's central policy beats its learner's baseline (DnC against TRPO, DnC-PPO against PPO)
    at equal samples by more than both standard deviations.

    :param summary: from :func:`summarize`
    :param tasks: the tasks
    :return: a Markdown table, or "" when no such pair was run
    """
    final = selection_column(summary) if len(summary) else "final_return"
    lines = ["| Task | Method | Baseline | gap | sd method | sd baseline | seeds | beats by more than the sds |",
             "|---|---|---|---:|---:|---:|---:|---|"]
    for task in tasks:
        for ours, theirs in baseline_pairs(summary, task):
            gap = ours[f"{final}_mean"] - theirs[f"{final}_mean"]
            n = int(min(ours["n"], theirs["n"]))
            beats = gap > max(ours[f"{final}_sd"], theirs[f"{final}_sd"]) and n >= 3
            lines.append(f"| {task} | {ours['label']} | {theirs['label']} | {fmt(gap)} | {fmt(ours[f'{final}_sd'])} | "
                         f"{fmt(theirs[f'{final}_sd'])} | {n} | {'yes' if beats else 'no'} |")
    if len(lines) == 2:
        return ""
    return (f"## DnC against its baseline at equal samples\n\nFinal average return ({_actions(final)}), best penalty; "
            "yes needs at least 3 seeds.\n\n" + "\n".join(lines))


def baseline_pairs(summary: pd.DataFrame, task: str) -> list[tuple[pd.Series, pd.Series]]:
    """
    The summary rows (best penalty, central policy, default partition) of each DnC method of ``task`` and of its
    learner's baseline (DnC and TRPO, DnC-PPO and PPO, ...), per configuration, where both were run.

    :param summary: from :func:`summarize`
    :param task: the task
    :return: (DnC's row, the baseline's row) pairs
    """
    best = summary[summary["best"] & (summary["task"] == task)] if len(summary) else summary
    configurations = list(dict.fromkeys(summary["configuration"])) if "configuration" in summary else ["paper"]
    pairs = []
    for configuration in configurations:
        for learner in LEARNERS.values():
            ours, theirs = (best[best["label"] == row_label(name, DEFAULT_PARTITION, "central", configuration)]
                            for name in (learner.method(VARIANTS[PARTITIONED_VARIANT]), learner.name))
            if len(ours) and len(theirs):
                pairs.append((ours.iloc[0], theirs.iloc[0]))
    return pairs


def cell_curves(curves: pd.DataFrame, row: pd.Series, interim: bool) -> pd.DataFrame:
    """
    The evaluations of one summary row's trials (its task, label, penalty and step size) that a report counts.

    :param curves: from :func:`load_grid`
    :param row: a row of :func:`summarize`
    :param interim: count the unfinished trials too
    :return: the rows of ``curves``
    """
    mine = (curves["task"] == row["task"]) & (curves["label"] == row["label"]) & (curves["penalty"] == row["penalty"])
    step_size = row.get("step_size", np.nan)
    if "step_size" in curves and np.isfinite(step_size):
        mine &= curves["step_size"] == step_size
    return curves[mine & counted(curves, interim)]


def at_every_evaluation(curves: pd.DataFrame, summary: pd.DataFrame, tasks: list[str]) -> str:
    """
    Per task and DnC method (best penalty), DnC's central policy against its learner's baseline at every
    evaluation, over the seeds both have evaluated there (paired: a seed's evaluation episodes are the same for
    both): mean ± sd of the return (the selection's actions), the success rate and the task metric, and whether
    DnC is ahead in return by more than both sds (3 seeds).

    :param curves: from :func:`load_grid`
    :param summary: from :func:`summarize` (its ``interim`` column says whether unfinished trials count)
    :param tasks: the tasks
    :return: Markdown tables, one per pair, or "" when no pair shares an evaluation
    """
    if not len(curves) or not len(summary):
        return ""
    interim = bool(summary["interim"].any()) if "interim" in summary else False
    final = selection_column(summary)
    tables = []
    for task in tasks:
        metric = TASK_METRICS.get(resolve_task(task).budget_key, "metric")
        measures = (("return", "eval_return" + final.removeprefix("final_return")), ("success", "eval_success_rate"),
                    (metric, "eval_metric"))
        columns = [column for _, column in measures]
        for ours, theirs in baseline_pairs(summary, task):
            mine, base = (cell_curves(curves, row, interim)[["timesteps", "seed", *columns]] for row in (ours, theirs))
            paired = mine.merge(base, on=["timesteps", "seed"], suffixes=("", "_baseline"))
            if not len(paired):
                continue
            stats = paired.groupby("timesteps").agg(["mean", "std"])
            counts = paired.groupby("timesteps")["seed"].nunique()
            names = (ours["label"], theirs["label"])
            header = ["samples", "seeds"] + [f"{name} {measure}" for measure, _ in measures for name in names]
            lines = ["| " + " | ".join(header) + " | ahead by more than the sds |",
                     "|" + "---:|" * len(header) + "---|"]
            for samples, row in stats.iterrows():
                n = int(counts[samples])
                cells = [f"{fmt(row[(name, 'mean')])} ± {fmt(row[(name, 'std')])}"
                         for column in columns for name in (column, f"{column}_baseline")]
                ret = columns[0]
                gap = row[(ret, "mean")] - row[(f"{ret}_baseline", "mean")]
                ahead = n >= 3 and gap > max(row[(ret, "std")], row[(f"{ret}_baseline", "std")])
                lines.append(f"| {int(samples):,} | {n} | " + " | ".join(cells) + f" | {'yes' if ahead else 'no'} |")
            tables.append(f"{task}: {names[0]} against {names[1]}\n\n" + "\n".join(lines))
    if not tables:
        return ""
    return ("## DnC against its baseline at every evaluation\n\nMean ± sd over the seeds both have evaluated at each "
            f"sample count (paired by seed; return with {_actions(final)}; success rate; task metric, "
            f"{metric_names(tasks)}), best penalty; yes needs at least 3 seeds and a return gap above both "
            "sds.\n\n" + "\n\n".join(tables))


def samples_per_second(curves: pd.DataFrame, summary: pd.DataFrame, rows: list[tuple[str, str]],
                       tasks: list[str]) -> str:
    """
    Per task and method (best penalty), the samples per second of wall-clock time of its trials, each at its
    latest evaluation (the trial's own clock: training and evaluations, summed over resumes), mean ± sd over seeds.

    :param curves: from :func:`load_grid`
    :param summary: from :func:`summarize`
    :param rows: (row name shown, label in the summary)
    :param tasks: the tasks
    :return: a Markdown table, or "" when no trial has a clock
    """
    if not len(curves) or not len(summary) or curves["wall_time_s"].isna().all():
        return ""
    interim = bool(summary["interim"].any()) if "interim" in summary else False
    best = summary[summary["best"]]
    lines = ["| Task | Method | samples per second | hours | samples | seeds |", "|---|---|---:|---:|---:|---:|"]
    for task in tasks:
        for shown, label in rows:
            match = best[(best["task"] == task) & (best["label"] == label)]
            if not len(match):
                continue
            last = cell_curves(curves, match.iloc[0], interim).sort_values("timesteps").groupby("trial_id").last()
            last = last[(last["timesteps"] > 0) & (last["wall_time_s"] > 0)]
            if not len(last):
                continue
            rate, hours = last["timesteps"] / last["wall_time_s"], last["wall_time_s"] / 3600
            lines.append(f"| {task} | {shown} | {rate.mean():.0f} ± {_sd(rate, '.0f')} | {hours.mean():.2f} ± "
                         f"{_sd(hours, '.2f')} | {last['timesteps'].mean():,.0f} | {len(last)} |")
    if len(lines) == 2:
        return ""
    return ("## Samples per second\n\nEach trial's samples at its latest evaluation over its own wall-clock time "
            "(training and evaluations, summed over resumes), mean ± sd over seeds, best penalty; the trials' "
            "machines and neighbours are the grid's.\n\n" + "\n".join(lines))


def _sd(values: pd.Series, spec: str) -> str:
    sd = values.std(ddof=1)
    return format(sd, spec) if np.isfinite(sd) else "n/a"


#: the diagnostics table's columns: (header, summary column)
DIAGNOSTICS = (("central, mean", "final_return"), ("ensemble, mean", "final_ensemble_return"),
               ("central, sampled", "final_return_stochastic"), ("ensemble, sampled", "final_ensemble_return_stochastic"),
               ("central std", "final_central_std"), ("local std", "final_local_std"),
               ("KL(local ‖ central)", "final_ensemble_to_central_kl"), ("pairwise KL", "final_pairwise_kl"))


def central_vs_ensemble(summary: pd.DataFrame, rows: list[tuple[str, str]], tasks: list[str]) -> str:
    """
    Per task and DnC method (best penalty), the central policy against its local ensemble on the same episodes,
    and the policies' action std and divergences (:func:`sb3_dnc.dnc.diagnostics.policy_divergences`).

    A central policy below its ensemble points at the distillation; an ensemble below the baseline at the local
    policies; a central std above the locals' at the distillation's fit of the noise.

    :param summary: from :func:`summarize`
    :param rows: (row name shown, label in the summary)
    :param tasks: the tasks
    :return: a Markdown table, or "" when no trial reported an ensemble
    """
    best = summary[summary["best"]] if len(summary) else summary
    if "final_ensemble_return_mean" not in best:
        return ""
    lines = ["| Task | Method | " + " | ".join(header for header, _ in DIAGNOSTICS) + " |",
             "|---|---|" + "---:|" * len(DIAGNOSTICS)]
    for task in tasks:
        for shown, label in rows:
            match = best[(best["task"] == task) & (best["label"] == label)]
            if not len(match) or not np.isfinite(match.iloc[0]["final_ensemble_return_mean"]):
                continue
            row = match.iloc[0]
            cells = [f"{fmt(row[f'{column}_mean'])} ± {fmt(row[f'{column}_sd'])}" for _, column in DIAGNOSTICS]
            lines.append(f"| {task} | {shown} | " + " | ".join(cells) + " |")
    if len(lines) == 2:
        return ""
    return ("## The central policy against its local ensemble\n\nFinal evaluation, best penalty, mean ± sd over "
            "seeds: returns with mean and with sampled actions on the same episodes; the mean action std of the "
            "central policy and of each episode's local policy, E KL(local ‖ central) (what the distillation "
            "minimises) and the mean pairwise KL between the local policies (what the penalty keeps small), on "
            "the states of the ensemble's evaluation episodes.\n\n" + "\n".join(lines))


def plot_task(curves: pd.DataFrame, summary: pd.DataFrame, task: str, path: str) -> str:
    """
    Learning curves of one task: one line per row at its best penalty, mean and a ±sd band over seeds.

    The panels (return, success rate, task metric, where measured) are stacked at full width with a shared
    samples axis and the legend above them, so that the figure reads at the width of a documentation page.

    :param curves: from :func:`load_grid`
    :param summary: from :func:`summarize`
    :param task: the task
    :param path: the PNG to write
    :return: ``path``
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.ticker import EngFormatter

    best = summary[(summary["task"] == task) & summary["best"].astype(bool)]
    metric = TASK_METRICS.get(resolve_task(task).budget_key, "task metric")
    panels = [("eval_return", "average return"), ("eval_success_rate", "success rate"),
              ("eval_metric", metric.replace("_", " "))]
    task_curves = curves[curves["task"] == task]
    panels = [p for p in panels if task_curves[p[0]].notna().any()] or panels[:1]
    with plt.rc_context({"font.size": 13, "legend.fontsize": 12, "legend.title_fontsize": 13}):
        fig, axes = plt.subplots(len(panels), 1, figsize=(8, 1.3 + 2.4 * len(panels)), sharex=True,
                                 squeeze=False, layout="constrained")
        interim = bool(summary["interim"].any()) if "interim" in summary else False
        for _, row in best.iterrows():
            mine = cell_curves(task_curves, row, interim)
            for ax, (column, _) in zip(axes[:, 0], panels):
                stats = mine.groupby("timesteps")[column].agg(["mean", "std"]).fillna(0.0)
                (line,) = ax.plot(stats.index, stats["mean"], label=row["label"], linewidth=2)
                ax.fill_between(stats.index, stats["mean"] - stats["std"], stats["mean"] + stats["std"],
                                color=line.get_color(), alpha=0.2)
        for ax, (_, name) in zip(axes[:, 0], panels):
            ax.set_ylabel(name)
            ax.grid(alpha=0.3)
        axes[-1, 0].set_xlabel("samples")
        axes[-1, 0].xaxis.set_major_formatter(EngFormatter(sep=""))
        handles, labels = axes[0, 0].get_legend_handles_labels()
        title = f"{task}: mean and sd over seeds at each method's best penalty"
        if handles:
            fig.legend(handles, labels, title=title, loc="outside upper center", ncol=legend_columns(labels),
                       frameon=False)
        else:
            fig.suptitle(title)
        fig.savefig(path, dpi=100)
        plt.close(fig)
    return path


def legend_columns(labels: Sequence[str], width: int = 72, most: int = 3) -> int:
    """
    The most legend columns (up to ``most``) whose labels fit side by side in ``width`` characters.

    A legend fills its columns top to bottom, so a column is as wide as its longest label (plus the line
    sample); 72 characters of the legend's 12-point font fit the 8-inch figure.

    :param labels: the legend's labels, in order
    :param width: the characters that fit across the figure
    :param most: the most columns to use
    :return: the number of columns
    """
    for ncol in range(min(most, len(labels)), 1, -1):
        rows = -(-len(labels) // ncol)
        columns = [labels[i:i + rows] for i in range(0, len(labels), rows)]
        if sum(max(len(label) for label in column) + 5 for column in columns) <= width:
            return ncol
    return 1


def plot_report(folder: str, tasks: Sequence[str] | None = None) -> list[str]:
    """
    Draw ``curves_<task>.png`` of a report folder from its ``curves.csv`` and ``summary.csv``.

    :param folder: a folder written by :func:`write_report`
    :param tasks: the tasks to draw (default: every task of ``curves.csv``)
    :return: the written paths
    """
    paths = {name: os.path.join(folder, name) for name in ("curves.csv", "summary.csv")}
    missing = [path for path in paths.values() if not os.path.isfile(path)]
    if missing:
        raise FileNotFoundError(f"{folder} is not a report folder: {', '.join(missing)} missing "
                                "(write one with `python -m sb3_dnc.benchmark report OUT`)")
    curves = pd.read_csv(paths["curves.csv"])
    summary = pd.read_csv(paths["summary.csv"])
    if not len(curves):
        return []
    tasks = list(dict.fromkeys(curves["task"])) if tasks is None else list(tasks)
    return [plot_task(curves, summary, task, os.path.join(folder, f"curves_{_safe(task)}.png")) for task in tasks]


def load_grids(outs: Sequence[str]) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    The trials and curves of several grids together (e.g. a penalty sweep run later as a second grid).

    :param outs: the grids' folders; they must share the budget and should not repeat a trial's cell and seed
    :return: ``trials`` and ``curves`` as from :func:`load_grid`
    """
    loaded = [load_grid(out) for out in outs]
    trials = pd.concat([t for t, _ in loaded], ignore_index=True)
    curves = pd.concat([c for _, c in loaded if len(c)], ignore_index=True) if any(len(c) for _, c in loaded) else loaded[0][1]
    if len(trials) and trials["budget"].nunique() > 1:
        raise ValueError(f"The grids ran different budgets ({sorted(trials['budget'].unique())}); report them apart")
    return trials, curves


def write_report(out: str | Sequence[str], to: str | None = None, title: str | None = None,
                 tasks: Sequence[str] | None = None, select_on: str = "sampled", interim: bool = False) -> list[str]:
    """
    Write ``report.md``, ``curves_<task>.png``, ``curves.csv`` (every evaluation of every trial),
    ``summary.csv`` (every task x row x penalty) and ``trials.csv``.

    :param out: the grid's folder, or several grids' folders reported together
    :param to: the report's folder (default: ``report`` in the first grid's folder)
    :param title: heading of the Markdown report
    :param tasks: report only these tasks (default: every task of the grids)
    :param select_on: the return the selection and comparisons use, "sampled" or "mean" (:func:`summarize`)
    :param interim: count the unfinished trials too, each at its latest evaluation (the heading says so)
    :return: the written paths
    """
    outs = [out] if isinstance(out, str) else list(out)
    trials, curves = select_tasks(*load_grids(outs), tasks)
    to = to or os.path.join(outs[0], "report")
    os.makedirs(to, exist_ok=True)
    summary = summarize(trials, select_on, interim)
    if interim:  # Tune's statuses of a grid under way may be stale: say what the data hold
        evaluated = int(trials["final_timesteps"].notna().sum()) if "final_timesteps" in trials else 0
        title = (f"{title or 'DnC benchmark grid'} (interim: unfinished trials at their latest evaluation; "
                 f"{evaluated} of {len(trials)} trials evaluated so far)")
    written = [_write(os.path.join(to, "report.md"), markdown(trials, summary, title, curves))]
    for name, frame in (("curves.csv", curves), ("summary.csv", summary), ("trials.csv", trials)):
        frame.to_csv(os.path.join(to, name), index=False)
        written.append(os.path.join(to, name))
    return written + plot_report(to)


def select_tasks(trials: pd.DataFrame, curves: pd.DataFrame,
                 tasks: Sequence[str] | None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """
    The trials and curves of the given tasks only.

    :param trials: trials as from :func:`load_grids`
    :param curves: curves as from :func:`load_grids`
    :param tasks: the tasks to keep (None: all)
    :return: ``trials`` and ``curves`` restricted to ``tasks``
    """
    if tasks is None:
        return trials, curves
    missing = sorted(set(tasks) - set(_tasks(trials)))
    if missing:
        raise ValueError(f"No trials of the tasks {missing} in the grids; they ran {_tasks(trials)}")
    keep = list(tasks)
    return (trials[trials["task"].isin(keep)].reset_index(drop=True),
            curves[curves["task"].isin(keep)].reset_index(drop=True) if len(curves) else curves)


def _tasks(trials: pd.DataFrame) -> Iterable[str]:
    return list(dict.fromkeys(trials["task"])) if len(trials) else []


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in name)


def _write(path: str, text: str) -> str:
    with open(path, "w") as handle:
        handle.write(text)
    return path
