"""The tasks as an SB3 ``VecEnv`` whose slots MuJoCo steps together on its own thread pool.

:func:`make_batched_vec_env` is the drop-in replacement of ``make_vec_env(task_id, n_envs, seed=...)`` for
the project's five tasks: the same task definition (:mod:`dnc_envs.task`) as the Gymnasium env, with the
same seeds giving the same episodes, but one ``mujoco.batch.Batch`` call steps every slot (the GIL
released, ``n_threads`` threads) instead of a Python loop over ``n_envs`` environments. Another physics backend
of the registry :mod:`dnc_envs.backends` (MuJoCo Warp: ``backend="warp"``) steps the same slots instead.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import gymnasium as gym
import joblib
import numpy as np
from gymnasium import spaces
from gymnasium.envs.registration import EnvSpec
from gymnasium.utils import seeding
from gymnasium.wrappers import TimeLimit
from sb3_contrib.common.wrappers import TimeFeatureWrapper
from stable_baselines3.common.env_util import is_wrapped, make_vec_env, unwrap_wrapper
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import VecEnv, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from .backends import DEFAULT_BACKEND, check_backend, get_backend
from .task import Episodes, StartCondition, TaskEnv
from .validation import ActionChecker

#: the Gymnasium env's methods that ``env_method`` runs on single slots
SLOT_METHODS = ("reset", "set_state")


def usable_cores() -> int:
    """CPU cores this process may run on: joblib's count, which follows the CPU affinity and cgroup quotas."""
    return joblib.cpu_count()


def check_slots(n_envs: int) -> int:
    """
    The number of slots, checked.

    :param n_envs: the requested number
    :return: it, as an int
    :raises ValueError: if it is not an integer >= 1
    """
    if not isinstance(n_envs, int | np.integer) or isinstance(n_envs, bool) or n_envs < 1:
        raise ValueError(f"n_envs must be an integer >= 1 (the number of slots), got {n_envs!r}")
    return int(n_envs)


def check_threads(n_threads: int | None, n_envs: int) -> int:
    """
    The thread count to use.

    :param n_threads: the requested count, or None for one per usable core up to one per slot
    :param n_envs: number of slots
    :return: the count, 1 <= count <= n_envs
    :raises ValueError: if ``n_threads`` is not an integer in [1, n_envs]
    """
    if n_threads is None:
        return min(n_envs, usable_cores())
    if not isinstance(n_threads, int | np.integer) or isinstance(n_threads, bool) or not 1 <= n_threads <= n_envs:
        raise ValueError(
            f"n_threads must be an integer from 1 to n_envs={n_envs} (a thread steps whole slots, so more threads "
            f"than slots would idle), got {n_threads!r}; None uses min(n_envs, usable cores)."
        )
    return int(n_threads)


