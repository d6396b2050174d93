"""The Ray Tune trainable: train one method on one task with one penalty and seed, evaluating as it goes."""

from __future__ import annotations

import copy
import json
import os
import re
import tempfile
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from dnc_envs.backends import BACKENDS, DEFAULT_BACKEND, check_backend, get_backend
from gymnasium import spaces
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from sb3_dnc.benchmark.budgets import (
    PAPER_TASKS,
    REFERENCE_CONTEXTS,
    TASK_METRICS,
    Budget,
    TaskSpec,
    feature_spec,
    get_budget,
    resolve_task,
    with_overrides,
)
from sb3_dnc.benchmark.peers import GoalDistance, import_task_package
from sb3_dnc.benchmark.resume import REPLAYED_KEY, TrialState, TrialStore
from sb3_dnc.configurations import Configuration, get_configuration, merge_options
from sb3_dnc.dnc.central_rl import central_min_steps, whole_episode_steps
from sb3_dnc.dnc.contexts import select_features
from sb3_dnc.dnc.diagnostics import policy_divergences
from sb3_dnc.dnc.dnc import PAPER_NET_ARCH, DnC
from sb3_dnc.dnc.observations import index_observations, stack_observations
from sb3_dnc.dnc.policies import MlpPolicy, MultiInputPolicy
from sb3_dnc.methods import METHODS, arrange_kwargs, is_dnc, learner_of

# Keys of the last step's info recorded at the end of every evaluation episode (whichever the task reports).
INFO_KEYS = ("is_success", "distance_to_target", "distance_to_goal", "forward_progress", "distance_to_hand",
             "reward_dist", "success")
N_EVAL_ENVS = 4  # parallel evaluation envs; evaluate_policy balances the episodes over them
EVAL_SEED_OFFSET = 10_000  # evaluation episodes are seeded apart from the training envs' seeds
MARKER_FILE = "invocations.txt"  # one line per start of the trainable in a trial dir (for resume checks)
CHECKPOINT_MODEL = "model.zip"
CHECKPOINT_VECNORMALIZE = "vecnormalize.pkl"
CHECKPOINT_CLOCK = "clock.json"
REPORTED_FILE = "reported.json"  # a Tune checkpoint's one file: the rows the trial has reported
#: the devices a trial's model may run on (torch's names)
TORCH_DEVICES = re.compile(r"cpu|cuda(:\d+)?")
# the central policy as the authors trained it: also one distillation epoch every iteration (never R iterations stale)
DISTILLATION_KWARGS = {"between_distillations": "authors"}


@dataclass(frozen=True)
class TrialSettings:
    """
    One cell of the grid, read from a Tune config.

    :param task: the task name (see :func:`resolve_task`)
    :param method: a key of :data:`sb3_dnc.methods.METHODS`
    :param penalty: the penalty coefficient alpha (ignored by methods without a penalty)
    :param n_contexts: number of contexts (DnC variants)
    :param partition: None (k-means) or "grid" (the env's manual 2 x 2 grid)
    :param evaluate: "central" (the central policy) or "local_ensemble" (the oracle ensemble, Appendix D)
    :param seed: random seed
    :param budget: the budget's name
    :param normalize: train under VecNormalize (observations and rewards)
    :param overrides: budget fields replaced for this grid
    :param configuration: "paper" or "authors" (:data:`sb3_dnc.configurations.CONFIGURATIONS`)
    :param step_size: the TRPO step size D_KL of this cell (None: the budget's)
    :param context_features: what DnC's k-means clusters on for this grid (observation indices or Dict keys);
        None: the task's (:attr:`TaskSpec.context_features`)
    :param backend: the training env's physics, a name of ``dnc_envs.backends.BACKENDS``: "mujoco" (MuJoCo C) or
        "warp" (MuJoCo Warp); other backends than the default run the project's tasks only; the evaluation env is
        MuJoCo C's in every case
    :param device: the torch device of the model, also the backend's where it takes one (Warp): "cpu" or "cuda"
    :param worlds: slots of the training env (None: one per context for DnC variants, ``REFERENCE_CONTEXTS``
        for the others); each slot steps ``samples_per_iteration / worlds`` times per iteration, so a batched
        backend takes the same batch in fewer, wider steps
    """

    task: str
    method: str
    penalty: float
    n_contexts: int
    partition: str | None
    evaluate: str
    seed: int
    budget: str
    normalize: bool = True
    overrides: tuple[tuple[str, Any], ...] = ()
    configuration: str = "paper"
    step_size: float | None = None
    context_features: tuple[int, ...] | tuple[str, ...] | None = None
    backend: str = DEFAULT_BACKEND
    device: str = "cpu"
    worlds: int | None = None

    @classmethod
    def from_config(cls, config: dict[str, Any]) -> TrialSettings:
        """The settings of a Tune config (the cell's keys merged with task, seed and the grid constants)."""
        cell = config["cell"]
        features = config.get("context_features", {}).get(config["task"])
        return cls(
            task=config["task"],
            method=cell["method"],
            penalty=float(cell["penalty"]),
            n_contexts=int(cell["n_contexts"]),
            partition=cell["partition"],
            evaluate=cell["evaluate"],
            seed=int(config["seed"]),
            budget=config["budget"],
            normalize=bool(config.get("normalize", True)),
            overrides=tuple(sorted(config.get("overrides", {}).items())),
            configuration=config.get("configuration", "paper"),
            step_size=cell.get("step_size"),
            context_features=None if features is None else feature_spec(features),
            backend=config.get("backend", DEFAULT_BACKEND),
            device=config.get("device", "cpu"),
            worlds=config.get("worlds"),
        )

    @property
    def spec(self) -> TaskSpec:
        """The task's Gymnasium id and arguments."""
        return resolve_task(self.task)

    @property
    def features(self) -> tuple[int, ...] | tuple[str, ...] | str:
        """What DnC's k-means clusters on: this grid's features, else the task's, else ``"auto"``."""
        for features in (self.context_features, self.spec.context_features):
            if features is not None:
                return features
        return "auto"

    @property
    def schedule(self) -> Budget:
        """The task's budget with this grid's overrides and this cell's step size."""
        return with_overrides(get_budget(self.budget, self.task), **dict(self.overrides), target_kl=self.step_size)

    @property
    def options(self) -> Configuration:
        """The configuration's options (paper or authors)."""
        return get_configuration(self.configuration)

    @property
    def normalized(self) -> bool:
        """Whether the trial trains under VecNormalize: the configuration's choice, else the grid's."""
        return self.normalize if self.options.normalize is None else self.options.normalize

    @property
    def total_samples(self) -> int:
        """The samples the trial simulates in all, the central policy's own rollouts included."""
        return self.schedule.iterations * samples_per_iteration(self)


