"""The experiment grid (method x task x penalty x seed, plus partitions and oracle ablations) on Ray Tune."""

from __future__ import annotations

import json
import logging
import os
from dataclasses import asdict, dataclass, field
from typing import Any

from dnc_envs.backends import DEFAULT_BACKEND

from sb3_dnc.benchmark.budgets import BUDGETS, feature_spec, get_budget, with_overrides
from sb3_dnc.benchmark.resume import TrialStore, check_store_spec
from sb3_dnc.benchmark.trial import (
    TrialSettings,
    check_context_features,
    check_placement,
    check_worlds,
    run_trial,
    samples_per_iteration,
    trial_key,
    trial_resources,
)
from sb3_dnc.configurations import get_configuration
from sb3_dnc.dnc.variants import VARIANTS
from sb3_dnc.methods import (
    ABLATIONS,
    PARTITIONED_VARIANT,
    is_dnc,
    method_parts,
    paper_learner,
    table1_methods,
    uses_penalty,
)

EXPERIMENT_NAME = "grid"  # Tune's experiment folder under --out; fixed so that a rerun finds and resumes it
SPEC_FILE = "grid_spec.json"
#: a trial writes a checkpoint at least this often (seconds of its time), besides one at every evaluation
CHECKPOINT_EVERY_S = 20 * 60
TABLE1_METHODS = table1_methods()
# Appendix C: k-means with 2, 4, 8 contexts and the manual 2 x 2 grid ("grid4").
PARTITIONS: dict[str, tuple[int, str | None]] = {
    "kmeans2": (2, None),
    "kmeans4": (4, None),
    "kmeans8": (8, None),
    "grid4": (4, "grid"),
}
DEFAULT_PARTITION = "kmeans4"


@dataclass
class GridSpec:
    """
    What a grid runs; saved next to Tune's experiment so that a resume can check it is the same grid.

    :param tasks: task names (paper tasks, their variants of ``NAMED_TASKS`` or any Gymnasium id)
    :param methods: keys of :data:`sb3_dnc.methods.METHODS`
    :param penalties: the penalty sweep of the methods with a penalty
    :param seeds: random seeds
    :param budget: "paper", "cpu" or "smoke"
    :param partitions: keys of :data:`PARTITIONS` run for DnC (the default one for the other DnC variants)
    :param ablations: keys of :data:`ABLATIONS`
    :param normalize: VecNormalize on the training envs
    :param overrides: budget fields replaced for every task
    :param configuration: "paper" or "authors" (:data:`sb3_dnc.configurations.CONFIGURATIONS`), for every trial
    :param step_sizes: the TRPO baseline's step-size sweep (Section 6: five values per task; empty: the
        budget's D_KL only); the DnC variants keep the budget's
    :param context_features: per task, what DnC's k-means clusters on (observation indices for Box observations,
        Dict keys for Dict observations) instead of the task's own (``TaskSpec.context_features``, else "auto")
    :param backend: the training envs' physics, a name of ``dnc_envs.backends.BACKENDS``: "mujoco" (MuJoCo C) or
        "warp" (MuJoCo Warp); other backends than the default run the project's tasks only; evaluations run on
        MuJoCo C
    :param device: the models' torch device, and the backend's where it takes one (Warp's): "cpu" or "cuda" (one
        GPU per trial)
    :param worlds: slots of every trial's training env (None: one per context, 4 for TRPO); the iteration's
        samples must split evenly over them (and they over each DnC partition's contexts)
    """

    tasks: list[str]
    methods: list[str] = field(default_factory=lambda: list(TABLE1_METHODS))
    penalties: list[float] = field(default_factory=lambda: [0.01, 0.1, 1.0])
    seeds: list[int] = field(default_factory=lambda: [0, 1, 2, 3, 4])
    budget: str = "cpu"
    partitions: list[str] = field(default_factory=lambda: [DEFAULT_PARTITION])
    ablations: list[str] = field(default_factory=list)
    normalize: bool = True
    overrides: dict[str, Any] = field(default_factory=dict)
    configuration: str = "paper"
    step_sizes: list[float] = field(default_factory=list)
    context_features: dict[str, list[int | str]] = field(default_factory=dict)
    backend: str = DEFAULT_BACKEND
    device: str = "cpu"
    worlds: int | None = None

    @property
    def resources(self) -> dict[str, float]:
        """What Ray Tune reserves for a trial (:func:`~sb3_dnc.benchmark.trial.trial_resources`): one core, one GPU
        where the models run on CUDA, and what the backend needs on its device."""
        return trial_resources(self.backend, self.device)

    def validate(self) -> None:
        """
        Raise a ValueError on unknown methods, partitions, ablations, budgets, configurations, backends or devices
        (:func:`~sb3_dnc.benchmark.trial.check_placement`), or on context features for a task the grid does not run
        or that its observations do not have (makes one env of each such task).
        """
        for method in self.methods:
            is_dnc(method)
        get_configuration(self.configuration)
        check_placement(self.tasks, self.backend, self.device)
        if any(not 0 < size < float("inf") for size in self.step_sizes):
            raise ValueError(f"step sizes must be positive and finite, got {self.step_sizes}")
        unknown = [p for p in self.partitions if p not in PARTITIONS] + [a for a in self.ablations if a not in ABLATIONS]
        if unknown:
            raise ValueError(f"Unknown partitions/ablations {unknown}; expected {sorted(PARTITIONS)} / {sorted(ABLATIONS)}")
        if self.budget not in BUDGETS:
            raise ValueError(f"Unknown budget {self.budget!r}; expected one of {sorted(BUDGETS)}")
        if not (self.tasks and self.methods and self.seeds):
            raise ValueError("A grid needs at least one task, method and seed")
        others = sorted(set(self.context_features) - set(self.tasks))
        if others:
            raise ValueError(f"Context features for {others}, which the grid does not run; expected tasks among "
                             f"{self.tasks}")
        for task, features in self.context_features.items():
            check_context_features(task, feature_spec(features))
        for config in self._configs():
            check_worlds(TrialSettings.from_config(config))

    def _configs(self) -> list[dict[str, Any]]:
        """One Tune config per cell and task (seed 0): what a trial of each would be built from."""
        constants = param_space_constants(self)
        return [{**constants, "cell": entry, "task": task, "seed": 0} for entry in cells(self) for task in self.tasks]


