"""Command line of the benchmark grid.

Run (or resume) a grid::

    python -m sb3_dnc.benchmark --tasks Lobbing-v0 --methods trpo dnc --penalties 0.01 0.1 --seeds 0 1 2 \\
        --budget cpu --out runs/lobbing

Keep its resume state in the repository (benchmarks/resume/lobbing), so that the same command continues it on another
machine, e.g. a fresh clone::

    python -m sb3_dnc.benchmark ... --out runs/lobbing --resume

Write its report (Markdown tables, PNG curves, CSV)::

    python -m sb3_dnc.benchmark report runs/lobbing [runs/lobbing_sweep ...] [--to docs/benchmarks/lobbing]

Print where an unfinished grid stands, from its resume store alone (no Ray needed)::

    python -m sb3_dnc.benchmark status benchmarks/resume/lobbing

Redraw a report's curves from its CSV files::

    python -m sb3_dnc.benchmark plot docs/benchmarks/cpu_lobbing
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import os
import sys
from collections.abc import Sequence
from typing import Any

from dnc_envs.backends import BACKENDS, DEFAULT_BACKEND

from sb3_dnc.benchmark.budgets import (
    BUDGETS,
    DEFAULT_BUDGETS,
    NAMED_TASKS,
    PAPER_TASKS,
    PEER_TASKS,
    Budget,
    feature_spec,
    get_budget,
)
from sb3_dnc.benchmark.grid import (
    ABLATIONS,
    CHECKPOINT_EVERY_S,
    DEFAULT_PARTITION,
    PARTITIONS,
    TABLE1_METHODS,
    GridSpec,
    experiment_dir,
    run_grid,
    store_folder,
)
from sb3_dnc.benchmark.report import SELECT_ON, plot_report, write_report
from sb3_dnc.benchmark.resume import REPOSITORY_STORE, evaluation_table, retire_store, status_lines
from sb3_dnc.configurations import CONFIGURATIONS
from sb3_dnc.methods import METHODS

PROG = "python -m sb3_dnc.benchmark"
# What each budget is for; the samples per trial are computed from the budget tables.
BUDGET_PURPOSE = {
    "smoke": "seconds per trial, for tests",
    "cpu": "one task x 5 methods x 3 seeds within 2 hours on 2 cores",
    "paper": "the paper's Appendix A",
    "long": "millions of samples, where ants may reach their goals (stated per task)",
}
SUBCOMMANDS = f"""subcommands:
  {PROG} [run] ...         run or resume a grid (the options above; "run" may be left out)
  {PROG} report OUT ...    write the report of one or more grids (--help for its options)
  {PROG} plot FOLDER ...   redraw a report's curves_<task>.png from its CSV files
  {PROG} status STORE ...  where an unfinished grid stands, from its resume store (--help for its options)"""


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Every option's default after its help (unless it has none), description and epilog laid out as written."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        # "(default: None)" or "(default: False)" after a flag or an optional override tells nothing
        if action.default is None or action.default is False or action.default == []:
            return action.help
        return super()._get_help_string(action)


def _span(samples: set[int]) -> str:
    ordered = sorted(samples)
    return f"{ordered[0]:,}" if len(ordered) == 1 else f"{ordered[0]:,} to {ordered[-1]:,}"


def budget_help() -> str:
    """One line per budget: what it is for and the samples per trial of the paper's tasks and of the peer tasks."""
    lines = ["budgets (--budget):"]
    for name in BUDGETS:
        if name not in DEFAULT_BUDGETS and name != "smoke":  # stated per task
            tasks = ", ".join(f"{task} {budget.total_samples:,}" for task, budget in BUDGETS[name].items())
            lines.append(f"  {name:6} {BUDGET_PURPOSE[name]}; samples per trial: {tasks}")
            continue
        paper = _span({get_budget(name, task).total_samples for task in PAPER_TASKS})
        peers = _span({get_budget(name, task).total_samples for task in PEER_TASKS})
        lines.append(f"  {name:6} {BUDGET_PURPOSE[name]}; {paper} samples per trial (peer tasks: {peers})")
    lines.append("  (the whole table: docs/benchmarks/grid.rst, docs/benchmarks/peer_tasks.rst, "
                 "sb3_dnc/benchmark/budgets.py)")
    return "\n".join(lines)