def samples_per_iteration(settings: TrialSettings) -> int:
    """
    Samples a trial simulates per iteration: the budget's, plus the central policy's own rollouts where the
    configuration gives DnC ``central_rl`` (every slot, whole episodes after ``n_steps // n_contexts`` steps: one
    context's batch, :func:`~sb3_dnc.dnc.central_rl.whole_episode_steps`).
    """
    budget = settings.schedule.samples_per_iteration
    if not is_dnc(settings.method):
        return budget
    if not settings.options.method_options(settings.method, settings.spec.budget_key).get("central_rl"):
        return budget
    slots = n_train_envs(settings)
    least = central_min_steps(budget // slots, settings.n_contexts)
    return budget + slots * whole_episode_steps(least, time_limit(settings))


def time_limit(settings: TrialSettings) -> int:
    """The time limit of a trial's training episodes: the task's or budget's cap, else the registered one."""
    import gymnasium as gym

    kwargs = task_env_kwargs(settings.spec, settings.schedule, settings.options)
    if "max_episode_steps" in kwargs:
        return int(kwargs["max_episode_steps"])
    import_task_package(settings.spec.package)
    return int(gym.spec(settings.spec.env_id).max_episode_steps)


def make_env(spec: TaskSpec, n_envs: int, seed: int, schedule: Budget, configuration: Configuration,
             backend: str = DEFAULT_BACKEND, device: str = "cpu") -> VecEnv:
    """
    ``n_envs`` monitored copies of the task (``dnc_envs.make_any_vec_env``): the project's tasks as one batched
    VecEnv on the physics backend (MuJoCo C's batch on one thread, MuJoCo Warp on ``device``...), other ids as a
    DummyVecEnv.

    :param spec: the task
    :param n_envs: number of copies
    :param seed: seed of the first copy (the others get seed + i)
    :param schedule: the budget (its ``max_episode_steps`` caps the episode length)
    :param configuration: the configuration, whose task options the project's tasks get
    :param backend: a name of ``dnc_envs.backends.BACKENDS``; other backends than the default run the project's
        tasks only
    :param device: the trial's device ("cpu", "cuda" or "cuda:N"), also the backend's where it takes one
    :return: the VecEnv
    """
    from dnc_envs import make_any_vec_env  # also registers the paper's tasks in this worker

    import_task_package(spec.package)  # a peer task's ids, registered in this worker process
    physics = get_backend(backend)
    # one thread: Tune gives every trial one core
    return make_any_vec_env(spec.env_id, n_envs=n_envs, seed=seed, env_kwargs=task_env_kwargs(spec, schedule, configuration),
                            n_threads=1 if physics.threaded else None, backend=backend,
                            device=physics.device_for(device),
                            time_feature=configuration.time_feature and spec.env_id in PAPER_TASKS,
                            wrapper_class=GoalDistance if spec.goal_distance else None)


def task_env_kwargs(spec: TaskSpec, schedule: Budget, configuration: Configuration) -> dict[str, Any]:
    """The keyword arguments a trial makes its task with: the task's, its episode cap, the configuration's options."""
    import gymnasium as gym

    kwargs = dict(spec.env_kwargs)
    caps = [steps for steps in (spec.max_episode_steps, schedule.max_episode_steps) if steps is not None]
    if caps:
        steps = min(caps)
        kwargs["max_episode_steps"] = steps
    if spec.env_id in PAPER_TASKS:
        kwargs.update(configuration.env_kwargs)
        if configuration.horizon_termination:  # the episode's last step ends it, with no value after it
            kwargs["horizon"] = kwargs.get("max_episode_steps", gym.spec(spec.env_id).max_episode_steps)
    return kwargs


def check_placement(tasks: list[str], backend: str, device: str) -> None:
    """
    Refuse a backend or device a grid cannot run, before any trial starts: a backend the registry
    (``dnc_envs.backends.BACKENDS``) lacks, a device torch cannot name, a backend other than the default for a task
    that is not one of the project's (peer tasks are Gymnasium envs of their own packages), or a device the backend
    cannot use here (its library missing, a CUDA device this machine lacks).

    :param tasks: the grid's task names (see :func:`resolve_task`)
    :param backend: a name of ``dnc_envs.backends.BACKENDS``
    :param device: "cpu", "cuda" or "cuda:N"
    """
    from dnc_envs.batched import is_task

    if backend not in BACKENDS:
        raise ValueError(f"Unknown backend {backend!r}; expected one of {', '.join(BACKENDS)}")
    if not isinstance(device, str) or TORCH_DEVICES.fullmatch(device) is None:
        raise ValueError(f"Unknown device {device!r}; expected 'cpu', 'cuda' or 'cuda:N'")
    physics = BACKENDS[backend]
    if backend != DEFAULT_BACKEND:
        others = [task for task in tasks if not is_task(resolve_task(task).env_id)]
        if others:
            raise ValueError(f"--backend {backend} runs the project's tasks ({', '.join(PAPER_TASKS)} and their "
                             f"variants) only, not {', '.join(others)} (Gymnasium envs of other packages): run those "
                             f"with --backend {DEFAULT_BACKEND}")
    # the library installed, the device present (a threaded backend gets its thread count in the trial)
    check_backend(backend, physics.device_for(device), None)
    if device.startswith("cuda") and not th.cuda.is_available():
        raise ValueError(f"--device {device}: torch finds no CUDA GPU on this machine; use --device cpu")


def trial_resources(backend: str, device: str) -> dict[str, float]:
    """
    What Ray Tune reserves for a trial: one core, one GPU where the model runs on CUDA, and what the backend needs
    on its device (``dnc_envs.backends.Backend.resources``), each the most that one of them asks for.

    :param backend: a name of ``dnc_envs.backends.BACKENDS``
    :param device: the trial's device ("cpu", "cuda" or "cuda:N")
    """
    needs: dict[str, float] = {"cpu": 1, **({"gpu": 1} if device.startswith("cuda") else {})}
    physics = get_backend(backend)
    for resource, amount in physics.resources(physics.device_for(device)).items():
        needs[resource] = max(needs.get(resource, 0), amount)
    return needs


def n_train_envs(settings: TrialSettings) -> int:
    """Env copies of a trial: its ``worlds``, else one per context for DnC variants, ``REFERENCE_CONTEXTS`` for TRPO."""
    if settings.worlds is not None:
        return settings.worlds
    return settings.n_contexts if is_dnc(settings.method) else REFERENCE_CONTEXTS


def steps_per_slot(settings: TrialSettings) -> int:
    """Steps of every training slot per iteration (``n_steps``): the iteration's samples over the slots."""
    return settings.schedule.samples_per_iteration // n_train_envs(settings)


def check_worlds(settings: TrialSettings) -> None:
    """
    Refuse training slots that do not split the iteration's samples evenly (or, for DnC, over the contexts).

    :param settings: the trial
    """
    worlds, total = settings.worlds, settings.schedule.samples_per_iteration
    if worlds is None:
        return
    step = settings.n_contexts if is_dnc(settings.method) else 1
    if worlds < 1 or total % worlds or worlds % step:
        fits = [n for n in range(step, max(worlds, step) + 1, step) if total % n == 0]
        raise ValueError(f"--worlds {worlds}: {settings.task}'s {total:,} samples per iteration must split evenly over "
                         f"the slots, and the slots over {step} context(s) ({settings.method}); the nearest below is "
                         f"{fits[-1] if fits else step}")


def make_train_env(settings: TrialSettings) -> VecEnv:
    """The training VecEnv of a trial (DnC restricts its slots to contexts itself), under VecNormalize if asked."""
    return _maybe_normalize(make_env(settings.spec, n_train_envs(settings), settings.seed, settings.schedule,
                                     settings.options, settings.backend, settings.device), settings.normalized)


def policy_for(observation_space: spaces.Space) -> type:
    """
    The policy of every method for an observation space: :mod:`sb3_dnc.dnc.policies`' ``MultiInputPolicy`` for
    Dict observations, its ``MlpPolicy`` for the others (both with the ``min_std`` option).
    """
    return MultiInputPolicy if isinstance(observation_space, spaces.Dict) else MlpPolicy


def task_observation_space(spec: TaskSpec) -> spaces.Space:
    """The observation space of a task (one env made and closed), its id registered first where it needs it."""
    import dnc_envs  # noqa: F401  (registers the project's tasks)
    import gymnasium as gym

    import_task_package(spec.package)
    env = gym.make(spec.env_id, **spec.env_kwargs)
    try:
        return env.observation_space
    finally:
        env.close()


def check_context_features(task: str, features: tuple[int, ...] | tuple[str, ...]) -> None:
    """
    Refuse context features that a task's observations do not have: Dict keys for a Box observation, indices for
    a Dict observation (name its keys instead), indices out of range, unknown keys.

    :param task: the task name (see :func:`resolve_task`)
    :param features: observation indices (Box observations) or Dict keys (Dict observations)
    """
    space = task_observation_space(resolve_task(task))
    keys = all(isinstance(feature, str) for feature in features)
    if isinstance(space, spaces.Dict) and not keys:
        raise ValueError(f"Context features {list(features)} of {task}: its observations are a Dict; expected Dict keys, "
                         f"some of {list(space.spaces)}")
    try:
        select_features(stack_observations([space.sample()]), space, list(features))
    except ValueError as error:
        raise ValueError(f"Context features of {task}: {error}") from error


def build_model(settings: TrialSettings, tensorboard_log: str | None) -> BaseAlgorithm:
    """
    The algorithm of a trial at its budget; every method simulates ``schedule.samples_per_iteration`` per iteration.

    DnC variants split them evenly over their contexts (with 2 contexts each local gets twice the samples of
    the 4-context reference) and train the central policy on the authors' schedule (one distillation epoch
    on every iteration's states), so every evaluation scores a central policy distilled from the local
    policies of that iteration. TRPO gets all the samples in one batch from ``REFERENCE_CONTEXTS`` env copies.
    Every method gets its learner's grid settings (:class:`sb3_dnc.methods.Learner`): the TRPO-based ones the
    paper's step size D_KL (the baseline hands sb3-contrib ``D_KL / |A|``), PPO's and A2C's their learning rate
    (PPO's minibatch too), so at equal samples per iteration
    they take the same number of minibatch steps of the same size.

    :param settings: the trial
    :param tensorboard_log: TensorBoard folder (None: none)
    :return: the model, with its training env
    """
    schedule = settings.schedule
    total = schedule.samples_per_iteration
    learner = learner_of(settings.method)
    steps = {**learner.grid_settings(schedule.target_kl), **schedule.learner_settings.get(learner.name, {})}
    common = dict(seed=settings.seed, tensorboard_log=tensorboard_log, device=settings.device)
    options = settings.options
    env = make_train_env(settings)
    policy = policy_for(env.observation_space)
    if is_dnc(settings.method):
        if total % settings.n_contexts:
            raise ValueError(f"{total} samples per iteration do not split over {settings.n_contexts} contexts")
        dnc_options = merge_options({"distillation_kwargs": DISTILLATION_KWARGS},
                                    arrange_kwargs(settings.method, steps),
                                    options.method_options(settings.method, settings.spec.budget_key))
        features = settings.features
        return on_one_core(METHODS[settings.method](
            policy, env, n_contexts=settings.n_contexts, penalty=settings.penalty, partition=settings.partition,
            context_features=features if isinstance(features, str) else list(features),
            distillation_period=schedule.distillation_period, n_steps=steps_per_slot(settings),
            n_partition_samples=schedule.n_partition_samples, policy_kwargs=dict(options.policy_kwargs),
            **dnc_options, **common,
        ))
    # Appendix A's net, as DnC's default
    policy_kwargs = dict(net_arch=dict(pi=list(PAPER_NET_ARCH), vf=list(PAPER_NET_ARCH)), **options.policy_kwargs)
    return METHODS[settings.method](policy, env, n_steps=steps_per_slot(settings), policy_kwargs=policy_kwargs,
                                    **options.method_options(settings.method, settings.spec.budget_key),
                                    **common, **steps)


class TrialClock:
    """
    Wall-clock and CPU seconds a trial has run, counted on across the processes that continue it from its
    checkpoints (the time a checkpoint's reading holds plus this process's own).

    :param wall_offset: wall-clock seconds the trial had run before this process
    :param cpu_offset: CPU seconds the trial had used before this process
    """

    def __init__(self, wall_offset: float = 0.0, cpu_offset: float = 0.0) -> None:
        self.wall_offset, self.cpu_offset = wall_offset, cpu_offset
        self._started = time.time()

    def reading(self) -> dict[str, float]:
        """``wall_time_s`` and ``cpu_time_s`` of the trial so far (CPU time of this process since it started)."""
        return {"wall_time_s": self.wall_offset + time.time() - self._started,
                "cpu_time_s": self.cpu_offset + time.process_time()}

    @staticmethod
    def save(reading: dict[str, float], folder: str) -> None:
        """Store a :meth:`reading` with a checkpoint."""
        with open(os.path.join(folder, CHECKPOINT_CLOCK), "w") as handle:
            json.dump(reading, handle)

    @classmethod
    def resume(cls, folder: str) -> TrialClock:
        """The clock of a trial continued from the checkpoint in ``folder`` (from zero if it has no clock)."""
        path = os.path.join(folder, CHECKPOINT_CLOCK)
        if not os.path.exists(path):
            return cls()
        with open(path) as handle:
            reading = json.load(handle)
        return cls(float(reading["wall_time_s"]), float(reading["cpu_time_s"]))


def save_checkpoint(model: BaseAlgorithm, folder: str) -> None:
    """Save the model and its VecNormalize statistics (if any) into ``folder``."""
    model.save(os.path.join(folder, CHECKPOINT_MODEL))
    if model.get_vec_normalize_env() is not None:
        model.get_vec_normalize_env().save(os.path.join(folder, CHECKPOINT_VECNORMALIZE))


def load_checkpoint(settings: TrialSettings, folder: str, tensorboard_log: str | None,
                    iteration: int = 0) -> BaseAlgorithm:
    """
    The model of a checkpoint from :func:`save_checkpoint`, with a fresh training env under the saved statistics.

    The continued run draws from seeds of its own (:func:`resume_seed`), so that two resumes from one checkpoint
    train alike; its episodes start anew (those in flight at the checkpoint are not stored).

    :param settings: the trial
    :param folder: the checkpoint's folder
    :param tensorboard_log: TensorBoard folder of the continued run
    :param iteration: the iterations the checkpoint had done (seeds the continued run)
    :return: the model, ready to continue learning
    """
    seed = resume_seed(settings, iteration)
    env = make_env(settings.spec, n_train_envs(settings), seed, settings.schedule, settings.options,
                   settings.backend, settings.device)
    stats = os.path.join(folder, CHECKPOINT_VECNORMALIZE)
    if os.path.exists(stats):
        env = VecNormalize.load(stats, env)
    model = METHODS[settings.method].load(os.path.join(folder, CHECKPOINT_MODEL), env=env, device=settings.device)
    model.set_random_seed(seed)
    model.tensorboard_log = tensorboard_log
    return on_one_core(model)


def resume_seed(settings: TrialSettings, iteration: int) -> int:
    """The seed of a trial continued from its checkpoint at ``iteration``: one stream per trial seed and iteration."""
    return int(np.random.SeedSequence([settings.seed, iteration]).generate_state(1)[0] % 2**31)


def on_one_core(model: BaseAlgorithm) -> BaseAlgorithm:
    """A trial's model on its one core: a DnC model fits its critics on the updates' thread (the same weights) and
    updates with one torch thread."""
    if isinstance(model, DnC):
        model.critic_fit.concurrent = False
        model.update_threads = 1
    return model


def start_trial(settings: TrialSettings, folder: str | None, tensorboard_log: str | None,
                iteration: int = 0) -> tuple[BaseAlgorithm, TrialClock]:
    """
    The model and clock a trial's process starts from: new ones, or those of the checkpoint it continues.

    :param settings: the trial
    :param folder: the checkpoint's folder (None: a new trial)
    :param tensorboard_log: TensorBoard folder of the run
    :param iteration: the iterations the checkpoint had done
    :return: the model and the trial's clock
    """
    if folder is None:
        return build_model(settings, tensorboard_log), TrialClock()
    return load_checkpoint(settings, folder, tensorboard_log, iteration), TrialClock.resume(folder)


def _maybe_normalize(env: VecEnv, normalize: bool) -> VecEnv:
    return VecNormalize(env, norm_obs=True, norm_reward=True) if normalize else env


def eval_seed(settings: TrialSettings) -> int:
    """Seed of the evaluation episodes: the same for every evaluation of every trial of this training seed."""
    return settings.seed + EVAL_SEED_OFFSET


def make_eval_env(settings: TrialSettings) -> VecEnv:
    """
    The unrestricted evaluation env (the full task distribution), normalized like training but frozen; on MuJoCo
    C whatever the training backend (a few envs: a GPU batch would gain nothing, and every backend's policies are
    scored on the same physics).
    """
    env = make_env(settings.spec, N_EVAL_ENVS, eval_seed(settings), settings.schedule, settings.options)
    if settings.normalized:
        env = VecNormalize(env, training=False, norm_obs=True, norm_reward=False)
    return env


def sync_normalization(model: BaseAlgorithm, eval_env: VecEnv) -> None:
    """Give a normalized evaluation env the training statistics: the policies act on normalized observations."""
    if isinstance(eval_env, VecNormalize):
        eval_env.obs_rms = copy.deepcopy(model.get_vec_normalize_env().obs_rms)


def evaluate(model: BaseAlgorithm, eval_env: VecEnv, settings: TrialSettings) -> dict[str, float]:
    """
    Evaluate the central policy (or the oracle ensemble) on the full task distribution, with its mean actions
    (``eval_return``) and with sampled actions (``eval_return_stochastic``) on the same initial states.

    The central policy is the one of the model's last iteration: :func:`build_model`'s schedule distils the
    current local policies into it every iteration. Where a DnC model's central policy is evaluated, its local
    ensemble plays the same episodes too (``eval_ensemble_*``), and :func:`~sb3_dnc.dnc.diagnostics.policy_divergences`
    on the ensemble's states adds ``central_std``, ``local_std``, ``ensemble_to_central_kl`` and ``pairwise_kl``.

    :param model: the trained model
    :param eval_env: the evaluation env from :func:`make_eval_env`
    :param settings: the trial
    :return: ``eval_return`` and ``eval_return_stochastic`` (mean and sd), ``eval_success_rate``, ``eval_metric``
        and each info key seen (of the deterministic episodes)
    """
    sync_normalization(model, eval_env)
    ensemble = settings.evaluate == "local_ensemble"
    metrics = play(model.local_ensemble() if ensemble else model, eval_env, settings)
    if is_dnc(settings.method) and not ensemble:
        states: list[tuple[Any, np.ndarray]] = []
        played = play(model.local_ensemble(), eval_env, settings, states)
        metrics.update({f"eval_ensemble_{key[len('eval_'):]}": value for key, value in played.items()
                        if key in ENSEMBLE_METRICS})
        observations = stack_observations([obs for obs, _ in states])
        metrics.update(policy_divergences(model.policy, list(model.local_policies), observations,
                                          np.array([context for _, context in states])))
    return metrics


#: the ensemble's figures a DnC trial reports beside its central policy's
ENSEMBLE_METRICS = ("eval_return", "eval_return_stochastic", "eval_success_rate")


def play(agent: Any, eval_env: VecEnv, settings: TrialSettings,
         states: list[tuple[Any, np.ndarray]] | None = None) -> dict[str, float]:
    """
    The evaluation episodes of one agent, with mean and with sampled actions.

    :param agent: anything with SB3's ``predict`` (a model, or a local ensemble)
    :param eval_env: the evaluation env
    :param settings: the trial
    :param states: if given, receives each (observation, context) the agent acted on with mean actions (the
        agent's ``predict`` state is the context, as a local ensemble's is)
    :return: the metrics of :func:`evaluate`
    """
    # The same initial states at every evaluation and for every method with this seed: curves and the methods'
    # differences then reflect the policies, not which goals or balls an evaluation happened to draw.
    eval_env.seed(eval_seed(settings))
    finals: dict[str, list[float]] = {key: [] for key in INFO_KEYS}

    def record(local_vars: dict[str, Any], _globals: dict[str, Any]) -> None:
        if states is not None:  # evaluate_policy calls back once per env and step of an episode it counts
            i = local_vars["i"]
            states.append((index_observations(local_vars["observations"], i), local_vars["states"][i]))
        if local_vars["done"]:
            for key in INFO_KEYS:
                if key in local_vars["info"]:
                    finals[key].append(float(local_vars["info"][key]))

    returns, _ = evaluate_policy(agent, eval_env, n_eval_episodes=settings.schedule.n_eval_episodes,
                                 deterministic=True, return_episode_rewards=True, callback=record)
    metrics = {"eval_return": float(np.mean(returns)), "eval_return_std": float(np.std(returns))}
    # the same episodes with sampled actions (what the authors' diagnostics log), on a random stream of their own
    # so that training's stream is the same with and without it
    eval_env.seed(eval_seed(settings))
    with th.random.fork_rng():
        th.manual_seed(eval_seed(settings))
        sampled, _ = evaluate_policy(agent, eval_env, n_eval_episodes=settings.schedule.n_eval_episodes,
                                     deterministic=False, return_episode_rewards=True)
    metrics.update(eval_return_stochastic=float(np.mean(sampled)), eval_return_stochastic_std=float(np.std(sampled)))
    for key, values in finals.items():
        if values:
            metrics[f"eval_{key}"] = float(np.mean(values))
    # Gymnasium's is_success, else gymnasium-robotics' mazes' success flag
    metrics["eval_success_rate"] = metrics.pop("eval_is_success", metrics.get("eval_success", float("nan")))
    metric_key = TASK_METRICS.get(settings.spec.budget_key)
    metrics["eval_metric"] = metrics.get(f"eval_{metric_key}", float("nan")) if metric_key else float("nan")
    return metrics


def run_trial(config: dict[str, Any]) -> None:
    """
    The Tune trainable: train with evaluations every ``eval_every`` iterations, each reported with ``tune.report``.

    The trial's checkpoints go to its folder of the grid's resume store (:mod:`sb3_dnc.benchmark.resume`): one at
    every evaluation and one whenever ``checkpoint_every_s`` seconds of the trial's time have passed since the last,
    and the trial continues from the latest. Where Tune did not record some of the store's rows (a fresh clone's
    grid, or a process killed between a checkpoint and its report) they are reported again first, so Tune's results
    hold every evaluation once.

    A trial without a checkpoint of its own starts from the same trial's latest one in ``continue_from`` where given
    (another grid's store), rows and clock included: so a grid's trials carry on to a larger budget.

    :param config: ``task``, ``seed``, ``budget``, ``normalize``, ``overrides``, ``cell`` (method, penalty,
        n_contexts, partition, evaluate), ``resume_dir`` (the grid's store), ``checkpoint_every_s`` and
        ``continue_from`` (None or a store)
    """
    from ray import tune

    th.set_num_threads(1)  # one core per trial; Tune runs as many trials as there are CPUs
    settings = TrialSettings.from_config(config)
    trial_dir = tune.get_context().get_trial_dir()
    _mark_invocation(trial_dir)
    key = trial_key(config)
    store = TrialStore(config["resume_dir"], key)
    if store.latest() is None and config.get("continue_from"):
        store.adopt(TrialStore(config["continue_from"], key))
    state = store.state()
    for index in range(reported_rows(tune.get_checkpoint()), len(state.rows)):
        _tune_report({**state.rows[index], REPLAYED_KEY: True}, index + 1)
    if state.iteration >= settings.schedule.iterations:  # finished (at this grid's budget)
        return
    model, clock = start_trial(settings, store.latest(), os.path.join(trial_dir, "tensorboard"),
                               state.iteration)
    eval_env = make_eval_env(settings)
    checkpoints = Checkpoints(store, model, settings, clock, state, float(config.get("checkpoint_every_s", 1200)))
    if not state.rows:
        checkpoints.evaluate(eval_env, 0)
    for iteration in evaluation_points(settings.schedule):
        if iteration > model_iterations(model, settings):
            checkpoints.learn_until(iteration)
            checkpoints.evaluate(eval_env, iteration)
    eval_env.close()
    model.get_env().close()


class Checkpoints:
    """
    A trial's training between evaluations, in chunks of whole iterations so that a checkpoint is written at least
    every ``every_s`` seconds of the trial's time, and its evaluations with their checkpoints and reports.

    Learning in chunks gives the same parameters as one ``learn`` call (``reset_num_timesteps=False``).

    :param store: the trial's folder of the resume store
    :param model: the trial's model
    :param settings: the trial
    :param clock: the trial's clock
    :param state: the trial's progress so far (its rows are extended in place)
    :param every_s: the most seconds of the trial's time between two checkpoints (0: after every iteration)
    """

    def __init__(self, store: TrialStore, model: BaseAlgorithm, settings: TrialSettings, clock: TrialClock,
                 state: TrialState, every_s: float) -> None:
        self.store, self.model, self.settings, self.clock, self.state = store, model, settings, clock, state
        self.every_s = every_s
        self.last_saved = clock.reading()["wall_time_s"]
        self.seconds_per_iteration: float | None = None

    def learn_until(self, iteration: int) -> None:
        """Train to ``iteration``, writing a checkpoint whenever ``every_s`` seconds have passed since the last."""
        while (done := model_iterations(self.model, self.settings)) < iteration:
            chunk = self.next_chunk(iteration - done)
            started = time.perf_counter()
            self.model.learn(chunk * samples_per_iteration(self.settings), reset_num_timesteps=False,
                             tb_log_name=self.settings.method)
            self.seconds_per_iteration = (time.perf_counter() - started) / chunk
            now = self.clock.reading()["wall_time_s"]
            if now - self.last_saved >= self.every_s and model_iterations(self.model, self.settings) < iteration:
                self.save(self.clock.reading())

    def next_chunk(self, remaining: int) -> int:
        """Iterations to learn before the next look at the clock: half a checkpoint period's worth (1 at first)."""
        if self.seconds_per_iteration is None or self.every_s <= 0:
            return 1
        return int(min(remaining, max(1, 0.5 * self.every_s // max(self.seconds_per_iteration, 1e-9))))

    def evaluate(self, eval_env: VecEnv, iteration: int) -> None:
        """Evaluate, write the checkpoint with the new row, then report the row to Tune."""
        metrics = evaluate(self.model, eval_env, self.settings)
        # CPU time measures the cost per sample even on a machine shared with other jobs.
        reading = self.clock.reading()
        metrics.update(iteration=iteration, timesteps=int(self.model.num_timesteps), **reading)
        self.state.rows.append(metrics)
        self.state.finished = iteration >= self.settings.schedule.iterations
        self.save(reading)
        _tune_report({**metrics, REPLAYED_KEY: False}, len(self.state.rows))

    def save(self, reading: dict[str, float]) -> None:
        """Write the trial's checkpoint."""
        self.state.iteration = model_iterations(self.model, self.settings)

        def write_model(folder: str) -> None:
            save_checkpoint(self.model, folder)
            TrialClock.save(reading, folder)

        self.store.save(self.state, write_model)
        self.last_saved = reading["wall_time_s"]


def reported_rows(checkpoint: Any) -> int:
    """The rows a Tune trial has reported, from its latest Tune checkpoint (0: none)."""
    if checkpoint is None:
        return 0
    with checkpoint.as_directory() as folder, open(os.path.join(folder, REPORTED_FILE)) as handle:
        return int(json.load(handle)["rows"])


def _tune_report(metrics: dict[str, Any], rows: int) -> None:
    """Report a row with a Tune checkpoint that records how many rows the trial has reported."""
    from ray import tune

    with tempfile.TemporaryDirectory() as folder:
        with open(os.path.join(folder, REPORTED_FILE), "w") as handle:
            json.dump({"rows": rows}, handle)
        tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(folder))


def trial_key(config: dict[str, Any]) -> str:
    """
    A trial's name on every machine (its folder of a resume store): method_partition_evaluate_task_penalty_seed, with
    what else sets it apart: its step size, the settings ``--learner-settings`` gives its own learner (so that
    ``--continue-from`` never carries a trial on under other settings), the configuration and the backend.
    """
    cell = config["cell"]
    parts = [cell["method"], cell["partition_name"], cell["evaluate"], config["task"], f"p{cell['penalty']:g}"]
    if cell.get("step_size") is not None:
        parts.append(f"kl{cell['step_size']:g}")
    given = config.get("overrides", {}).get("learner_settings", {}).get(learner_of(cell["method"]).name, {})
    parts.extend(f"{key}{value:g}" if isinstance(value, float) else f"{key}{value}"
                 for key, value in sorted(given.items()))
    if config.get("configuration", "paper") != "paper":
        parts.append(config["configuration"])
    if config.get("backend", DEFAULT_BACKEND) != DEFAULT_BACKEND:
        parts.append(config["backend"])
    parts.append(f"s{config['seed']}")
    return "_".join(str(part) for part in parts)


def evaluation_points(schedule: Budget) -> list[int]:
    """Iterations after which the policy is evaluated: every ``eval_every`` and the last one."""
    points = list(range(schedule.eval_every, schedule.iterations, schedule.eval_every))
    return [*points, schedule.iterations]


def model_iterations(model: BaseAlgorithm, settings: TrialSettings) -> int:
    """Iterations done so far, from the timestep counter and the trial's samples per iteration."""
    return model.num_timesteps // samples_per_iteration(settings)


def _mark_invocation(trial_dir: str) -> None:
    """Append a line per start of the trainable, so a resumed grid can be checked for redone trials."""
    os.makedirs(trial_dir, exist_ok=True)
    with open(os.path.join(trial_dir, MARKER_FILE), "a") as handle:
        handle.write(f"{time.time()}\n")
