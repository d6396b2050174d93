"""The physics a task runs on: the Gymnasium env's own ``MjData``, or MuJoCo's batch of simulations.

A task (:mod:`dnc_envs.task`) never touches ``MjData``: it reads named arrays with a leading slot axis
from a :class:`Simulation` and writes start states into it; the batched VecEnv renders a slot through
:meth:`Simulation.slot_model_and_data`. Two simulations implement that contract:

* :class:`DataSimulation`: one slot, the Gymnasium env's ``MjModel``/``MjData``, stepped with ``mj_step``
  (so the env keeps its ``model`` and ``data`` for rendering, ``set_state`` and inspection);
* :class:`BatchSimulation`: ``n`` slots of one model in ``mujoco.batch.Batch``, which steps them on
  MuJoCo's own C++ thread pool with the GIL released, bit-identical to one ``MjData`` per slot.

:class:`~dnc_envs.warp_simulation.WarpSimulation` (``envs/warp_simulation.py``) is a third, on MuJoCo Warp:
the tasks only see the arrays below.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import mujoco.batch
import numpy as np

# MuJoCo resets the state itself when it meets these, so their counters are the reliable blow-up signal;
# they are consecutive, so a slice of the counters is a live view
BAD_STATE_WARNINGS = slice(int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQACC) + 1)
assert BAD_STATE_WARNINGS.stop - BAD_STATE_WARNINGS.start == 3


@dataclass(frozen=True)
class Readout:
    """
    How a task's control step runs and what it reads: the same for every simulation.

    :param frame_skip: physics steps (``mj_step``) per control step
    :param forward: run ``mj_forward`` at the new state after them (rllab's ``model.forward()``), so that
        positions, contacts and forces describe the new state; otherwise they describe the state at the
        start of the last physics step, as ``mj_step`` leaves them
    :param fields: derived ``MjData`` fields the task reads after a step or a reset (e.g. ``"subtree_com"``)
    :param substep_fields: ``MjData`` fields recorded after every physics step of a control step
    """

    frame_skip: int
    forward: bool = False
    fields: tuple[str, ...] = ()
    substep_fields: tuple[str, ...] = ()


class Simulation(ABC):
    """
    ``n`` simulations of one model, seen as arrays with a leading slot axis.

    :param model: the task's compiled model
    :param n: number of slots
    :param readout: how a control step runs and what is read
    """

    def __init__(self, model: mujoco.MjModel, n: int, readout: Readout) -> None:
        self.model = model
        self.n = n
        self.readout = readout
        self._last_warnings = np.zeros(n, dtype=np.int64)

    @property
    @abstractmethod
    def qpos(self) -> np.ndarray:
        """Joint positions of every slot, (n, nq), live."""

    @property
    @abstractmethod
    def qvel(self) -> np.ndarray:
        """Joint velocities of every slot, (n, nv), live."""

    @abstractmethod
    def field(self, name: str) -> np.ndarray:
        """A derived ``MjData`` field of :attr:`Readout.fields` as last computed, (n, ...), live: copy what you keep."""

    @abstractmethod
    def reset(self, slots: np.ndarray) -> None:
        """Reset slots to the model's defaults (``mj_resetData``: time, controls, warnings, warm start)."""

    @abstractmethod
    def set_state(self, slots: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Write positions and velocities of some slots, (k, nq) and (k, nv), then run ``mj_forward`` on them."""

    @abstractmethod
    def set_model_field(self, slots: np.ndarray, name: str, index: np.ndarray, values: np.ndarray) -> None:
        """
        Write ``model.<name>[index]`` of some slots only, each its own values (e.g. the stairs of their episodes).

        :param slots: the slots (k,)
        :param name: the ``MjModel`` array field
        :param index: the field's rows to write (m,)
        :param values: one block of rows per slot, (k, m, ...)
        """

    @abstractmethod
    def step(self, ctrl: np.ndarray) -> dict[str, np.ndarray]:
        """
        Run one control step in every slot.

        :param ctrl: checked, finite controls (n, nu)
        :return: the :attr:`Readout.substep_fields` recorded after every physics step, (n, frame_skip, ...),
            valid until the next step
        """

    @abstractmethod
    def _warning_counts(self) -> np.ndarray:
        """Number of bad-state warnings each slot has raised since its reset, (n,)."""

    @abstractmethod
    def slot_model_and_data(self, slot: int, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """
        Put one slot into a MuJoCo C ``model`` and ``data`` of the task (the Gymnasium env's, to render it): the
        slot's own model fields (those :meth:`set_model_field` wrote) and its state, derived fields included.

        :param slot: the slot
        :param model: a model compiled from the task's (same sizes), whose per-slot fields are overwritten
        :param data: a data of that model, overwritten with the slot's
        """

    def _allocate_records(self, template: mujoco.MjData) -> dict[str, np.ndarray]:
        """One (n, frame_skip, ...) array per substep field, with ``template``'s shapes and dtypes."""
        fields = {name: np.asarray(getattr(template, name)) for name in self.readout.substep_fields}
        return {name: np.empty((self.n, self.readout.frame_skip, *f.shape), f.dtype) for name, f in fields.items()}

    def unstable(self) -> np.ndarray:
        """
        Which slots blew up since the last call or their reset.

        :return: (n,) True where a bad-state warning was raised (MuJoCo then silently resets the state, so
            checking the state alone would miss it) or ``qpos``/``qvel`` hold a NaN, an inf or a value beyond
            about 1e154
        """
        counts = self._warning_counts()
        warned = counts != self._last_warnings
        self._last_warnings = counts
        # a sum of squares is NaN or inf iff an entry is, or is so large (> 1e154) that the state is garbage;
        # NaN fails the comparison too (einsum, unlike np.square, raises no overflow warning)
        qpos, qvel = self.qpos, self.qvel
        finite = np.einsum("ij,ij->i", qpos, qpos) + np.einsum("ij,ij->i", qvel, qvel) < np.inf
        return warned | ~finite

    def warned(self, slots: np.ndarray) -> np.ndarray:
        """Which of some slots raised a bad-state warning since their reset or the last :meth:`unstable`, (k,)."""
        return self._warning_counts()[slots] != self._last_warnings[slots]

    def _forget_warnings(self, slots: np.ndarray) -> None:
        self._last_warnings[slots] = self._warning_counts()[slots]


class DataSimulation(Simulation):
    """
    One slot: a Gymnasium env's own ``MjModel`` and ``MjData``, stepped with ``mj_step``.

    The arrays are views of ``data``, so a state written into ``data`` between steps (``env.set_state``)
    is what the task reads.

    :param model: the env's model
    :param data: the env's data
    :param readout: how a control step runs and what is read
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, readout: Readout) -> None:
        super().__init__(model, 1, readout)
        self.data = data
        self._edited: set[str] = set()  # model fields set_model_field wrote: the slot's own
        self._warnings = data.warning.number[BAD_STATE_WARNINGS]  # a view into data's memory
        self._records = self._allocate_records(data)

    @property
    def qpos(self) -> np.ndarray:
        return self.data.qpos[None]

    @property
    def qvel(self) -> np.ndarray:
        return self.data.qvel[None]

    def field(self, name: str) -> np.ndarray:
        return getattr(self.data, name)[None]

    def reset(self, slots: np.ndarray) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self._forget_warnings(slots)

    def set_state(self, slots: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        self.data.qpos[:] = qpos[0]
        self.data.qvel[:] = qvel[0]
        mujoco.mj_forward(self.model, self.data)

    def set_model_field(self, slots: np.ndarray, name: str, index: np.ndarray, values: np.ndarray) -> None:
        getattr(self.model, name)[index] = values[0]  # the one slot
        self._edited.add(name)

    def step(self, ctrl: np.ndarray) -> dict[str, np.ndarray]:
        m, d = self.model, self.data
        d.ctrl[:] = ctrl[0]
        if self._records:
            for k in range(self.readout.frame_skip):
                mujoco.mj_step(m, d)
                for name, record in self._records.items():
                    record[0, k] = getattr(d, name)
        else:
            mujoco.mj_step(m, d, nstep=self.readout.frame_skip)
        if self.readout.forward:
            mujoco.mj_forward(m, d)
        return self._records

    def _warning_counts(self) -> np.ndarray:
        return self._warnings.sum(keepdims=True)

    def slot_model_and_data(self, slot: int, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """The one slot is ``model`` and ``data`` themselves where they are this simulation's; else copied into them."""
        if model is not self.model:
            for name in self._edited:
                getattr(model, name)[:] = getattr(self.model, name)
        if data is not self.data:
            mujoco.mj_copyData(data, self.model, self.data)

    def unstable(self) -> np.ndarray:
        # the same test on Python numbers: for one slot a fraction of the cost of the array operations
        count = int(self._warnings.sum())
        warned = count != self._last_warnings[0]
        self._last_warnings[0] = count
        qpos, qvel = self.data.qpos, self.data.qvel
        return np.array([warned or not math.isfinite(float(np.dot(qpos, qpos)) + float(np.dot(qvel, qvel)))])


class BatchSimulation(Simulation):
    """
    ``n`` slots of one model in ``mujoco.batch.Batch``: every call steps all slots on MuJoCo's thread pool.

    A control step is one ``Batch.step`` (``nstep=frame_skip``, with ``mj_forward`` at the new state if the
    readout asks for it), or one ``Batch.rollout`` where the task records substeps. Per-slot model edits go
    into the batch's per-simulation copies of those model fields (``Batch.expand``).

    :param model: the task's compiled model (the batch simulates a copy)
    :param n: number of slots
    :param readout: how a control step runs and what is read
    :param n_threads: threads of the pool, the caller's included (1 <= n_threads <= n)
    """

    def __init__(self, model: mujoco.MjModel, n: int, readout: Readout, n_threads: int) -> None:
        super().__init__(model, n, readout)
        # one MjData per slot: a step continues from the stages the last call computed, and every derived
        # field of a slot is its own (for rendering)
        self.batch = mujoco.batch.Batch(model, n, n_threads, persistent=True)
        b = self.batch
        self._qpos, self._qvel, self._ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        # derived fields are copied out by every call once bound, so bind them all before the first one
        self._fields = {name: b.bind(name) for name in readout.fields}
        self._stage = mujoco.mjtStage.mjSTAGE_ACC if readout.forward else mujoco.mjtStage.mjSTAGE_NONE
        self._warnings = b.warning[:, BAD_STATE_WARNINGS, 1]  # (n, 3) counters, a view
        self._failed = np.zeros(n, dtype=bool)
        self._records = self._allocate_records(mujoco.MjData(model))

    @property
    def qpos(self) -> np.ndarray:
        return self._qpos

    @property
    def qvel(self) -> np.ndarray:
        return self._qvel

    def field(self, name: str) -> np.ndarray:
        return self._fields[name]

    def reset(self, slots: np.ndarray) -> None:
        self.batch.reset(ids=slots, stage=mujoco.mjtStage.mjSTAGE_NONE)
        self._failed[slots] = False
        self._forget_warnings(slots)

    def set_state(self, slots: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        self._qpos[slots] = qpos
        self._qvel[slots] = qvel
        self._guarded(self.batch.forward, ids=slots)

    def set_model_field(self, slots: np.ndarray, name: str, index: np.ndarray, values: np.ndarray) -> None:
        self.batch.expand(name)[np.asarray(slots)[:, None], index] = values

    def step(self, ctrl: np.ndarray) -> dict[str, np.ndarray]:
        self._ctrl[:] = ctrl
        nstep = self.readout.frame_skip
        if not self._records:
            self._guarded(self.batch.step, nstep=nstep, stage=self._stage)
            return self._records
        self._guarded(self.batch.rollout, nstep, record=tuple(self._records), out=self._records)
        if self.readout.forward:
            self._guarded(self.batch.forward)
        return self._records

    def _guarded(self, call: Callable[..., object], *args: object, **kwargs: object) -> None:
        """Run a batch call; a slot where MuJoCo raised an error keeps its old state and counts as blown up."""
        try:
            call(*args, **kwargs)
        except mujoco.batch.SimulationError as err:
            self._failed[err.ids] = True

    def _warning_counts(self) -> np.ndarray:
        # an error counts as one more warning, so that unstable() reports it once
        return self._warnings.sum(axis=1) + self._failed

    def slot_model_and_data(self, slot: int, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """
        Copy one slot's model fields (all of them) and whole ``MjData`` into ``model`` and ``data``.

        The batch keeps one ``MjData`` per slot, so ``data`` gets the slot's positions as its last step left
        them, as the Gymnasium env's own ``data`` holds them.
        """
        self.batch.get_model(slot, model=model)
        self.batch.get_data(slot, data=data)
