"""Console progress of a grid: one line per finished evaluation, one per failed trial (a Ray Tune callback)."""

from __future__ import annotations

import datetime
import heapq
import logging
import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TextIO

import numpy as np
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


def trial_method(config: dict[str, Any]) -> str | None:
    """The method of a grid trial's Tune config (its cell's; None without one): trials of a method simulate at
    about one rate."""
    return config.get("cell", {}).get("method")


class GridProgress(Callback):
    """
    Print one line per evaluation a trial reports (trial, samples, return, elapsed time, ETA of the grid)
    and one per failed trial, instead of Tune's status tables.

    The ETA schedules what is left at the rates measured in this command: each running trial's remaining samples
    at its own rate since it started (the rows a trial reports again from its resume store were simulated before and
    do not count), each waiting trial's at the mean rate of the measured trials of its method (of all of them where
    its method has none yet; :func:`trial_method`), the waiting trials taking the running trials' places one by one
    as those end. Methods that simulate at different rates (PPO several times DnC's) then give the grid's end, not
    the fastest method's.

    A waiting trial that has reported nothing to Tune starts from ``start_samples`` (a checkpoint in the grid's store
    on a fresh clone, or in the store ``--continue-from`` names), not from 0.

    :param total_samples: the samples a trial simulates in all, from its Tune config
    :param stream: where to print
    :param clock: the time in seconds (a monotonic clock)
    :param start_samples: the samples a trial begins from, from its Tune config (None: 0)
    """

    #: the callbacks of grids begun before it existed, restored by Tune for a resume, have none
    start_samples: Callable[[dict[str, Any]], int] | None = None

    def __init__(self, total_samples: Callable[[dict[str, Any]], int], stream: TextIO | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 start_samples: Callable[[dict[str, Any]], int] | None = None) -> None:
        self.total_samples = total_samples
        self.stream = stream
        self.clock = clock
        self.start_samples = start_samples
        self.setup()

    def _print(self, line: str) -> None:
        print(line, file=self.stream or sys.stdout, flush=True)

    def setup(self, **info: Any) -> None:
        # Tune calls this at the start of every run, also with the copy it restored for a resume
        self.started = self.clock()
        self.samples: dict[str, int] = {}  # latest samples per trial id
        self.reported: dict[str, float] = {}  # time of each trial's latest report in this command
        self.anchors: dict[str, tuple[float, int]] = {}  # (time, samples) each trial's rate counts from
        self.starts: dict[str, int] = {}  # samples each waiting trial begins from (read once)
        self.counted = False  # the header printed, the restored trials' samples read

    def on_step_begin(self, iteration: int, trials: list[Trial], **info: Any) -> None:
        if self.counted or not trials:
            return
        self.counted = True
        for trial in trials:  # restored trials start from what they had reported
            if trial.has_reported_at_least_once:
                self.samples[trial.trial_id] = int(trial.last_result.get(SAMPLES_KEY, 0))
        states = [trial.status for trial in trials]
        finished, failed = states.count(Trial.TERMINATED), states.count(Trial.ERROR)
        self._print(f"{trial_count(len(trials))}: {finished} finished, {failed} failed, "
                    f"{len(trials) - finished - failed} to run")

    def on_trial_start(self, iteration: int, trials: list[Trial], trial: Trial, **info: Any) -> None:
        self.anchors[trial.trial_id] = (self.clock(), self.samples.get(trial.trial_id, 0))

    def on_trial_result(self, iteration: int, trials: list[Trial], trial: Trial, result: dict, **info: Any) -> None:
        self.samples[trial.trial_id] = int(result.get(SAMPLES_KEY, 0))
        value = result.get(RETURN_KEY)
        shown = "n/a" if value is None else f"{value:.2f}"
        line = f"{trial}  samples {self.samples[trial.trial_id]:,}/{self.total_samples(trial.config):,}  return {shown}"
        if result.get(REPLAYED_KEY):  # simulated before this command: not in its rate
            self.anchors[trial.trial_id] = (self.anchors.get(trial.trial_id, (self.clock(), 0))[0],
                                            self.samples[trial.trial_id])
            self._print(f"{line}  (from the resume state)")
            return
        self.reported[trial.trial_id] = self.clock()
        self._print(f"{line}  elapsed {clock_text(self.clock() - self.started)}  grid ETA {clock_text(self.eta(trials))}")

    def on_trial_error(self, iteration: int, trials: list[Trial], trial: Trial, **info: Any) -> None:
        self._print(f"{trial}  FAILED: {last_line(trial.error_file)}  (traceback: {trial.path}/error.txt)")

    def rate(self, trial: Trial) -> float | None:
        """Samples per second a trial has simulated in this command (None before its first report of new ones)."""
        if trial.trial_id not in self.reported:
            return None
        began, samples = self.anchors.get(trial.trial_id, (self.started, 0))
        seconds = self.reported[trial.trial_id] - began
        simulated = self.samples[trial.trial_id] - samples
        return simulated / seconds if simulated > 0 and seconds > 0 else None

    def _samples_done(self, trial: Trial) -> int:
        if trial.trial_id in self.samples:
            return self.samples[trial.trial_id]
        if trial.trial_id not in self.starts:
            self.starts[trial.trial_id] = self.start_samples(trial.config) if self.start_samples else 0
        return self.starts[trial.trial_id]

    def eta(self, trials: list[Trial]) -> float | None:
        """
        Seconds until the grid ends at the rates measured so far.

        :param trials: every trial of the grid
        :return: the ETA, or None before any rate was measured
        """
        rates = {trial.trial_id: rate for trial in trials if (rate := self.rate(trial)) is not None}
        if not rates:
            return None
        by_group: dict[Any, list[float]] = {}
        for trial in trials:
            if trial.trial_id in rates:
                by_group.setdefault(trial_method(trial.config), []).append(rates[trial.trial_id])
        every = [rate for group in by_group.values() for rate in group]
        now = self.clock()
        running, waiting = [], []
        for trial in trials:
            if trial.status in DONE_STATES:
                continue
            left = max(self.total_samples(trial.config) - self._samples_done(trial), 0)
            rate = rates.get(trial.trial_id) or float(np.mean(by_group.get(trial_method(trial.config), every)))
            seconds = left / rate
            if trial.status == Trial.RUNNING:  # it has simulated on since its latest report
                running.append(max(seconds - (now - self.reported.get(trial.trial_id, now)), 0.0))
            else:
                waiting.append(seconds)
        ends = sorted(running) or [0.0]
        for seconds in waiting:  # each in the place that frees first
            heapq.heapreplace(ends, ends[0] + seconds)
        return max(ends)
