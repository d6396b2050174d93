"""MuJoCo Warp as a third :class:`~dnc_envs.simulation.Simulation`: the slots are the worlds of one model.

MuJoCo Warp (``mujoco_warp``, Google DeepMind and NVIDIA) runs MuJoCo's pipeline as Warp kernels over a
batch of worlds, on a CUDA GPU or on Warp's CPU device (the same kernels, compiled for the CPU). Its
arrays live in device memory, in float32; the tasks read numpy arrays. So :class:`WarpSimulation` keeps a
host copy (float64) of everything a task reads, and copies from the device at fixed points only:

* after :meth:`~WarpSimulation.step`: ``qpos``, ``qvel``, the readout's fields and the substep records,
  for every slot;
* after :meth:`~WarpSimulation.set_state`: ``qpos``, ``qvel`` and the readout's fields of the slots named
  (Warp runs ``forward`` on every world, which recomputes the other worlds' derived fields at their
  unchanged state; their host copies keep what the last step left, as MuJoCo C's batch does);
* after :meth:`~WarpSimulation.reset`: ``qpos`` and ``qvel`` of the slots named (a ``set_state`` follows).

Between those points the host arrays do not change; writing into them changes nothing on the device
(use :meth:`~WarpSimulation.set_state`). Per-slot model edits (the stairs of an episode) are kept on the
host and uploaded once before the next ``forward`` or step: Warp's model fields with a leading world axis
(``put_model``'s batched fields), expanded from one shared row on first write.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from contextlib import contextmanager
from types import ModuleType
from typing import Any

import mujoco
import numpy as np

from .simulation import Readout, Simulation

#: the install command of the optional dependencies (setup.cfg's ``gpu`` extra)
GPU_EXTRA = 'pip install "sb3-dnc[gpu]"'
#: devices :class:`WarpSimulation` runs on: Warp's CPU device, the default CUDA GPU, or a numbered one
DEVICE_PATTERN = re.compile(r"cpu|cuda(:\d+)?")
#: model fields MuJoCo C precomputes for its midphase, which MuJoCo Warp does not have (its broadphase
#: tests every allowed geom pair against ``geom_aabb`` and ``geom_rbound``): edits to them are not needed
C_ONLY_MODEL_FIELDS = frozenset({"bvh_aabb"})
#: contacts and constraint rows allocated per world; MuJoCo C needs about 10 contacts and 45 rows at most in
#: the five tasks' random-action episodes (Warp flags an overflow, reported as a blow-up)
NCONMAX = 64
NJMAX = 128
#: MjData's frame matrices that MuJoCo Warp (from 4.2) holds as quaternions: the field it holds instead
QUATERNION_FRAMES = {"xmat": "xquat", "geom_xmat": "geom_xquat", "site_xmat": "site_xquat", "ximat": "xiquat"}


def import_warp() -> tuple[ModuleType, ModuleType]:
    """
    :return: the modules ``warp`` and ``mujoco_warp``
    :raises ImportError: naming the install command if either is missing
    """
    try:
        import mujoco_warp
        import warp
    except ImportError as err:
        raise ImportError(
            f"backend='warp' needs MuJoCo Warp (mujoco-warp and warp-lang), which is not installed: {GPU_EXTRA}"
        ) from err
    if warp.config.log_level == warp.LOG_INFO:  # Warp's default: a line per compiled module; a user's choice stays
        warp.config.log_level = warp.LOG_WARNING
    return warp, mujoco_warp


def check_device(device: str) -> str:
    """
    Check a Warp device name before anything is compiled.

    :param device: ``"cpu"``, ``"cuda"`` or ``"cuda:N"``
    :return: the name
    :raises ValueError: for another name, or a CUDA device that this machine does not have
    :raises ImportError: if Warp is not installed
    """
    if not isinstance(device, str) or DEVICE_PATTERN.fullmatch(device) is None:
        raise ValueError(f"device must be 'cpu' or 'cuda' (or 'cuda:N') for backend='warp', got {device!r}")
    warp, _ = import_warp()
    if device.startswith("cuda"):
        count = warp.get_cuda_device_count()
        index = int(device.partition(":")[2] or 0)
        if index >= count:
            raise ValueError(
                f"device={device!r}: Warp finds {count} CUDA device(s) on this machine; use device='cpu' (Warp's "
                "CPU device runs the same kernels) or backend='mujoco'"
            )
    return device


def put_warp_model(mujoco_warp: ModuleType, model: mujoco.MjModel) -> Any:
    """
    The model on the current Warp device (this allocates arrays, it compiles nothing).

    :raises ValueError: naming the feature if MuJoCo Warp does not support one the model uses
    """
    try:
        return mujoco_warp.put_model(model)
    except NotImplementedError as err:
        raise ValueError(
            f"MuJoCo Warp {mujoco_warp.__version__} cannot simulate this task's model with these options: {err}; "
            "use backend='mujoco'"
        ) from err


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """
    Products of quaternions (w, x, y, z), as ``mju_mulQuat``.

    :param a: (..., 4)
    :param b: (..., 4), broadcast against ``a``
    :return: (..., 4)
    """
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack((aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw), axis=-1)


def quat_to_mat(quat: np.ndarray) -> np.ndarray:
    """
    Rotation matrices of unit quaternions (w, x, y, z), as ``mju_quat2Mat``.

    :param quat: (..., 4)
    :return: (..., 3, 3)
    """
    w, x, y, z = np.moveaxis(quat, -1, 0)
    rows = (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )
    return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)


class WarpSimulation(Simulation):
    """
    ``n`` slots of one model as the worlds of a MuJoCo Warp model and data, on a GPU or Warp's CPU device.

    A control step is ``frame_skip`` calls of ``mujoco_warp.step`` on every world (then ``forward`` if the
    readout asks for it); the substep records are copied on the device and read back once. The host
    arrays follow the sync points of the module's docstring.

    Blow-ups: MuJoCo Warp raises no bad-state warnings and does not reset a diverging world, so the
    simulation applies MuJoCo C's test after every control step: an entry of ``qpos``, ``qvel`` or ``qacc``
    that is not finite or exceeds ``mujoco.mjMAXVAL`` (1e10) counts as a bad-state warning, as does a
    contact or constraint overflow (Warp drops what does not fit); each once per episode.

    :param model: the task's compiled model (it is not modified)
    :param n: number of slots (worlds)
    :param readout: how a control step runs and what is read
    :param device: the Warp device (see :func:`check_device`)
    :param nconmax: contacts allocated per world (all worlds share one pool of ``n * nconmax``)
    :param njmax: constraint rows allocated per world
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        n: int,
        readout: Readout,
        device: str = "cuda",
        nconmax: int = NCONMAX,
        njmax: int = NJMAX,
    ) -> None:
        super().__init__(model, n, readout)
        self.device = check_device(device)
        self._wp, self._mjw = import_warp()
        with self._on_device():
            self._m = put_warp_model(self._mjw, model)
            self._d = self._mjw.make_data(model, nworld=n, nconmax=nconmax, njmax=njmax)
        template = mujoco.MjData(model)
        names = ("qpos", "qvel", *readout.fields)
        # host copies in MuJoCo C's shapes (a body's frame is a matrix in MjData, a quaternion in Warp's data)
        self._host = {name: np.zeros((n, *np.shape(getattr(template, name)))) for name in names}
        self._records = self._allocate_records(template)
        with self._on_device():
            self._device_records = {
                name: self._wp.empty((readout.frame_skip, *getattr(self._d, name).shape), getattr(self._d, name).dtype)
                for name in readout.substep_fields
            }
        self._slot_fields: dict[str, np.ndarray] = {}  # per-slot model fields, C shapes (n, ...), float64
        self._dirty: set[str] = set()
        self._overflow = np.zeros(n, dtype=bool)
        self._bad_state = np.zeros(n, dtype=bool)  # MuJoCo C's bad-state test failed since the slot's reset
        self.reset(np.arange(n))

    @contextmanager
    def _on_device(self) -> Iterator[None]:
        """Warp allocates and launches on its current device: make it this simulation's."""
        with self._wp.ScopedDevice(self.device):
            yield

    # ------------------------------------------------------------------------------------------ state
    @property
    def qpos(self) -> np.ndarray:
        return self._host["qpos"]

    @property
    def qvel(self) -> np.ndarray:
        return self._host["qvel"]

    def field(self, name: str) -> np.ndarray:
        return self._host[name]

    def _pull(self, names: tuple[str, ...], slots: np.ndarray | slice) -> None:
        """Copy device arrays (and the overflow flags) into their host copies, for some slots."""
        for name in names:
            host = self._host[name]
            host[slots] = self._device_array(name).reshape(host.shape)[slots]
        self._overflow[slots] = self._d.overflow.numpy()[slots] != 0

    def _device_array(self, name: str) -> np.ndarray:
        if name in QUATERNION_FRAMES:  # MuJoCo Warp keeps the frames as quaternions: MjData's matrices from them
            return quat_to_mat(getattr(self._d, QUATERNION_FRAMES[name]).numpy())
        return getattr(self._d, name).numpy()

    # ------------------------------------------------------------------------------------------ resets
    def reset(self, slots: np.ndarray) -> None:
        mask = np.zeros(self.n, dtype=bool)
        mask[slots] = True
        with self._on_device():
            self._mjw.reset_data(self._m, self._d, reset=self._wp.array(mask, dtype=bool))
        self._pull(("qpos", "qvel"), slots)
        self._bad_state[slots] = False
        self._forget_warnings(slots)

    def set_state(self, slots: np.ndarray, qpos: np.ndarray, qvel: np.ndarray) -> None:
        self._host["qpos"][slots] = qpos
        self._host["qvel"][slots] = qvel
        # the other slots' host copies are what their device rows hold, so the upload leaves them as they are
        self._d.qpos.assign(self._host["qpos"].astype(np.float32))
        self._d.qvel.assign(self._host["qvel"].astype(np.float32))
        self._flush_model_fields()
        with self._on_device():
            self._mjw.forward(self._m, self._d)
        self._pull(tuple(self._host), slots)

    # ------------------------------------------------------------------------------------- model fields
    def set_model_field(self, slots: np.ndarray, name: str, index: np.ndarray, values: np.ndarray) -> None:
        self._slot_field(name)[np.asarray(slots)[:, None], index] = values
        if name not in C_ONLY_MODEL_FIELDS:  # those stay on the host, for rendering: Warp has no midphase tree
            self._dirty.add(name)

    def _slot_field(self, name: str) -> np.ndarray:
        """The host copy of a per-slot model field, made from the model's value on first use."""
        if name not in self._slot_fields:
            if name not in C_ONLY_MODEL_FIELDS and not getattr(getattr(self._m, name, None), "shape", ()):
                raise ValueError(f"MuJoCo Warp's model has no per-world field {name!r} to set per slot")
            self._slot_fields[name] = np.tile(getattr(self.model, name), (self.n,) + (1,) * getattr(self.model, name).ndim)
        return self._slot_fields[name]

    def _flush_model_fields(self) -> None:
        """Upload the per-slot model fields written since the last upload, with a world axis of ``n``."""
        if not self._dirty:
            return
        for name in self._dirty:
            shared = getattr(self._m, name)
            values = self._slot_fields[name].reshape((self.n, *shared.shape[1:], *getattr(shared.dtype, "_shape_", ())))
            if shared.shape[0] == self.n:
                shared.assign(values.astype(np.float32))
            else:  # the first write: the field gets its world axis (kernels then read row world % n)
                with self._on_device():
                    setattr(self._m, name, self._wp.array(values.astype(np.float32), dtype=shared.dtype))
        if self._dirty & {"geom_pos", "geom_quat"}:
            self._place_static_geoms()
        self._dirty.clear()

    def _place_static_geoms(self) -> None:
        """
        World poses of the geoms fixed to the world, from their per-slot ``geom_pos``/``geom_quat``.

        MuJoCo Warp computes them once, in ``make_data``, and its kinematics skips them after that (MuJoCo C
        recomputes them in every ``mj_kinematics``), so a moved stair needs them written here.
        """
        m = self.model
        static = np.flatnonzero((m.body_weldid[m.geom_bodyid] == 0) & (m.body_mocapid[m.body_rootid[m.geom_bodyid]] == -1))
        data = mujoco.MjData(m)
        mujoco.mj_kinematics(m, data)  # the poses of the world-fixed bodies, which never move
        body = m.geom_bodyid[static]
        body_xmat = data.xmat[body].reshape(-1, 3, 3)
        pos = self._slot_fields.get("geom_pos", m.geom_pos[None])[:, static]
        quat = self._slot_fields.get("geom_quat", m.geom_quat[None])[:, static]
        geom_xpos, geom_xquat = self._d.geom_xpos.numpy().copy(), self._d.geom_xquat.numpy().copy()
        geom_xpos[:, static] = data.xpos[body] + np.einsum("gij,wgj->wgi", body_xmat, pos)
        geom_xquat[:, static] = quat_mul(data.xquat[body], quat)
        self._d.geom_xpos.assign(geom_xpos)
        self._d.geom_xquat.assign(geom_xquat)

    # ------------------------------------------------------------------------------------------ stepping
    def step(self, ctrl: np.ndarray) -> dict[str, np.ndarray]:
        self._d.ctrl.assign(np.asarray(ctrl, dtype=np.float32))
        self._flush_model_fields()
        with self._on_device():
            for k in range(self.readout.frame_skip):
                self._mjw.step(self._m, self._d)
                for name, record in self._device_records.items():
                    self._wp.copy(record[k], getattr(self._d, name))
            if self.readout.forward:
                self._mjw.forward(self._m, self._d)
        self._pull(tuple(self._host), slice(None))
        self._bad_state |= self._beyond_bounds()
        for name, record in self._records.items():
            # (frame_skip, n, ...) on the device, (n, frame_skip, ...) for the task
            record[:] = np.swapaxes(self._device_records[name].numpy(), 0, 1).reshape(record.shape)
        return self._records

    def _beyond_bounds(self) -> np.ndarray:
        """MuJoCo C's ``mj_checkPos``/``mj_checkVel``/``mj_checkAcc``: an entry not finite or beyond ``mjMAXVAL``."""
        qacc = self._device_array("qacc")
        bad = np.zeros(self.n, dtype=bool)
        for values in (self.qpos, self.qvel, qacc):
            bad |= ~(np.abs(values) <= mujoco.mjMAXVAL).all(axis=1)  # NaN fails the comparison too
        return bad

    def _warning_counts(self) -> np.ndarray:
        # both flags stay set until the slot's reset: one warning each
        return self._overflow.astype(np.int64) + self._bad_state

    # ------------------------------------------------------------------------------------------ rendering
    def slot_model_and_data(self, slot: int, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """
        Put one slot into ``model`` and ``data`` for rendering: its per-slot model fields (``bvh_aabb`` too, so
        that the model collides as the slot's), its positions and velocities (as last synced), then
        ``mj_forward`` in MuJoCo C.
        """
        for name, values in self._slot_fields.items():
            getattr(model, name)[:] = values[slot]
        data.qpos[:] = self.qpos[slot]
        data.qvel[:] = self.qvel[slot]
        mujoco.mj_forward(model, data)
