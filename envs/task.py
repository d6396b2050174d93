"""One definition of each task over a batch of simulations, and the two front doors that use it.

A :class:`Task` holds what a task adds to the physics: its episode variables (one row per slot), how episodes
start (:meth:`Task.start_states`, for all resetting slots at once), and its observation, reward, termination
and ``info`` (:meth:`Task.begin`, :meth:`Task.score_step`), all over arrays with a leading slot axis read from a
:class:`~dnc_envs.simulation.Simulation`. :class:`Episodes` adds what every task shares: resets, the
reward as the sum of its terms, and the handling of a physics blow-up.

The Gymnasium env of a task (a :class:`TaskEnv`) is one slot of it on the env's own ``MjData``; the
batched VecEnv (:mod:`dnc_envs.batched`) is ``n`` slots on MuJoCo's batch. Both run the same code.
"""

from __future__ import annotations

import contextlib
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import mujoco
import numpy as np

from .simulation import DataSimulation, Readout, Simulation
from .validation import ActionChecker

#: info columns: name -> (k,) scalars or (k, ...) arrays, one row per slot
Columns = dict[str, np.ndarray]
#: a step's substep records: field name -> (n, frame_skip, ...), see :meth:`~dnc_envs.simulation.Simulation.step`
Records = Mapping[str, np.ndarray]
#: slot indices (sorted) or :data:`EVERY`
Slots = np.ndarray | slice
#: every slot, as an index that keeps the simulation's arrays views
EVERY = slice(None)


class Task(ABC):
    """
    A task over ``n`` slots: episode variables as arrays, and its rules as functions of simulation arrays.

    :param model: the task's compiled model
    :param n: number of slots
    """

    #: how a control step runs and what it reads (subclasses set it)
    readout: Readout
    #: length of the observation vector
    obs_size: int
    #: names of the task's per-episode quantities, each a method ``name(slot)`` (e.g. the goal)
    episode_attributes: tuple[str, ...] = ()

    def __init__(self, model: mujoco.MjModel, n: int) -> None:
        self.n = n
        self.nq, self.nv = model.nq, model.nv
        self.dt = model.opt.timestep * self.readout.frame_skip

    #: U[0, 1) numbers an episode's start takes per slot (one :func:`uniforms` row; subclasses set it)
    start_draws: int

    def start_states(
        self, slots: np.ndarray, rngs: Sequence[np.random.Generator], sim: Simulation
    ) -> tuple[np.ndarray, np.ndarray]:
        """
        Draw new episodes in some slots at once: record their episode variables, edit their models if the task
        varies them.

        Each slot draws its random numbers from its own generator (:func:`uniforms`), so that its episodes
        depend on its seed only, whichever slots reset with it; the rest is array operations over the slots.

        :param slots: the slots, sorted (k,)
        :param rngs: the random generator of each of those slots
        :param sim: the simulation (for :meth:`~dnc_envs.simulation.Simulation.set_model_field`)
        :return: the start qpos (k, nq) and qvel (k, nv)
        """
        return self.start_states_from(slots, uniforms(rngs, self.start_draws), sim)

    @abstractmethod
    def start_states_from(self, slots: np.ndarray, draws: np.ndarray, sim: Simulation) -> tuple[np.ndarray, np.ndarray]:
        """
        :meth:`start_states` from the slots' random numbers.

        :param slots: the slots, sorted (k,)
        :param draws: each slot's U[0, 1) numbers (k, :attr:`start_draws`)
        :param sim: the simulation
        :return: the start qpos (k, nq) and qvel (k, nv)
        """

    def preview(self, draws: np.ndarray) -> np.ndarray | None:
        """
        The observation entries that starts from these random numbers determine before any physics (e.g. the
        goal): what the context restriction tests candidate starts on without simulating them.

        It changes nothing: neither the task's episode variables nor any model.

        :param draws: U[0, 1) numbers of candidate starts (k, :attr:`start_draws`)
        :return: (k, obs_size) observations with NaN where an entry needs the physics; None: the task has no
            preview (the default)
        """
        return None

    def begin(self, slots: Slots, sim: Simulation) -> None:
        """
        Record what an episode keeps from its start state (set and forwarded), e.g. the start position.

        :param slots: the slots just started, sorted
        :param sim: the simulation
        """
        return  # by default an episode keeps nothing

    @abstractmethod
    def observe(self, slots: Slots, sim: Simulation) -> np.ndarray:
        """
        Observations of some slots in their current state (after a reset, or between steps).

        :param slots: the slots, sorted
        :param sim: the simulation
        :return: (k, obs_size)
        """

    @abstractmethod
    def state_info(self, slots: Slots, sim: Simulation) -> Columns:
        """
        The info columns of some slots in their current state (a reset's info).

        :param slots: the slots, sorted
        :param sim: the simulation
        """

    def before_step(self, sim: Simulation) -> None:
        """
        Keep what scoring the coming step needs from the state before it (e.g. a position, for a velocity).

        :class:`Episodes` calls it before every step only where a task overrides it, so the others pay nothing.

        :param sim: the simulation, before the step
        """
        return  # by default a step is scored from the state after it

    @abstractmethod
    def score_step(
        self, sim: Simulation, records: Records, ctrl: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, Columns]:
        """
        Score the control step every slot just took: its observation, reward, termination and info.

        :param sim: the simulation, after the step
        :param records: the readout's substep records, (n, frame_skip, ...); empty unless the task's
            :attr:`Readout.substep_fields` names fields (Picking and Lobbing read them)
        :param ctrl: the controls applied (n, nu), clipped to the bounds (the control costs read them)
        :return: observations (n, obs_size), rewards (n,), terminated (n,) and info columns (the reward
            terms among them, as ``_get_rew`` returns them)
        """