class BatchedVecEnv(VecEnv):
    """
    ``n_envs`` slots of one task, stepped together by one simulation of a physics backend: MuJoCo C's batch
    (``mujoco.batch.Batch``) by default, any backend of :data:`dnc_envs.backends.BACKENDS` by name.

    It behaves as a ``DummyVecEnv`` of the task's Gymnasium env: the same seeds give the same episodes
    (slot ``k`` draws from its own generator, seeded ``seed + k`` by :meth:`seed`), episodes end at the
    env's time limit with ``info["TimeLimit.truncated"]`` (or, with the task's ``horizon`` argument, at that
    step as a termination, ``TimeLimit.truncated`` False), and a finished slot is reset at once, its last
    observation in ``info["terminal_observation"]``. Rewards are float32, as in ``DummyVecEnv``.

    With ``time_feature`` every observation (also a terminal one, and those ``env_method("reset")`` returns)
    gets one more entry, the remaining time ``1 - t / max_episode_steps`` after ``t`` steps of the slot's
    episode: what sb3-contrib's ``TimeFeatureWrapper`` appends to each env of a ``DummyVecEnv``, which this
    VecEnv cannot hold (it wraps Gymnasium envs, and the slots are not Gymnasium envs).

    What refers to single environments:

    * ``env_method`` runs the Gymnasium env's ``reset`` (keywords ``seed``, ``options``; returns
      ``(observation, info)``) and ``set_state(qpos, qvel)`` on the given slots; no other method.
    * ``get_attr`` gives the task's per-episode attributes slot by slot (e.g. ``goal`` of AntPosition,
      ``stair_heights`` of Stairs, listed in ``task.episode_attributes``), and every other attribute
      from the prototype env, the same for all slots (the task's configuration: ``spec``,
      ``context_features``, ``context_grid``, ``render_mode``...). Its ``model`` and ``data`` are not the
      slots' physics.
    * ``render`` draws slot 0 (copied into the prototype env, which renders it).
    * :meth:`condition_starts` screens every later start on the task's preview of it before it is simulated
      (the context restriction's rejection sampling, as array operations): this VecEnv implements the protocol
      ``sb3_dnc.dnc.contexts.ScreenedStarts``, which the restriction looks for (by its method alone: the task
      package does not import sb3_dnc).

    :param env: the task's Gymnasium env, as ``gymnasium.make`` returns it: the prototype that gives the
        task's arguments, spaces, spec and time limit, and renders slot 0
    :param n_envs: number of slots (>= 1)
    :param n_threads: threads of a threaded backend's pool (MuJoCo C's), the caller's included (1 to
        ``n_envs``); None for ``min(n_envs, usable cores)``, and None for a backend without threads
    :param time_feature: append the remaining-time feature to the observations; None (default) to do so
        exactly when the prototype env is wrapped in ``TimeFeatureWrapper`` (as rl-zoo3's ``env_wrapper``
        leaves it), whose feature the slots then carry
    :param backend: the physics, a name of :data:`~dnc_envs.backends.BACKENDS`: ``"mujoco"`` (MuJoCo C's batch,
        default) or ``"warp"`` (MuJoCo Warp, the ``gpu`` extra; see the docs' table of differences)
    :param device: the backend's device where it takes one (Warp: ``"cuda"``, its default, or ``"cpu"``); see
        :func:`~dnc_envs.backends.check_backend`
    """

    def __init__(
        self,
        env: gym.Env,
        n_envs: int,
        n_threads: int | None = None,
        time_feature: bool | None = None,
        backend: str = DEFAULT_BACKEND,
        device: str | None = None,
    ) -> None:
        device = check_backend(backend, device, n_threads)
        #: the physics backend
        self.backend = get_backend(backend)
        task_env = env.unwrapped
        if not isinstance(task_env, TaskEnv):
            raise ValueError(
                f"{type(task_env).__name__} has no batched task definition; expected one of the project's tasks "
                "(dnc_envs.TASKS), whose Gymnasium envs are TaskEnvs"
            )
        n_envs = check_slots(n_envs)
        self._wrapped = env
        self._env = task_env
        self._task = task_env.make_task(n_envs)
        self.n_threads = check_threads(n_threads, n_envs) if self.backend.threaded else None
        self.num_envs = n_envs  # VecEnv.__init__ reads render_mode through get_attr, which needs it
        self._max_steps = env.spec.max_episode_steps if env.spec is not None else None
        horizon = task_env.horizon
        if horizon is not None and self._max_steps is not None and horizon > self._max_steps:
            raise ValueError(
                f"The task's horizon={horizon} exceeds the time limit max_episode_steps={self._max_steps}, which would "
                f"truncate every episode first; make the env with max_episode_steps >= {horizon} (or -1 for none)"
            )
        self.time_feature = self._check_time_feature(env, time_feature)
        observation_space = task_env.observation_space
        if self.time_feature:
            # the feature lies in [0, 1], as TimeFeatureWrapper declares it
            observation_space = spaces.Box(
                np.append(observation_space.low, 0.0), np.append(observation_space.high, 1.0),
                dtype=observation_space.dtype,
            )
        super().__init__(n_envs, observation_space, task_env.action_space)
        self._sim = self.backend.make_simulation(
            task_env.model, self.num_envs, self._task.readout, n_threads=self.n_threads, device=device
        )
        self._episodes = Episodes(self._task, self._sim, horizon)
        self._check_actions = ActionChecker(task_env.action_space, n_slots=self.num_envs)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._elapsed = np.zeros(self.num_envs, dtype=np.int64)
        self._ctrl = np.zeros((self.num_envs, *task_env.action_space.shape))

    def _check_time_feature(self, env: gym.Env, time_feature: bool | None) -> bool:
        """Whether the slots carry the time feature, checked against the prototype's wrappers and time limit."""
        wrapped = is_wrapped(env, TimeFeatureWrapper)
        if time_feature is None:
            time_feature = wrapped
        if not isinstance(time_feature, bool | np.bool_):
            raise ValueError(f"time_feature must be True, False or None (follow the env's wrappers), got {time_feature!r}")
        if wrapped and not time_feature:
            raise ValueError("The env is wrapped in TimeFeatureWrapper but time_feature=False; pass True or None")
        if wrapped and getattr(unwrap_wrapper(env, TimeFeatureWrapper), "_test_mode", False):
            raise ValueError("TimeFeatureWrapper's test_mode (a constant feature) has no batched counterpart")
        if time_feature and self._max_steps is None:
            raise ValueError(
                "time_feature needs the env's time limit (max_episode_steps), the denominator of 1 - t / "
                "max_episode_steps; the env has none"
            )
        return bool(time_feature)

    def _with_time(self, obs: np.ndarray, slots: Sequence[int] | np.ndarray | slice = slice(None)) -> np.ndarray:
        """
        Observations of some slots, with the remaining-time feature appended if the env has it.

        :param obs: raw observations of the slots (k, obs_size)
        :param slots: the slots (default all), for their step counts
        """
        if not self.time_feature:
            return obs
        remaining = 1.0 - self._elapsed[slots] / self._max_steps
        return np.concatenate((obs, np.reshape(remaining, (-1, 1))), axis=1)

    # ------------------------------------------------------------------------------------------ episodes
    def _start(self, slots: Sequence[int], seeds: Sequence[int | None]) -> tuple[np.ndarray, list[dict[str, Any]]]:
        """
        Start new episodes in distinct slots.

        :param slots: the slots, in any order
        :param seeds: per slot, a seed for a new generator (as ``env.reset(seed=...)``) or None to go on
            with the slot's generator
        :return: their observations and reset infos, in the order of ``slots``
        """
        slots = np.asarray(slots, dtype=np.int64)
        # the slots usually come sorted (finished slots, the context restriction's redraws): no reordering then
        order = None if (slots[1:] > slots[:-1]).all() else np.argsort(slots, kind="stable")
        ordered = slots if order is None else slots[order]
        if order is not None and (ordered[1:] == ordered[:-1]).any():
            raise ValueError(f"Expected distinct slot indices, got {slots.tolist()}")
        listed = ordered.tolist()
        rngs = self._rngs
        for slot, seed in zip(slots.tolist(), seeds):
            if seed is not None or rngs[slot] is None:
                rngs[slot], _ = seeding.np_random(seed)
        obs, infos = self._episodes.reset(ordered, [rngs[slot] for slot in listed])
        self._elapsed[ordered] = 0
        for slot, info in zip(listed, infos):
            self.reset_infos[slot] = info
        obs = self._with_time(obs, ordered)
        if order is None:
            return obs, infos
        back = np.argsort(order)  # the caller's order
        return obs[back], [infos[i] for i in back]

    def reset(self) -> VecEnvObs:
        obs, _ = self._start(range(self.num_envs), self._seeds)
        self._reset_seeds()
        self._reset_options()  # the tasks take no reset options (as their Gymnasium envs)
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._ctrl = self._check_actions(actions)

    def step_wait(self) -> VecEnvStepReturn:
        obs, reward, terminated, infos = self._episodes.step(self._ctrl)
        self._elapsed += 1
        truncated = self._elapsed >= self._max_steps if self._max_steps is not None else np.zeros(self.num_envs, bool)
        dones = terminated | truncated
        for slot, info in enumerate(infos):
            info["TimeLimit.truncated"] = bool(truncated[slot] and not terminated[slot])
        obs = self._with_time(obs)
        finished = np.flatnonzero(dones)
        if finished.size:
            for slot in finished:
                infos[slot]["terminal_observation"] = obs[slot].copy()
            obs[finished] = self._start(finished, [None] * finished.size)[0]
        return obs, reward.astype(np.float32), dones, infos

    def condition_starts(self, condition: StartCondition | None, max_draws: int = 1) -> None:
        """
        Screen every later start of a slot (a reset, an automatic reset, an ``env_method("reset")``) on the task's
        preview of it: while ``condition(slots, previews)`` rejects a slot's candidate, the slot draws another
        from its own generator, at most ``max_draws`` in all, and only the last is simulated. A slot draws the
        numbers that as many rejected resets would have drawn, so its episodes do not change.

        :param condition: (slots (k,), previews (k, obs dim)) -> accepted (k,) bool; a preview holds NaN where
            an entry needs the physics, and its time feature (if the slots carry one) is 1. None: no screening
        :param max_draws: the most candidates a slot draws in one start (>= 1)
        """
        if condition is not None and self.time_feature:
            screened = condition

            def condition(slots: np.ndarray, preview: np.ndarray) -> np.ndarray:
                return screened(slots, np.concatenate((preview, np.ones((len(preview), 1))), axis=1))

        self._episodes.condition_starts(condition, max_draws)

    # ------------------------------------------------------------------------------- single environments
    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """
        Run a Gymnasium env method on single slots: ``reset`` or ``set_state``.

        :param method_name: ``"reset"`` (keywords ``seed`` and ``options``, as ``env.reset``) or ``"set_state"``
            (``qpos``, ``qvel``, as ``MujocoEnv.set_state``)
        :param indices: the slots (default all)
        :return: one result per slot: ``(observation, info)`` for ``reset``, None for ``set_state``
        """
        slots = list(self._get_indices(indices))
        if method_name == "reset":
            return self._reset_method(slots, *method_args, **method_kwargs)
        if method_name == "set_state":
            return self._set_state_method(slots, *method_args, **method_kwargs)
        raise AttributeError(
            f"BatchedVecEnv runs no env method {method_name!r} on its slots; it runs {', '.join(SLOT_METHODS)}"
        )

    def _reset_method(self, slots: list[int], *, seed: int | None = None, options: dict | None = None) -> list[Any]:
        obs, infos = self._start(slots, [seed] * len(slots))
        return list(zip(obs, infos))

    def _set_state_method(self, slots: list[int], qpos: np.ndarray, qvel: np.ndarray) -> list[None]:
        qpos, qvel = np.asarray(qpos, dtype=np.float64), np.asarray(qvel, dtype=np.float64)
        model = self._env.model
        if qpos.shape != (model.nq,) or qvel.shape != (model.nv,):
            raise ValueError(
                f"set_state expects qpos of shape ({model.nq},) and qvel of shape ({model.nv},), "
                f"got {qpos.shape} and {qvel.shape}"
            )
        ordered = np.unique(slots)
        self._sim.set_state(ordered, np.tile(qpos, (len(ordered), 1)), np.tile(qvel, (len(ordered), 1)))
        return [None for _ in slots]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """
        An attribute per slot: a per-episode attribute of the task slot by slot, else the prototype env's.

        :param attr_name: the attribute's name
        :param indices: the slots (default all)
        """
        slots = self._get_indices(indices)
        if attr_name in self._task.episode_attributes:
            per_slot = getattr(self._task, attr_name)
            return [per_slot(slot) for slot in slots]
        value = getattr(self._env, attr_name)
        return [value for _ in slots]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """
        Set an attribute of the prototype env, which every slot shares (so only for all slots at once).

        :raises ValueError: for a per-episode attribute, or for some slots only
        """
        if attr_name in self._task.episode_attributes:
            raise ValueError(f"{attr_name!r} is drawn per episode by the task and cannot be set")
        if sorted(self._get_indices(indices)) != list(range(self.num_envs)):
            raise ValueError(f"The slots share the prototype env's attributes: set {attr_name!r} for all slots at once")
        setattr(self._env, attr_name, value)

    def has_attr(self, attr_name: str) -> bool:
        return attr_name in self._task.episode_attributes or hasattr(self._env, attr_name)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        # of the prototype's wrappers only its time limit acts on the slots (episode statistics: VecMonitor's),
        # and the time feature where the slots carry it
        wrapped = (is_wrapped(self._wrapped, wrapper_class) and issubclass(TimeLimit, wrapper_class)) or (
            self.time_feature and issubclass(TimeFeatureWrapper, wrapper_class)
        )
        return [wrapped for _ in self._get_indices(indices)]

    @property
    def spec(self) -> EnvSpec | None:
        """The task's spec (``VecMonitor`` writes its id into the monitor file)."""
        return self._wrapped.spec

    # ---------------------------------------------------------------------------------------- rendering
    def render(self, mode: str | None = None) -> np.ndarray | None:
        """
        Render slot 0 in the render mode the env was made with.

        :param mode: None or that render mode
        :raises ValueError: for another mode, or if the env was made without a render mode
        """
        if self.render_mode is None or (mode is not None and mode != self.render_mode):
            raise ValueError(
                f"Cannot render in mode {mode!r}: this VecEnv renders slot 0 in the render_mode it was made with "
                f"({self.render_mode!r}); pass env_kwargs={{'render_mode': ...}} to make_batched_vec_env"
            )
        self._sim.slot_model_and_data(0, self._env.model, self._env.data)
        return self._env.render()

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Slot 0's frame (a one-element list): the slots are not drawn one by one."""
        return [self.render()]

    def close(self) -> None:
        self._wrapped.close()