def parse_learner_settings(entries: Sequence[str]) -> dict[str, dict[str, Any]]:
    """
    ``--learner-settings`` as the budget's ``learner_settings`` to merge: ``ppo.target_kl=0.01`` gives
    ``{"ppo": {"target_kl": 0.01}}``, each key checked against the learner's constructor.

    :param entries: the option's values
    :return: per learner name, its settings
    """
    from sb3_dnc.dnc.local_learner import check_learner_kwargs
    from sb3_dnc.methods import LEARNERS

    out: dict[str, dict[str, Any]] = {}
    for entry in entries:
        name, dot, rest = entry.partition(".")
        key, equals, written = rest.partition("=")
        if not (dot and equals and key):
            raise ValueError(f"--learner-settings {entry}: expected LEARNER.KEY=VALUE, e.g. ppo.target_kl=0.01")
        if name not in LEARNERS:
            raise ValueError(f"--learner-settings {entry}: unknown learner {name!r}; expected one of {sorted(LEARNERS)}")
        value = literal(written, f"--learner-settings {entry}")
        # both the locals and the baseline take it (every method of the learner gets it)
        for algorithm in (LEARNERS[name].learner_class, LEARNERS[name].baseline):
            check_learner_kwargs(algorithm, {key: value}, "--learner-settings")
        out.setdefault(name, {})[key] = value
    return out


def parse_budget_settings(entries: Sequence[str]) -> dict[str, Any]:
    """
    ``--budget-settings`` as budget fields to replace: ``distillation_period=5`` gives ``{"distillation_period": 5}``.

    :param entries: the option's values
    :return: the fields and their values
    """
    fields = [field.name for field in dataclasses.fields(Budget) if field.name != "learner_settings"]
    out: dict[str, Any] = {}
    for entry in entries:
        name, equals, written = entry.partition("=")
        if not equals or name not in fields:
            raise ValueError(f"--budget-settings {entry}: expected FIELD=VALUE with FIELD one of {', '.join(fields)} "
                             "(learner settings go to --learner-settings)")
        value = literal(written, f"--budget-settings {entry}")
        if name != "max_episode_steps" and not (isinstance(value, int | float) and value > 0):
            raise ValueError(f"--budget-settings {entry}: expected a number > 0")
        out[name] = value
    return out


def literal(written: str, where: str) -> Any:
    """A command-line value as a Python literal, or a clear error naming where it was given."""
    try:
        return ast.literal_eval(written)
    except (ValueError, SyntaxError):
        raise ValueError(f"{where}: {written!r} is not a Python literal (a number, None, True, a quoted string)") \
            from None


def budget_overrides(iterations: int | None, learner_settings: dict[str, dict[str, Any]],
                     budget_settings: dict[str, Any] | None = None) -> dict[str, Any]:
    """
    The budget fields a grid's command line replaces (``--budget-settings``, ``--iterations``) or merges
    (``--learner-settings``).
    """
    overrides: dict[str, Any] = dict(budget_settings or {})
    if iterations is not None:
        overrides["iterations"] = iterations
    if learner_settings:
        overrides["learner_settings"] = learner_settings
    return overrides


def parse_context_features(entries: Sequence[str], tasks: Sequence[str]) -> dict[str, list[int | str]]:
    """
    The grid's context features from ``--context-features``: either features for every task (``17 18``, or
    ``achieved_goal desired_goal``), or one ``TASK=F1,F2,...`` entry per task given its own.

    :param entries: the option's values
    :param tasks: the grid's tasks
    :return: the features of each task that has them (observation indices or Dict keys)
    """
    entries = list(entries)
    if not entries:
        return {}
    per_task = ["=" in entry for entry in entries]
    if not any(per_task):
        features = list(feature_spec(entries))
        return {task: list(features) for task in tasks}
    if not all(per_task):
        raise ValueError(f"--context-features {' '.join(entries)}: expected features for every task (17 18) or "
                         "one TASK=F1,F2 entry per task, not both")
    out: dict[str, list[int | str]] = {}
    for entry in entries:
        task, _, written = entry.partition("=")
        if task in out:
            raise ValueError(f"--context-features names {task} twice; expected one TASK=F1,F2 entry per task")
        out[task] = list(feature_spec([value for value in written.split(",") if value]))
    return out