def uniforms(rngs: Sequence[np.random.Generator], size: int) -> np.ndarray:
    """
    ``size`` draws of U[0, 1) per slot, row ``i`` from generator ``i`` (its ``random(size)``).

    A task draws all the numbers of an episode's start in one call per slot and transforms them as arrays
    (:func:`uniform`): one generator call per slot is all that stays per slot.

    :param rngs: one generator per slot
    :param size: numbers per slot
    :return: (len(rngs), size)
    """
    draws = np.empty((len(rngs), size))
    for row, rng in zip(draws, rngs):
        rng.random(out=row)
    return draws


def uniform(draws: np.ndarray, low: np.ndarray | float, high: np.ndarray | float) -> np.ndarray:
    """
    U(low, high) from U[0, 1) draws, computed as ``Generator.uniform`` computes it (the same numbers, bit for bit).

    :param draws: draws of :func:`uniforms` (any shape)
    :param low: lower bound (broadcasts)
    :param high: upper bound (broadcasts)
    """
    return low + (high - low) * draws


def repeat_rows(row: np.ndarray, k: int) -> np.ndarray:
    """``k`` copies of a row as a new (k, len(row)) array (a fraction of ``np.tile``'s cost for few rows)."""
    rows = np.empty((k, len(row)))
    rows[:] = row
    return rows


def unknown_observations(k: int, size: int) -> np.ndarray:
    """``k`` observations of ``size`` entries, all unknown (NaN): the start of a :meth:`Task.preview`."""
    return np.full((k, size), np.nan)


#: a start condition: (slots (k,), their candidates' previews (k, obs_size)) -> whether each may start, (k,) bool
StartCondition = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _info_dicts(columns: Columns, rows: int) -> list[dict[str, Any]]:
    """One info dict per row: scalar columns as Python numbers, vector columns as per-row arrays."""
    values = {name: (column.tolist() if column.ndim == 1 else column.copy()) for name, column in columns.items()}
    return [{name: value[i] for name, value in values.items()} for i in range(rows)]