def make_batched_vec_env(
    task_id: str | EnvSpec,
    n_envs: int = 1,
    seed: int | None = None,
    n_threads: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    time_feature: bool = False,
    backend: str = DEFAULT_BACKEND,
    device: str | None = None,
) -> VecMonitor:
    """
    A task as a :class:`BatchedVecEnv` under SB3's ``VecMonitor``: ``make_vec_env`` for the project's tasks
    (:func:`make_any_vec_env`, refusing any other id).

    :param task_id: a task id of :data:`dnc_envs.TASKS` (e.g. ``"AntPosition-v0"``), or an ``EnvSpec`` of one
    :param n_envs: number of slots
    :param seed: slot ``k`` starts from ``seed + k`` (as ``make_vec_env``); None for random seeds
    :param n_threads: threads of MuJoCo's pool (1 to ``n_envs``); None for ``min(n_envs, usable cores)``
    :param env_kwargs: the task's keyword arguments for ``gymnasium.make`` (``max_episode_steps`` included);
        ``render_mode`` defaults to ``"rgb_array"``, as in ``make_vec_env``
    :param time_feature: append the remaining time ``1 - t / max_episode_steps`` to every observation, as
        ``make_vec_env(..., wrapper_class=TimeFeatureWrapper)`` does (sb3-contrib)
    :param backend: a name of :data:`~dnc_envs.backends.BACKENDS`: ``"mujoco"`` (MuJoCo C's batch) or ``"warp"``
        (MuJoCo Warp: ``pip install "sb3-dnc[gpu]"``)
    :param device: the backend's device where it takes one: with ``"warp"`` ``"cuda"`` (default) or ``"cpu"``
        (Warp's CPU device)
    :return: the VecEnv, whose episode returns, lengths and times ``VecMonitor`` puts in ``info["episode"]``
    """
    if not is_task(task_id):
        name = task_id.id if isinstance(task_id, EnvSpec) else task_id
        raise ValueError(f"Unknown task id {name!r}; expected one of {', '.join(_task_ids())}")
    return make_any_vec_env(task_id, n_envs, seed=seed, env_kwargs=env_kwargs, n_threads=n_threads,
                            time_feature=time_feature, backend=backend, device=device)