def run_parser() -> argparse.ArgumentParser:
    """The arguments of a grid run."""
    parser = argparse.ArgumentParser(
        prog=PROG, formatter_class=HelpFormatter, epilog=f"{budget_help()}\n\n{SUBCOMMANDS}",
        description="Run or resume the paper's experiment grid (method x task x penalty x seed) on Ray Tune.\n"
                    "Prints one line per evaluation (trial, samples, return, elapsed time, ETA of the grid)\n"
                    "and writes the report to OUT/report; the same command again resumes the grid in OUT.")
    parser.add_argument("--tasks", nargs="+", default=["Lobbing-v0"],
                        help="paper tasks (" + ", ".join(PAPER_TASKS) + "), their variants (" + ", ".join(NAMED_TASKS)
                             + "), peer tasks (" + ", ".join(PEER_TASKS) + ") or any Gymnasium id")
    parser.add_argument("--context-features", nargs="+", default=[], metavar="FEATURE",
                        help="what DnC's k-means clusters the initial states on: observation indices (Box "
                             "observations) or Dict keys (Dict observations), for every task (17 18) or per task "
                             "(Reacher-v5=4,5 FetchPushDense-v4=achieved_goal,desired_goal); default: each peer "
                             "task's own (docs/benchmarks/peer_tasks.rst), else the env's declared context_features, "
                             "else the whole observation")
    parser.add_argument("--methods", nargs="+", choices=list(METHODS), default=list(TABLE1_METHODS),
                        metavar="METHOD", help=f"methods, among {', '.join(METHODS)}")
    parser.add_argument("--penalties", nargs="+", type=float, default=[0.01, 0.1, 1.0],
                        help="penalty sweep (methods without a penalty run once per seed)")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4],
                        help="random seeds: every cell runs once per seed; the report gives mean and sd over them")
    parser.add_argument("--budget", choices=list(BUDGETS), default="cpu",
                        help="samples, iterations and evaluations per trial (see budgets below)")
    parser.add_argument("--partitions", nargs="+", choices=sorted(PARTITIONS), default=[DEFAULT_PARTITION],
                        help="partitions of DnC (Appendix C); other variants use the default")
    parser.add_argument("--ablations", nargs="*", choices=sorted(ABLATIONS), default=[],
                        help="oracle ablations (Appendix D)")
    parser.add_argument("--configuration", choices=sorted(CONFIGURATIONS), default="paper",
                        help="the paper's experiment as written, or as the authors' code ran it (central policy's "
                             "own TRPO step, reset at iteration 0, their penalty form, std floor; docs/algorithm.rst)")
    parser.add_argument("--step-sizes", nargs="+", type=float, default=[],
                        help="the TRPO baseline's step-size sweep, D_KL (Section 6: .0025 .005 .01 .02 .04); "
                             "default: the budget's")
    parser.add_argument("--iterations", type=int, default=None, help="override the budget's iterations")
    parser.add_argument("--budget-settings", nargs="+", default=[], metavar="FIELD=VALUE",
                        help="a field of every task's budget replaced, e.g. steps_per_context=1024 "
                             "distillation_period=5 (the fields of sb3_dnc.benchmark.budgets.Budget)")
    parser.add_argument("--learner-settings", nargs="+", default=[], metavar="LEARNER.KEY=VALUE",
                        help="a learner's hyperparameter for every method of that learner (its baseline and its DnC "
                             "methods' locals), over the budget's: e.g. ppo.target_kl=0.01 (VALUE a Python literal)")
    parser.add_argument("--backend", choices=list(BACKENDS), default=DEFAULT_BACKEND,
                        help="physics of the training envs: " + "; ".join(f"{backend.name}: {backend.description}"
                                                                          for backend in BACKENDS.values())
                             + f" (other backends than {DEFAULT_BACKEND} run the project's tasks only); evaluations "
                               "run on MuJoCo C")
    parser.add_argument("--device", default="cpu",
                        help="torch device of the models, also the backend's where it takes one (warp): cpu, cuda or "
                             "cuda:N (cuda: Ray Tune gives every trial one GPU)")
    parser.add_argument("--worlds", type=int, default=None,
                        help="slots of every trial's training env (default: one per context, 4 for TRPO); with "
                             "--backend warp thousands, e.g. 4000 for the paper budget (30 or 50 steps per slot "
                             "per iteration)")
    parser.add_argument("--no-normalize", action="store_true", help="train without VecNormalize")
    parser.add_argument("--out", required=True, help="experiment folder (Tune's storage_path); rerun to resume")
    parser.add_argument("--resume", nargs="?", const="", default=None, metavar="STORE",
                        help="keep the trials' checkpoints in STORE (default: "
                             f"{REPOSITORY_STORE}/<the name of --out>, run from the repository root) instead of "
                             "OUT/resume, so that the same command with --resume continues the grid on another "
                             "machine, e.g. a fresh clone (docs/benchmarks/grid.rst); once the grid is done and its "
                             "report written, the store moves to OUT/final_checkpoints (each trial's final model)")
    parser.add_argument("--checkpoint-minutes", type=float, default=CHECKPOINT_EVERY_S / 60,
                        help="the most minutes of a trial's time between two of its checkpoints (it also writes one "
                             "at every evaluation; 0: after every iteration)")
    parser.add_argument("--continue-from", default=None, metavar="STORE",
                        help="another grid's resume store: each trial without a checkpoint of its own starts from the "
                             "same trial's latest there (model, rows, clock), e.g. to carry a grid's trials on to a "
                             "larger --iterations (the other grid's OUT/final_checkpoints, or its store if it ran with "
                             "--keep-resume-state)")
    parser.add_argument("--keep-resume-state", action="store_true",
                        help="keep the store where it is when the grid is done (e.g. in the repository, for a grid "
                             "on another machine that continues its trials with --continue-from)")
    parser.add_argument("--report-to", default=None, metavar="FOLDER",
                        help="folder of the report written after the run (default: OUT/report)")
    parser.add_argument("--title", default=None, help="heading of the report written at the end")
    parser.add_argument("--address", default=None, help="attach to this Ray cluster instead of starting a local Ray")
    parser.add_argument("--num-cpus", type=int, default=None, help="CPUs of the local Ray (all when not given)")
    parser.add_argument("--ray-temp-dir", default=None, help="temporary folder of the local Ray")
    parser.add_argument("--restart-errored", action="store_true", help="on resume, rerun failed trials")
    parser.add_argument("--no-report", action="store_true", help="do not write the report after the run")
    parser.add_argument("--verbose", action="store_true",
                        help="also print Ray Tune's status tables and log lines")
    return parser