def cell(method: str, penalty: float, partition: str, evaluate: str = "central",
         step_size: float | None = None) -> dict[str, Any]:
    """One (method, penalty, partition, evaluation, step size) combination (step size None: the budget's)."""
    n_contexts, kind = PARTITIONS[partition] if is_dnc(method) else (1, None)
    return {"method": method, "penalty": float(penalty), "partition_name": partition if is_dnc(method) else "none",
            "n_contexts": n_contexts, "partition": kind, "evaluate": evaluate,
            "step_size": None if step_size is None else float(step_size)}


def sweeps_step_size(method: str) -> bool:
    """Whether a method is the paper learner's (TRPO's) baseline, whose step size Section 6 sweeps per task."""
    variant, learner = method_parts(method)
    return variant is None and learner is paper_learner()


def sweeps_partitions(method: str) -> bool:
    """Whether a method is the variant whose partitions Appendix C compares (DnC, with any learner)."""
    variant, _ = method_parts(method)
    return variant is VARIANTS[PARTITIONED_VARIANT]


def cells(spec: GridSpec) -> list[dict[str, Any]]:
    """
    The method dimension of the grid: penalties only for methods that have one, partitions only for DnC.

    :param spec: the grid
    :return: the cells, without duplicates
    """
    out: list[dict[str, Any]] = []

    def add(method: str, partition: str, evaluate: str = "central") -> None:
        step_sizes = spec.step_sizes if spec.step_sizes and sweeps_step_size(method) else [None]
        for penalty in spec.penalties if uses_penalty(method) else [0.0]:
            for step_size in step_sizes:
                candidate = cell(method, penalty, partition, evaluate, step_size)
                if candidate not in out:
                    out.append(candidate)

    for method in spec.methods:
        for partition in spec.partitions if sweeps_partitions(method) else [DEFAULT_PARTITION]:
            add(method, partition)
    for ablation in spec.ablations:
        variant, evaluate = ABLATIONS[ablation]
        add(paper_learner().method(VARIANTS[variant]), DEFAULT_PARTITION, evaluate)
    return out


