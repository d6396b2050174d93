"""Console progress of a grid: one line per finished evaluation, one per failed trial (a Ray Tune callback)."""

from __future__ import annotations

import datetime
import logging
import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TextIO

from ray.tune import Callback, ProgressReporter
from ray.tune.experiment import Trial

from sb3_dnc.benchmark.resume import REPLAYED_KEY

# Metrics that the trainable reports with every evaluation (see sb3_dnc.benchmark.trial).
SAMPLES_KEY = "timesteps"
RETURN_KEY = "eval_return"
DONE_STATES = (Trial.TERMINATED, Trial.ERROR)
NEW_OUTPUT_VARIABLE = "RAY_AIR_NEW_OUTPUT"  # Tune's switch between its new and its legacy console output
# Tune's log lines that the progress lines replace (see tune_output)
QUIET_LOGGERS = {
    "ray.tune.execution.experiment_state": logging.ERROR,
    "ray.tune.execution.tune_controller": logging.CRITICAL,
    "ray.tune.tune": logging.CRITICAL,
}


class QuietReporter(ProgressReporter):
    """Tune's legacy console reporter that never reports: the grid prints :class:`GridProgress` lines instead."""

    def should_report(self, trials: list[Trial], done: bool = False) -> bool:
        return False

    def report(self, trials: list[Trial], done: bool, *sys_info: str) -> None:
        pass


@contextmanager
def tune_output(verbose: bool) -> Iterator[None]:
    """
    Tune's own console output while a grid runs: its status tables if ``verbose``, otherwise none.

    The grid's run config (kept by Tune for every resume) asks for Tune's tables with a
    :class:`QuietReporter`. Tune's new output engine ignores that reporter and prints the tables; its legacy
    engine uses the reporter and prints nothing, so this picks the engine for this run only. Quiet, it also
    silences the log lines that the progress lines replace: the warning about frequent experiment snapshots
    (every evaluation checkpoints on purpose, so that an interrupted trial can continue), the traceback of a
    failed trial (one progress line; the traceback is in the trial's ``error.txt``) and the closing list of
    the failed trials.

    :param verbose: print Tune's status tables and log lines
    """
    saved_variable = os.environ.get(NEW_OUTPUT_VARIABLE)
    saved_levels = {name: logging.getLogger(name).level for name in QUIET_LOGGERS}
    os.environ[NEW_OUTPUT_VARIABLE] = "1" if verbose else "0"
    if not verbose:
        for name, level in QUIET_LOGGERS.items():
            logging.getLogger(name).setLevel(level)
    try:
        yield
    finally:
        if saved_variable is None:
            os.environ.pop(NEW_OUTPUT_VARIABLE)
        else:
            os.environ[NEW_OUTPUT_VARIABLE] = saved_variable
        for name, level in saved_levels.items():
            logging.getLogger(name).setLevel(level)


def clock_text(seconds: float | None) -> str:
    """Seconds as ``h:mm:ss`` ("?" when unknown)."""
    return "?" if seconds is None else str(datetime.timedelta(seconds=round(seconds)))


def trial_count(n: int) -> str:
    """``n`` trials in words ("1 trial", "6 trials")."""
    return f"{n} trial" if n == 1 else f"{n} trials"


def last_line(path: str | None) -> str:
    """The last non-empty line of a text file (a traceback's exception), or a note that there is none."""
    if not path or not os.path.isfile(path):
        return "no error file"
    with open(path) as handle:
        lines = [line.strip() for line in handle if line.strip()]
    return lines[-1] if lines else "empty error file"


class GridProgress(Callback):
    """
    Print one line per evaluation a trial reports (trial, samples, return, elapsed time, ETA of the grid)
    and one per failed trial, instead of Tune's status tables.

    The ETA divides the samples that the unfinished trials still have to simulate by the rate at which the
    grid simulated samples since this command started (trials resumed from a checkpoint count from there; the rows
    a trial reports again from its resume store are marked so and do not count).

    :param total_samples: the samples a trial simulates in all, from its Tune config
    :param stream: where to print
    :param clock: the time in seconds (a monotonic clock)
    """

    def __init__(self, total_samples: Callable[[dict[str, Any]], int], stream: TextIO | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.total_samples = total_samples
        self.stream = stream
        self.clock = clock
        self.started = clock()
        self.samples: dict[str, int] = {}  # latest samples per trial id
        self.baseline: int | None = None  # samples already simulated when this command started

    def _print(self, line: str) -> None:
        print(line, file=self.stream or sys.stdout, flush=True)

    def setup(self, **info: Any) -> None:
        # Tune calls this at the start of every run, also with the copy it restored for a resume
        self.started = self.clock()
        self.samples = {}
        self.baseline = None

    def on_step_begin(self, iteration: int, trials: list[Trial], **info: Any) -> None:
        if self.baseline is not None or not trials:
            return
        for trial in trials:  # restored trials start from what they had reported
            if trial.has_reported_at_least_once:
                self.samples[trial.trial_id] = int(trial.last_result.get(SAMPLES_KEY, 0))
        self.baseline = sum(self.samples.values())
        states = [trial.status for trial in trials]
        finished, failed = states.count(Trial.TERMINATED), states.count(Trial.ERROR)
        self._print(f"{trial_count(len(trials))}: {finished} finished, {failed} failed, "
                    f"{len(trials) - finished - failed} to run")

    def on_trial_result(self, iteration: int, trials: list[Trial], trial: Trial, result: dict, **info: Any) -> None:
        previous = self.samples.get(trial.trial_id, 0)
        self.samples[trial.trial_id] = int(result.get(SAMPLES_KEY, 0))
        value = result.get(RETURN_KEY)
        shown = "n/a" if value is None else f"{value:.2f}"
        line = f"{trial}  samples {self.samples[trial.trial_id]:,}/{self.total_samples(trial.config):,}  return {shown}"
        if result.get(REPLAYED_KEY):  # simulated before this command: not in its rate
            self.baseline = (self.baseline or 0) + self.samples[trial.trial_id] - previous
            self._print(f"{line}  (from the resume state)")
            return
        self._print(f"{line}  elapsed {clock_text(self.clock() - self.started)}  grid ETA {clock_text(self.eta(trials))}")

    def on_trial_error(self, iteration: int, trials: list[Trial], trial: Trial, **info: Any) -> None:
        self._print(f"{trial}  FAILED: {last_line(trial.error_file)}  (traceback: {trial.path}/error.txt)")

    def eta(self, trials: list[Trial]) -> float | None:
        """
        Seconds until the grid ends at the rate measured so far.

        :param trials: every trial of the grid
        :return: the ETA, or None before any sample was simulated
        """
        elapsed = self.clock() - self.started
        simulated = sum(self.samples.values()) - (self.baseline or 0)
        if simulated <= 0 or elapsed <= 0:
            return None
        remaining = sum(max(self.total_samples(trial.config) - self.samples.get(trial.trial_id, 0), 0)
                        for trial in trials if trial.status not in DONE_STATES)
        return remaining * elapsed / simulated