def subcommand_parser(name: str, description: str, positional: str, help_text: str) -> argparse.ArgumentParser:
    """The parser of a subcommand, with the help layout of the main command and its one or more positional folders."""
    parser = argparse.ArgumentParser(prog=f"{PROG} {name}", formatter_class=HelpFormatter, description=description)
    parser.add_argument(positional, nargs="+", help=help_text)
    return parser


def report_parser() -> argparse.ArgumentParser:
    """The arguments of the report command."""
    parser = subcommand_parser("report", "Write the report of one or more grids: report.md (the paper's tables),\n"
                                         "curves_<task>.png, curves.csv, summary.csv and trials.csv.",
                               "out", "the grid's folder (--out of the run); several are reported together")
    parser.add_argument("--to", default=None, help="folder of the report (OUT/report when not given)")
    parser.add_argument("--title", default=None, help="heading of the Markdown report")
    parser.add_argument("--tasks", nargs="+", default=None, help="report only these tasks (all when not given)")
    parser.add_argument("--interim", action="store_true",
                        help="also count the unfinished trials, each at its latest evaluation (an unfinished grid's "
                             "state; the heading says so)")
    parser.add_argument("--select-on", choices=list(SELECT_ON), default="sampled",
                        help="the final return the selection of penalty and step size and the comparisons use: "
                             "with sampled actions (the authors' diagnostics) or mean actions (informative at small "
                             "budgets, where the policies' noise swamps the sampled return)")
    return parser


def plot_parser() -> argparse.ArgumentParser:
    """The arguments of the plot command."""
    return subcommand_parser("plot", "Redraw curves_<task>.png of report folders from their curves.csv and "
                                     "summary.csv\n(no grid needed: e.g. the committed reports under docs/benchmarks/).",
                             "folders", "report folders (written by the report command)")


def status_parser() -> argparse.ArgumentParser:
    """The arguments of the status command."""
    parser = subcommand_parser("status", "Print every trial of a grid's resume store (--resume): finished or running,\n"
                                         "its iterations and samples, its latest evaluation (return with mean actions,\n"
                                         "success rate, task metric) and its hours so far.",
                               "stores", "resume stores, e.g. benchmarks/resume/<the grid's --out name>")
    parser.add_argument("--seed", type=int, default=None,
                        help="also print every evaluation of this seed's trials side by side")
    return parser


def _print_report(paths: list[str]) -> None:
    folder = os.path.dirname(paths[0])
    print(f"Report in {folder}: " + ", ".join(os.path.basename(path) for path in paths))