def batched_vec_env_cls(
    env_fns: Sequence[Callable[[], gym.Env]],
    n_threads: int | None = None,
    time_feature: bool | None = None,
    backend: str = DEFAULT_BACKEND,
    device: str | None = None,
) -> VecMonitor:
    """
    A ``vec_env_cls`` for SB3's ``make_vec_env`` (and so for rl-zoo3): the batched VecEnv of the task the env
    functions make, one slot per function, under ``VecMonitor``.

    Only the first function is called: its env is the prototype. The ``Monitor`` that ``make_vec_env`` wraps it
    in sees no step; ``VecMonitor`` takes over its file (``monitor_dir``) and its ``info_keywords``, so the
    episode statistics reach the same CSV file (all slots' episodes in it) and ``info["episode"]``.

    :param env_fns: the functions ``make_vec_env`` builds, one per slot
    :param n_threads: threads of MuJoCo's pool (``vec_env_kwargs=dict(n_threads=...)``); None for one per core
    :param time_feature: the remaining-time feature (see :class:`BatchedVecEnv`); None (default): exactly when
        the functions' envs are wrapped in ``TimeFeatureWrapper`` (``wrapper_class``, rl-zoo3's ``env_wrapper``)
    :param backend: the physics backend, a name of :data:`~dnc_envs.backends.BACKENDS` (see :class:`BatchedVecEnv`)
    :param device: the backend's device (see :class:`BatchedVecEnv`)
    :return: the VecEnv
    """
    check_slots(len(env_fns))
    env = env_fns[0]()
    monitor = unwrap_wrapper(env, Monitor)
    filename = monitor.results_writer.file_handler.name if monitor is not None and monitor.results_writer else None
    keywords = monitor.info_keywords if monitor is not None else ()
    venv = BatchedVecEnv(env, len(env_fns), n_threads, time_feature=time_feature, backend=backend, device=device)
    return VecMonitor(venv, filename=filename, info_keywords=keywords)


