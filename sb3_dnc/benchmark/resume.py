"""What a grid needs to continue on another machine: per trial its latest checkpoint and the rows it reported.

A store is one folder per grid (``--resume`` keeps it in the repository, :data:`REPOSITORY_STORE`)::

    STORE/grid_spec.json            the grid; a resume with other arguments is refused
    STORE/<trial key>/LATEST        the name of the trial's latest complete checkpoint
    STORE/<trial key>/<checkpoint>/ model.zip, vecnormalize.pkl, clock.json and state.json (iteration, rows)

A checkpoint is written into a folder of its own and becomes the latest when ``LATEST`` is replaced (``os.replace``,
atomic on POSIX); only then is the previous one deleted. A process killed during a write leaves ``LATEST`` naming
the previous checkpoint, and the next write deletes the half-written folder. A finished trial keeps its last one
(from which a longer budget could continue it); once the grid is done its store moves to ``OUT/final_checkpoints``
(:func:`retire_store`), out of the repository, with every trial's final model.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

#: the repository folder of the unfinished grids' stores (``--resume``), one subfolder per grid
REPOSITORY_STORE = os.path.join("benchmarks", "resume")
LATEST = "LATEST"
STATE = "state.json"
STORE_SPEC = "grid_spec.json"
FINAL_CHECKPOINTS = "final_checkpoints"
#: set in the rows a resumed trial reports again from its store (simulated before this command), False in new ones
REPLAYED_KEY = "replayed"


@dataclass
class TrialState:
    """
    A trial's progress as a checkpoint records it.

    :param iteration: the policy iterations done
    :param rows: every metrics row the trial has reported, in order
    :param finished: the trial ran its whole budget
    """

    iteration: int = 0
    rows: list[dict[str, Any]] = field(default_factory=list)
    finished: bool = False


class TrialStore:
    """
    The checkpoints of one trial in a store: the latest complete one and nothing older.

    :param root: the grid's store folder
    :param key: the trial's key (the same on every machine: method, task, penalty, seed, ...)
    """

    def __init__(self, root: str, key: str) -> None:
        self.folder = os.path.join(root, key)

    def latest(self) -> str | None:
        """The folder of the latest complete checkpoint (None: none yet)."""
        pointer = os.path.join(self.folder, LATEST)
        if not os.path.isfile(pointer):
            return None
        with open(pointer) as handle:
            return os.path.join(self.folder, handle.read().strip())

    def state(self) -> TrialState:
        """The trial's progress at its latest checkpoint (a fresh trial's without one)."""
        folder = self.latest()
        if folder is None:
            return TrialState()
        with open(os.path.join(folder, STATE)) as handle:
            return TrialState(**json.load(handle))

    def save(self, state: TrialState, write_model: Callable[[str], None] | None) -> None:
        """
        Write a checkpoint and make it the latest, then delete the older one and any half-written folder.

        :param state: the trial's progress
        :param write_model: writes the model's files into the folder it is given (None: no model)
        """
        os.makedirs(self.folder, exist_ok=True)
        name = f"iteration_{state.iteration:06d}" + ("_finished" if state.finished else "")
        previous = self.latest()
        target = os.path.join(self.folder, name)
        if previous is not None and os.path.abspath(previous) == os.path.abspath(target):
            name += "_again"  # the same iteration written twice (a time checkpoint at an evaluation)
            target = os.path.join(self.folder, name)
        shutil.rmtree(target, ignore_errors=True)
        os.makedirs(target)
        if write_model is not None:
            write_model(target)
        _write_json(os.path.join(target, STATE), state.__dict__)
        _write_text(os.path.join(self.folder, LATEST), name)
        for entry in os.listdir(self.folder):
            path = os.path.join(self.folder, entry)
            if entry != name and os.path.isdir(path):
                shutil.rmtree(path)


    def adopt(self, source: TrialStore) -> bool:
        """
        Make another store's latest checkpoint of the trial this one's (a copy), e.g. to carry a grid's trial on to a
        larger budget in a grid of its own.

        :param source: the trial's folder in the other store
        :return: whether the other store had a checkpoint
        """
        folder = source.latest()
        if folder is None:
            return False

        def copy(target: str) -> None:
            for name in os.listdir(folder):
                if name != STATE:
                    shutil.copy2(os.path.join(folder, name), target)

        state = source.state()
        self.save(TrialState(state.iteration, state.rows), copy)
        return True


def stored_trials(root: str) -> dict[str, TrialState]:
    """
    The progress of every trial in a store (those without a checkpoint yet left out), by trial key.

    :param root: the grid's store folder
    """
    if not os.path.isdir(root):
        raise FileNotFoundError(f"{root} is not a resume store (no such folder)")
    states = {}
    for key in sorted(os.listdir(root)):
        if os.path.isdir(os.path.join(root, key)):
            state = TrialStore(root, key).state()
            if state.rows:
                states[key] = state
    return states


def status_lines(root: str) -> list[str]:
    """
    A store's trials, one line each: iterations, samples and the latest evaluation (what ``status`` prints).

    :param root: the grid's store folder
    """
    lines = []
    for key, state in stored_trials(root).items():
        row = state.rows[-1]
        success = row.get("eval_success_rate", float("nan"))
        metric = row.get("eval_metric", float("nan"))
        lines.append(f"{key}  {'finished' if state.finished else 'running '}  iteration {state.iteration}  "
                     f"last evaluation: samples {int(row.get('timesteps', 0)):,}  "
                     f"return {row.get('eval_return', float('nan')):.2f}  success {success:.2f}  metric {metric:.3f}  "
                     f"hours {row.get('wall_time_s', 0.0) / 3600:.2f}")
    return lines


def evaluation_table(root: str, seed: int) -> list[str]:
    """
    Every stored evaluation of one seed's trials side by side, a line per number of samples: return with mean
    actions, success rate and task metric of each trial (what ``status --seed`` prints).

    :param root: the grid's store folder
    :param seed: the trials' seed
    """
    trials = {key: state for key, state in stored_trials(root).items() if key.endswith(f"_s{seed}")}
    if not trials:
        return []
    width = 26
    lines = [f"{'samples':>10}  " + "  ".join(f"{key.split('_kmeans')[0].split('_none')[0]:>{width}}" for key in trials),
             f"{'':>10}  " + "  ".join(f"{'return success metric':>{width}}" for _ in trials)]
    by_samples: dict[int, dict[str, dict[str, Any]]] = {}
    for key, state in trials.items():
        for row in state.rows:
            by_samples.setdefault(int(row.get("timesteps", 0)), {})[key] = row
    for samples in sorted(by_samples):
        cells = []
        for key in trials:
            row = by_samples[samples].get(key)
            cells.append(f"{row.get('eval_return', math.nan):9.2f} {row.get('eval_success_rate', math.nan):7.2f} "
                         f"{row.get('eval_metric', math.nan):8.3f}" if row else " " * width)
        lines.append(f"{samples:>10,}  " + "  ".join(cells))
    return lines


def recorded_spec(root: str) -> dict[str, Any] | None:
    """The grid a store records (:func:`check_store_spec`), or None for a folder that records none."""
    path = os.path.join(root, STORE_SPEC)
    if not os.path.isfile(path):
        return None
    with open(path) as handle:
        return json.load(handle)


def check_store_spec(root: str, spec: dict[str, Any]) -> None:
    """
    Record the grid in a new store, or refuse a store that holds another grid.

    A store written before a key of the record existed (the budgets' resolved fields) takes today's value of that key
    and keeps it from then on.

    :param root: the grid's store folder
    :param spec: the grid's arguments (``dataclasses.asdict`` of its ``GridSpec``) and every task's resolved budget
    """
    path = os.path.join(root, STORE_SPEC)
    spec = json.loads(json.dumps(spec))
    stored = recorded_spec(root)
    if stored is not None:
        if {key: value for key, value in spec.items() if key in stored} != stored:
            raise ValueError(f"The resume state in {root} is another grid's ({stored}), or its budget has been "
                             "edited since; run that grid's command with the code it was started with, or give this "
                             "one a store of its own")
        if stored.keys() != spec.keys():
            _write_json(path, spec)
        return
    os.makedirs(root, exist_ok=True)
    _write_json(path, spec)


def retire_store(root: str, out: str) -> str:
    """
    Move a finished grid's store out of the repository into ``OUT/final_checkpoints``: each trial's last checkpoint,
    its final model (``benchmarks/goal_reach.py --store``, ``DnC.load``), replacing an earlier grid's there.

    :param root: the store
    :param out: the grid's ``--out``
    :return: where the checkpoints are now
    """
    target = os.path.join(out, FINAL_CHECKPOINTS)
    if os.path.abspath(root) != os.path.abspath(target):
        shutil.rmtree(target, ignore_errors=True)
        shutil.move(root, target)
    return target


def _write_json(path: str, value: Any) -> None:
    _write_text(path, json.dumps(value, indent=1))


def _write_text(path: str, text: str) -> None:
    """Write a file so that a reader sees the old or the new content, never a part (write, flush, rename)."""
    temporary = f"{path}.tmp"
    with open(temporary, "w") as handle:
        handle.write(text)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(temporary, path)