def main(argv: Sequence[str] | None = None) -> int:
    """
    Entry point: ``report OUT`` writes a report, ``plot FOLDER`` redraws its curves, ``status STORE`` prints an
    unfinished grid's trials from its resume store, anything else runs (or resumes) a grid.

    :param argv: the arguments (default: ``sys.argv[1:]``)
    :return: the exit status
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "report":
        parser = report_parser()
        args = parser.parse_args(argv[1:])
        not_grids = [out for out in args.out if not os.path.isfile(os.path.join(experiment_dir(out), "tuner.pkl"))]
        if not_grids:
            parser.error(f"{', '.join(not_grids)}: not a grid's --out (no grid/tuner.pkl in it)")
        try:
            _print_report(write_report(args.out, args.to, title=args.title, tasks=args.tasks,
                                       select_on=args.select_on, interim=args.interim))
        except ValueError as error:  # e.g. --tasks that the grids did not run
            parser.error(str(error))
        return 0
    if argv and argv[0] == "plot":
        parser = plot_parser()
        args = parser.parse_args(argv[1:])
        try:
            for folder in args.folders:
                print("\n".join(plot_report(folder)))
        except FileNotFoundError as error:
            parser.error(str(error))
        return 0
    if argv and argv[0] == "status":
        parser = status_parser()
        args = parser.parse_args(argv[1:])
        try:
            for store in args.stores:
                print("\n".join(status_lines(store)) or f"{store}: no trial has reported yet")
                if args.seed is not None:
                    print("\n".join(evaluation_table(store, args.seed)) or f"no trial of seed {args.seed} has reported")
        except FileNotFoundError as error:
            parser.error(str(error))
        return 0
    if argv and argv[0] == "run":
        argv = argv[1:]
    parser = run_parser()
    args = parser.parse_args(argv)
    try:
        spec = GridSpec(tasks=args.tasks, methods=args.methods, penalties=args.penalties, seeds=args.seeds,
                        budget=args.budget, partitions=args.partitions, ablations=args.ablations,
                        normalize=not args.no_normalize,
                        overrides=budget_overrides(args.iterations, parse_learner_settings(args.learner_settings),
                                                   parse_budget_settings(args.budget_settings)),
                        configuration=args.configuration, step_sizes=args.step_sizes,
                        context_features=parse_context_features(args.context_features, args.tasks),
                        backend=args.backend, device=args.device, worlds=args.worlds)
        spec.validate()
    except ValueError as error:  # e.g. context features the tasks' observations do not have
        parser.error(str(error))
    from sb3_dnc.benchmark.grid import init_ray
    from sb3_dnc.benchmark.progress import trial_count  # imports Ray: only for a run

    if args.checkpoint_minutes < 0:
        parser.error(f"--checkpoint-minutes must be >= 0 (0: after every iteration), got {args.checkpoint_minutes:g}")
    if args.continue_from is not None and not os.path.isdir(args.continue_from):
        parser.error(f"--continue-from {args.continue_from}: not a resume store (no such folder)")
    store = store_folder(args.out, resume_store(args.resume, args.out))
    init_ray(args.address, args.num_cpus, args.ray_temp_dir, verbose=args.verbose)
    try:
        results = run_grid(spec, args.out, restart_errored=args.restart_errored, verbose=args.verbose, store=store,
                           checkpoint_every_s=60 * args.checkpoint_minutes, continue_from=args.continue_from)
    except ValueError as error:  # e.g. a store that holds another grid
        parser.error(str(error))
    print(f"{trial_count(len(results))}: {results.num_terminated} finished, {results.num_errors} failed")
    if not args.no_report:
        _print_report(write_report(args.out, args.report_to, title=args.title))
        if results.num_terminated == len(results) and results.num_errors == 0 and not args.keep_resume_state:
            final = retire_store(store, args.out)
            print(f"The grid is done: its resume state {store} is moved to {final} (each trial's final checkpoint; "
                  "the results are in the report)")
    return 0


def resume_store(resume: str | None, out: str) -> str | None:
    """
    The store of ``--resume``: its folder, or the repository's one for the grid named after ``--out`` (None: no
    ``--resume``, the grid keeps its store in ``--out``).
    """
    if resume is None:
        return None
    return resume or os.path.join(REPOSITORY_STORE, os.path.basename(os.path.normpath(out)))


if __name__ == "__main__":
    sys.exit(main())