def make_any_vec_env(
    env_id: str | EnvSpec,
    n_envs: int = 1,
    seed: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    n_threads: int | None = None,
    time_feature: bool = False,
    backend: str = DEFAULT_BACKEND,
    device: str | None = None,
    wrapper_class: Callable[[gym.Env], gym.Env] | None = None,
) -> VecEnv:
    """
    The VecEnv the project makes for an id, always by SB3's ``make_vec_env``: for one of its tasks with the
    batched VecEnv as ``vec_env_cls`` (:func:`batched_vec_env_cls`: one slot per env, under ``VecMonitor``),
    for any other Gymnasium id ``make_vec_env``'s own DummyVecEnv of monitored envs. Only what is the tasks' own
    (the threads, the physics backend and its device) is added here.

    :param env_id: a Gymnasium id or ``EnvSpec``
    :param n_envs: number of environments (slots of the batched env)
    :param seed: environment ``k`` starts from ``seed + k``
    :param env_kwargs: keyword arguments for ``gymnasium.make``
    :param n_threads: the batched env's threads (see :class:`BatchedVecEnv`); ignored for other ids, whose
        envs step one after the other on the caller's thread
    :param time_feature: the remaining-time feature: sb3-contrib's ``TimeFeatureWrapper`` around each env, whose
        feature the batched env's slots then carry
    :param backend: the batched env's physics (see :class:`BatchedVecEnv`); other ids step their own Gymnasium
        envs, so only with the default backend
    :param device: the backend's device where it takes one (see :func:`~dnc_envs.backends.check_backend`)
    :param wrapper_class: a wrapper around each env of another id (``make_vec_env``'s); the project's tasks step
        in the batched env, which no wrapper sees, so they take none
    :return: the VecEnv
    :raises ValueError: for options the id's VecEnv does not have, before anything is built
    """
    batched = is_task(env_id)
    name = env_id.id if isinstance(env_id, EnvSpec) else env_id
    if batched:  # before the env is built or anything compiled
        check_slots(n_envs)
        check_backend(backend, device, n_threads)
        if wrapper_class is not None:
            raise ValueError(f"{name} steps in the batched env, which no wrapper sees: wrapper_class is for other "
                             f"ids only (time_feature gives the project's tasks the remaining-time feature)")
    elif backend != DEFAULT_BACKEND or device not in (None, "cpu"):
        asked = f"backend={backend!r}" if backend != DEFAULT_BACKEND else f"device={device!r}"
        raise ValueError(f"{name} steps its own Gymnasium envs on the CPU: {asked} is an option of the project's "
                         f"tasks ({', '.join(_task_ids())}) only")
    if isinstance(env_id, EnvSpec):
        # make_vec_env asks for rgb_array frames for ids only; the batched env renders slot 0 in them
        env_id = partial(gym.make, env_id, **({"render_mode": "rgb_array"} if batched else {}))
    return make_vec_env(
        env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs,
        wrapper_class=_outermost_time_feature(wrapper_class) if time_feature else wrapper_class,
        vec_env_cls=batched_vec_env_cls if batched else None,
        vec_env_kwargs=dict(n_threads=n_threads, backend=backend, device=device) if batched else None,
    )


def _outermost_time_feature(wrapper_class: Callable[[gym.Env], gym.Env] | None) -> Callable[[gym.Env], gym.Env]:
    """``TimeFeatureWrapper`` around ``wrapper_class`` (where given): the feature then comes last, as alone."""
    if wrapper_class is None:
        return TimeFeatureWrapper
    return lambda env: TimeFeatureWrapper(wrapper_class(env))


def is_task(env_id: str | EnvSpec) -> bool:
    """Whether an id (or an ``EnvSpec``) is one of the project's tasks, which have a batched definition."""
    return (env_id.id if isinstance(env_id, EnvSpec) else env_id) in _task_ids()


def _task_ids() -> tuple[str, ...]:
    from . import TASKS  # the package registers the ids; imported here, as it imports this module lazily

    return tuple(TASKS)