class Episodes:
    """
    The episode logic every task shares, over the slots of a simulation.

    A step whose physics blew up in a slot (see :meth:`~dnc_envs.simulation.Simulation.unstable`) ends
    that slot's episode: its observation and info repeat the last finite ones, its reward is 0, and its
    info says ``physics_unstable=True`` and ``is_success=False``. Other slots are untouched.

    With a ``horizon`` the step that completes that many steps since the slot's reset is a termination
    (``terminated=True``): the episode ends there as part of the task, as rllab's horizon did, so that a
    learner does not bootstrap past it (a time limit's truncation, by contrast, is bootstrapped by SB3).

    A start condition (:meth:`condition_starts`) screens candidate starts on the task's :meth:`Task.preview`
    before any of them is simulated: a slot draws again from its own generator, as a reset would, until the
    condition accepts its candidate or it has drawn ``max_draws`` times. The context restriction sets one, so
    that its rejection sampling costs array operations instead of a simulated reset per rejected start.

    :param task: the task
    :param sim: the simulation it runs on
    :param horizon: None, or the number of steps after which every episode terminates
    """

    def __init__(self, task: Task, sim: Simulation, horizon: int | None = None) -> None:
        self.task = task
        self.sim = sim
        self.horizon = horizon
        self._condition: StartCondition | None = None
        self._max_draws = 1
        self._elapsed = np.zeros(sim.n, dtype=np.int64)
        #: slots reset and not stepped since
        self._fresh = np.zeros(sim.n, dtype=bool)
        self._last_obs = np.zeros((sim.n, task.obs_size))
        self._last_info: list[dict[str, Any]] = [{} for _ in range(sim.n)]
        # the task's before_step where it has one, else nothing to call
        self._before_step = None if type(task).before_step is Task.before_step else task.before_step

    def reset(self, slots: np.ndarray, rngs: Sequence[np.random.Generator]) -> tuple[np.ndarray, list[dict[str, Any]]]:
        """
        Start new episodes in some slots.

        :param slots: sorted slot indices
        :param rngs: the random generator of each of those slots
        :return: their observations (k, obs_size) and info dicts
        """
        sim = self.sim
        # A slot that has not stepped since its reset (a draw the context restriction rejected) holds the
        # model's defaults but for positions and velocities, which the new start overwrites: mj_forward changes
        # nothing a reset restores, save warnings. So only stepped or warned slots are reset again.
        fresh = self._fresh[slots]
        if fresh.any():
            fresh &= ~sim.warned(slots)
        if not fresh.all():
            sim.reset(slots[~fresh])
        self._fresh[slots] = True
        self._elapsed[slots] = 0
        draws = self._screened_draws(slots, rngs)
        sim.set_state(slots, *self.task.start_states_from(slots, draws, sim))
        self.task.begin(slots, sim)
        obs = self.task.observe(slots, sim)
        columns = self.task.state_info(slots, sim)
        columns["physics_unstable"] = np.zeros(len(slots), dtype=bool)
        infos = _info_dicts(columns, len(slots))
        self._last_obs[slots] = obs
        for slot, info in zip(slots.tolist(), infos):
            self._last_info[slot] = dict(info)
        return obs, infos

    def condition_starts(self, condition: StartCondition | None, max_draws: int = 1) -> None:
        """
        Screen the starts of every later reset with a condition on their previews (None: no screening).

        :param condition: the condition; the task's previews leave NaN where an entry needs the physics, and a
            condition that cannot judge a candidate from the known entries accepts it
        :param max_draws: the most candidates a slot draws in one reset (>= 1); its last is taken regardless
        """
        if max_draws < 1:
            raise ValueError(f"max_draws must be >= 1, got {max_draws!r}")
        self._condition, self._max_draws = condition, int(max_draws)

    def _screened_draws(self, slots: np.ndarray, rngs: Sequence[np.random.Generator]) -> np.ndarray:
        """The slots' random numbers, drawn again per slot while the start condition rejects their preview."""
        task = self.task
        draws = uniforms(rngs, task.start_draws)
        if self._condition is None:
            return draws
        preview = task.preview(draws)
        if preview is None:
            return draws
        pending = np.flatnonzero(~self._condition(slots, preview))
        for _ in range(self._max_draws - 1):
            if pending.size == 0:
                break
            draws[pending] = uniforms([rngs[i] for i in pending], task.start_draws)
            pending = pending[~self._condition(slots[pending], task.preview(draws[pending]))]
        return draws

    def step(self, ctrl: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        """
        One control step in every slot.

        :param ctrl: checked controls (n, nu)
        :return: observations (n, obs_size), rewards (n,), terminated (n,) and info dicts
        """
        sim = self.sim
        if self._before_step is not None:
            self._before_step(sim)
        records = sim.step(ctrl)
        self._fresh[:] = False
        unstable = sim.unstable()
        # a blown-up slot's figures are replaced below: silence numpy's warnings about them
        quiet = np.errstate(invalid="ignore", over="ignore") if unstable.any() else contextlib.nullcontext()
        with quiet:
            obs, reward, terminated, columns = self.task.score_step(sim, records, ctrl)
        columns["physics_unstable"] = np.zeros(sim.n, dtype=bool)
        infos = _info_dicts(columns, sim.n)
        if unstable.any():
            for slot in np.flatnonzero(unstable):
                obs[slot] = self._last_obs[slot]
                infos[slot] = {**self._last_info[slot], "is_success": False, "physics_unstable": True}
            reward[unstable] = 0.0
            terminated[unstable] = True
        self._elapsed += 1
        if self.horizon is not None:
            terminated = terminated | (self._elapsed >= self.horizon)
        self._last_obs = obs.copy()
        self._last_info = [dict(info) for info in infos]  # copies: callers may add entries to theirs
        return obs, reward, terminated, infos

    def observe(self) -> np.ndarray:
        """Observations of every slot from the current state, without stepping (as ``MujocoEnv._get_obs``)."""
        return self.task.observe(EVERY, self.sim)


class TaskEnv:
    """
    Mixin of the tasks' Gymnasium envs (before ``MujocoEnv`` in the bases): one slot of the task on the env's
    own ``MjData``.

    A subclass implements :meth:`make_task`, sets :attr:`horizon` (from its ``horizon`` argument, checked by
    :func:`~dnc_envs.validation.check_horizon`) and calls :meth:`_init_task` at the end of its constructor.
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    np_random: np.random.Generator
    render_mode: str | None
    action_space: Any
    #: steps after which the task terminates every episode itself (its ``horizon`` argument); None: never,
    #: the time limit truncates
    horizon: int | None = None

    def make_task(self, n: int) -> Task:
        """The env's task, with its constructor arguments, for ``n`` slots (the batched VecEnv asks for many)."""
        raise NotImplementedError

    def _init_task(self) -> None:
        self._task = self.make_task(1)
        self._episodes = Episodes(self._task, DataSimulation(self.model, self.data, self._task.readout), self.horizon)
        self._check_action = ActionChecker(self.action_space)
        self._reset_info: dict[str, Any] = {}
        self._slot = np.zeros(1, dtype=np.int64)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """
        Advance the simulation by one control step.

        :param action: the action; values outside the bounds are clipped, a wrong shape or a non-finite
            entry raises ``ValueError`` before anything reaches the simulation
        :return: observation, reward, terminated (also at the ``horizon``, if the env has one), truncated
            (always False: ``TimeLimit`` truncates), info
        """
        ctrl = self._check_action(action)
        obs, reward, terminated, infos = self._episodes.step(ctrl[None])
        if self.render_mode == "human":
            self.render()
        return obs[0], float(reward[0]), bool(terminated[0]), False, infos[0]

    def reset_model(self) -> np.ndarray:
        """Draw a new episode from the env's random generator (called by ``MujocoEnv.reset``)."""
        obs, infos = self._episodes.reset(self._slot, [self.np_random])
        self._reset_info = infos[0]
        return obs[0]

    def _get_reset_info(self) -> dict[str, Any]:
        return self._reset_info

    def _get_obs(self) -> np.ndarray:
        return self._episodes.observe()[0]