def param_space(spec: GridSpec, store: str, checkpoint_every_s: float, continue_from: str | None = None) -> dict[str, Any]:
    """
    Tune's param_space: a grid search over cells x tasks x seeds; budget, switches and the resume store are constants.

    :param spec: the grid
    :param store: the grid's resume store (:mod:`sb3_dnc.benchmark.resume`)
    :param checkpoint_every_s: the most seconds of a trial's time between two of its checkpoints
    :param continue_from: another grid's store whose trials this grid's start from (None: none)
    """
    from ray import tune

    return {
        "cell": tune.grid_search(cells(spec)),
        "task": tune.grid_search(list(spec.tasks)),
        "seed": tune.grid_search(list(spec.seeds)),
        **param_space_constants(spec),
        "resume_dir": store,
        "checkpoint_every_s": checkpoint_every_s,
        "continue_from": None if continue_from is None else os.path.abspath(continue_from),
    }


def store_record(spec: GridSpec) -> dict[str, Any]:
    """What a grid's resume store records of it: its arguments and every task's budget as resolved today (an edit of
    ``budgets.py`` under an unfinished grid would otherwise change its later trials unseen)."""
    budgets = {task: asdict(with_overrides(get_budget(spec.budget, task), **dict(spec.overrides)))
               for task in spec.tasks}
    return {**asdict(spec), "budgets": budgets}


def param_space_constants(spec: GridSpec) -> dict[str, Any]:
    """The entries of every trial's config that do not vary over the grid."""
    return {
        "budget": spec.budget,
        "normalize": spec.normalize,
        "overrides": dict(spec.overrides),
        "configuration": spec.configuration,
        "context_features": {task: list(features) for task, features in spec.context_features.items()},
        "backend": spec.backend,
        "device": spec.device,
        "worlds": spec.worlds,
    }


def experiment_dir(out: str) -> str:
    """Tune's experiment folder of a grid written to ``out``."""
    return os.path.join(os.path.abspath(out), EXPERIMENT_NAME)


def init_ray(address: str | None = None, num_cpus: int | None = None, temp_dir: str | None = None,
             verbose: bool = False) -> None:
    """
    Attach to a Ray cluster (``address``) or start a local Ray on this machine's cores, without dashboard.

    :param address: address of a running cluster ("auto" finds a local one); None starts a local Ray
    :param num_cpus: CPUs of the local Ray (None: all of this machine's)
    :param temp_dir: Ray's temporary folder for a local Ray (its socket paths must stay short)
    :param verbose: keep Ray's informational log lines (start-up, result files written)
    """
    import ray

    if ray.is_initialized():
        return
    level = logging.INFO if verbose else logging.WARNING
    if address:
        ray.init(address=address, logging_level=level)
    else:
        ray.init(num_cpus=num_cpus, include_dashboard=False, _temp_dir=temp_dir, log_to_driver=False,
                 logging_level=level)


def trial_samples(config: dict[str, Any]) -> int:
    """The samples a trial of the grid simulates in all, from its Tune config."""
    return TrialSettings.from_config(config).total_samples


def trial_start_samples(config: dict[str, Any]) -> int:
    """
    The samples a trial of the grid begins from: its latest checkpoint's, in the grid's store or else in the store
    it continues from (``--continue-from``), 0 without one.
    """
    key = trial_key(config)
    for root in (config.get("resume_dir"), config.get("continue_from")):
        if root and TrialStore(root, key).latest() is not None:
            return TrialStore(root, key).state().iteration * samples_per_iteration(TrialSettings.from_config(config))
    return 0


def store_folder(out: str, resume: str | None = None) -> str:
    """
    The resume store of a grid (absolute): ``resume`` where given (``--resume``), else ``OUT/resume``.

    :param out: the grid's folder
    :param resume: the store's folder, e.g. one in the repository (:data:`~sb3_dnc.benchmark.resume.REPOSITORY_STORE`)
    """
    return os.path.abspath(resume if resume is not None else os.path.join(out, "resume"))


def run_grid(spec: GridSpec, out: str, restart_errored: bool = False, verbose: bool = False,
             store: str | None = None, checkpoint_every_s: float = CHECKPOINT_EVERY_S,
             continue_from: str | None = None):
    """
    Run the grid with Tune, or resume it if ``out`` already holds it (finished trials are not redone).

    Every trial continues from its latest checkpoint in the grid's resume store, so a grid whose store is kept (e.g.
    in the repository, ``--resume``) continues on another machine with a new ``out``.

    Prints one line per evaluation and per failed trial (:class:`~sb3_dnc.benchmark.progress.GridProgress`).

    :param spec: the grid
    :param out: folder of the experiment (Tune's storage_path)
    :param restart_errored: on resume, rerun failed trials from scratch (default: keep them recorded as failed)
    :param verbose: also print Tune's status tables and log lines
    :param store: the grid's resume store (:func:`store_folder`; None: ``OUT/resume``)
    :param checkpoint_every_s: the most seconds of a trial's time between two of its checkpoints (it also writes one
        at every evaluation)
    :param continue_from: another grid's store: a trial without a checkpoint of its own starts from the same trial's
        there (its model, rows and clock), e.g. to carry trials on to a larger budget (``--iterations``)
    :return: Tune's ResultGrid
    """
    from ray import tune

    from sb3_dnc.benchmark.progress import GridProgress, QuietReporter, tune_output

    spec.validate()
    if checkpoint_every_s < 0:
        raise ValueError(f"checkpoint_every_s must be >= 0 (0: after every iteration), got {checkpoint_every_s!r}")
    store = store_folder(out, store)
    check_store_spec(store, store_record(spec))
    path = experiment_dir(out)
    trainable = tune.with_resources(run_trial, spec.resources)
    print(f"TensorBoard: tensorboard --logdir {path}  (trial T logs to {path}/T/tensorboard)", flush=True)
    if tune.Tuner.can_restore(path):
        _check_same_grid(spec, out)
        # Unfinished trials restart (from their last checkpoint if any); errored ones stay failed unless asked.
        tuner = tune.Tuner.restore(path, trainable, resume_unfinished=True, resume_errored=False,
                                   restart_errored=restart_errored)
    else:
        os.makedirs(out, exist_ok=True)
        with open(os.path.join(out, SPEC_FILE), "w") as handle:
            json.dump(asdict(spec), handle, indent=2)
        # Tune keeps this run config for every resume of the grid; tune_output picks Tune's tables or none per run.
        run_config = tune.RunConfig(
            name=EXPERIMENT_NAME,
            storage_path=os.path.abspath(out),
            # A crashing trial is recorded as failed (no retries) and the others go on.
            failure_config=tune.FailureConfig(max_failures=0, fail_fast=False),
            # a Tune checkpoint records only how many rows a trial reported; the model's are in the store
            checkpoint_config=tune.CheckpointConfig(num_to_keep=1),
            callbacks=[GridProgress(trial_samples, start_samples=trial_start_samples)],
            progress_reporter=QuietReporter(),
            verbose=1,
        )
        tune_config = tune.TuneConfig(trial_name_creator=trial_name, trial_dirname_creator=trial_name)
        space = param_space(spec, store, checkpoint_every_s, continue_from)
        tuner = tune.Tuner(trainable, param_space=space, run_config=run_config, tune_config=tune_config)
    with tune_output(verbose):
        return tuner.fit()


def trial_name(trial) -> str:
    """A short, readable trial name (Tune's default spells the whole config): the trial's key and Tune's id."""
    return f"{trial_key(trial.config)}_{trial.trial_id}"


def _check_same_grid(spec: GridSpec, out: str) -> None:
    """Tune resumes the stored grid as it was: refuse silently different arguments."""
    stored_path = os.path.join(out, SPEC_FILE)
    if not os.path.exists(stored_path):
        return
    with open(stored_path) as handle:
        # a grid stored before a field existed ran with its default
        stored = {**asdict(GridSpec(tasks=[])), **json.load(handle)}
    if stored != json.loads(json.dumps(asdict(spec))):
        raise ValueError(
            f"{out} holds another grid ({stored}); resume it with the same arguments or write to a new --out"
        )

