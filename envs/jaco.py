"""Base environment and shared reward terms of the Jaco tasks (Picking, Lobbing, Catching).

The tasks follow the authors' released ``dnc/envs/{picker,lob,catch}.py`` (rllab, MuJoCo 1.31), which
produced Table 1 of the paper; the arm is built by :mod:`dnc_envs.jaco_model`. Every difference from the
paper's Appendix B and from the authors' code is listed in ``docs/environments_jaco.rst``.

Each task is defined once, over a batch of simulations, by a :class:`JacoTask` (reset sampling,
observation, reward, termination, info), from plain functions of state arrays that broadcast over leading
batch axes (:func:`finger_centre`, :func:`holding_reward`, and the tasks' own). What Picking and Lobbing
share, the box, its start and the holding test, is here too (:func:`add_box`, :func:`box_start_states`,
:class:`HoldingTask`). The Gymnasium env
(a :class:`JacoEnv`) is one slot of it on its own ``MjData``; ``dnc_envs.make_batched_vec_env`` runs many
slots on MuJoCo's batch.

Reading positions: rllab's ``model.step()`` is ``mj_step``, after which MuJoCo's positions
(``subtree_com``) and contacts still describe the state at the start of that physics step. The authors
read them there; so do Picking and Lobbing (one reading per physics step, recorded by the simulation).
Catching ran rllab's ``model.forward()`` after its physics steps and reads the new state.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Sequence
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco import MujocoEnv
from gymnasium.utils import EzPickle

from .jaco_model import FINGER_BODIES, TIMESTEP, add_free_body, kinova_mesh_dir
from .simulation import Simulation
from .task import Columns, Records, Slots, Task, TaskEnv, repeat_rows, uniform, unknown_observations
from .validation import check_horizon, check_image_size, check_render_mode

#: the authors' holding test: the object counts as held while its centre is at least this high (m) ...
HOLD_MIN_HEIGHT = 0.08
#: ... closer than this to the finger centre (m) ...
HOLD_REACH = 0.1
#: ... and in front of the arm (x above this, m)
HOLD_MIN_X = 0.2
#: the box of Picking and Lobbing: an 8 cm cube of 0.2 kg
BOX_HALF_SIZE = 0.04
BOX_MASS = 0.2
#: the authors place the box's centre 3 cm high, 1 cm into the ground; the contact pushes it out
BOX_START_HEIGHT = 0.03
#: the authors' reset of Picking and Lobbing: the shoulder (joint 2) starts at -1 rad, every velocity gets
#: uniform noise this wide
SHOULDER_START = -1.0
VELOCITY_NOISE = 0.005
_SHOULDER_QPOS = 1
_BOX_QPOS = slice(9, 12)
_BOX_LINEAR_QVEL = slice(9, 12)


def finger_centre(finger_coms: np.ndarray) -> np.ndarray:
    """The authors' end-effector: the mean of the three finger links' centres of mass.

    :param finger_coms: centres of mass of the three finger bodies (..., 3, 3)
    :return: their mean (..., 3)
    """
    return finger_coms.sum(axis=-2) / finger_coms.shape[-2]


def distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distance between points over the last axis."""
    return np.sqrt(np.square(np.subtract(a, b)).sum(axis=-1))


def holding_reward(object_pos: np.ndarray, fingers: np.ndarray) -> np.ndarray:
    """The authors' per-physics-step holding reward (Picking, and Lobbing before the throw).

    :param object_pos: object centre (..., 3)
    :param fingers: finger centre (..., 3)
    :return: the object's height where it is held (at least 0.08 m high, within 0.1 m of the finger centre,
        at x > 0.2 m), else 0 (...)
    """
    z = object_pos[..., 2]
    held = (z >= HOLD_MIN_HEIGHT) & (distance(object_pos, fingers) < HOLD_REACH) & (object_pos[..., 0] > HOLD_MIN_X)
    return np.where(held, z, 0.0)


# Compiled models keyed by task class (no constructor argument changes a model); each env gets its own copy.
_MODEL_CACHE: dict[type, mujoco.MjModel] = {}


def cached_model(key: type, build: Callable[[], mujoco.MjSpec]) -> mujoco.MjModel:
    """Compile ``build()`` once per ``key`` and return a private copy of the compiled model.

    :param key: the task class
    :param build: returns the spec to compile on a cache miss
    :return: a fresh :class:`mujoco.MjModel` the caller may modify
    """
    if key not in _MODEL_CACHE:
        _MODEL_CACHE[key] = build().compile()
    return copy.deepcopy(_MODEL_CACHE[key])


def uniform_square(draws: np.ndarray, centre: Sequence[float], half_width: float) -> np.ndarray:
    """
    Points uniform in the square ``centre +- half_width`` (the authors' ``2 (rand - 0.5) noise``).

    :param draws: U[0, 1) draws, (k, len(centre))
    :param centre: the square's centre
    :param half_width: its half-width
    :return: (k, len(centre))
    """
    return np.asarray(centre, dtype=np.float64) + uniform(draws, -half_width, half_width)


def add_box(spec: mujoco.MjSpec) -> mujoco.MjsBody:
    """Add the box of Picking and Lobbing (the body ``object``), at its compiled position (the reset moves it).

    :param spec: the scene, after the arm (the box's free joint follows the arm's joints in qpos)
    """
    return add_free_body(spec, "object", (0.4, 0.1, BOX_START_HEIGHT), type=mujoco.mjtGeom.mjGEOM_BOX,
                         size=[BOX_HALF_SIZE] * 3, mass=BOX_MASS, rgba=[0.85, 0.25, 0.2, 1.0])


def box_start_states(
    init_qpos: np.ndarray, init_qvel: np.ndarray, box_positions: np.ndarray, noise_draws: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The authors' start of Picking and Lobbing, for k episodes: the model's initial pose with the shoulder at
    -1 rad, uniform noise of +-0.005 on every velocity, then the box put at its position at rest.

    :param init_qpos: the model's initial positions (the box's free joint at indices 9-15)
    :param init_qvel: the model's initial velocities
    :param box_positions: the boxes' start centres (k, 3), or one centre for all (3,) (m)
    :param noise_draws: U[0, 1) draws of the velocity noise (k, nv)
    :return: the start qpos (k, nq) and qvel (k, nv)
    """
    qvel = init_qvel + uniform(noise_draws, -VELOCITY_NOISE, VELOCITY_NOISE)
    qpos = repeat_rows(init_qpos, len(noise_draws))
    qpos[:, _SHOULDER_QPOS] = SHOULDER_START
    qpos[:, _BOX_QPOS] = box_positions
    qvel[:, _BOX_LINEAR_QVEL] = 0.0  # the authors zero the box's linear velocity only
    return qpos, qvel


class JacoTask(Task):
    """
    What the Jaco tasks share over a batch of slots: the object and the finger centre, read after each step.

    A task keeps per slot the *reading*: the object's centre and the finger centre as MuJoCo last computed
    them (after a reset's forward pass; after a step, those of its last physics step, or of the forward
    pass that ends it). Its observation and ``info`` use the reading.

    :param model: the task's compiled model
    :param n: number of slots
    """

    def __init__(self, model: mujoco.MjModel, n: int) -> None:
        super().__init__(model, n)
        #: body id of the box or ball (``object``); the env reads it from here
        self.object_body = model.body("object").id
        #: body ids of the three finger links
        self.finger_bodies = np.array([model.body(name).id for name in FINGER_BODIES])
        self._reading_object = np.zeros((n, 3))
        self._reading_fingers = np.zeros((n, 3))

    def _positions(self, coms: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(object centres, finger centres) from ``subtree_com`` arrays (..., nbody, 3)."""
        return coms[..., self.object_body, :], finger_centre(coms[..., self.finger_bodies, :])

    def _read(self, slots: Slots, objects: np.ndarray, fingers: np.ndarray) -> None:
        self._reading_object[slots] = objects
        self._reading_fingers[slots] = fingers

    def _read_current(self, slots: Slots, sim: Simulation) -> None:
        """Take the reading from the positions MuJoCo computed last."""
        self._read(slots, *self._positions(sim.field("subtree_com")[slots]))

    def begin(self, slots: Slots, sim: Simulation) -> None:
        self._read_current(slots, sim)

    def state_info(self, slots: Slots, sim: Simulation) -> Columns:
        """Info entries every task reports; tasks extend it with their metrics."""
        objects = self._reading_object[slots]
        return {"distance_to_hand": distance(objects, self._reading_fingers[slots]), "object_position": objects.copy()}

    def _state_preview(self, qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """A preview whose known entries are the start's positions and velocities (every Jaco observation's head)."""
        preview = unknown_observations(len(qpos), self.obs_size)
        preview[:, : self.nq], preview[:, self.nq : self.nq + self.nv] = qpos, qvel
        return preview


class HoldingTask(JacoTask):
    """
    A Jaco task scored per physics step by the authors' holding reward (Picking, Lobbing): it records the
    positions after every physics step and counts the steps with the box held. Its episodes start from
    the model's initial state (see :func:`box_start_states`).

    :param model: the task's compiled model
    :param n: number of slots
    """

    episode_attributes = ("time_in_hand",)

    def __init__(self, model: mujoco.MjModel, n: int) -> None:
        super().__init__(model, n)
        self._init_qpos, self._init_qvel = model.qpos0.copy(), np.zeros(model.nv)
        self._held_substeps = np.zeros(n, dtype=np.int64)

    def begin(self, slots: Slots, sim: Simulation) -> None:
        super().begin(slots, sim)
        self._held_substeps[slots] = 0

    def time_in_hand(self, slot: int) -> float:
        """Time a slot's box has been held this episode (s)."""
        return float(self._held_substeps[slot] * TIMESTEP)

    def _hold(self, records: Records) -> tuple[np.ndarray, np.ndarray]:
        """
        Score the holding over a step's physics steps, count the held ones and keep the last reading.

        :param records: the step's substep records, with ``subtree_com`` (n, frame_skip, nbody, 3)
        :return: the holding reward of the step (n,) and the object centres of its last physics step (n, 3)
        """
        objects, fingers = self._positions(records["subtree_com"])
        per_substep = holding_reward(objects, fingers)
        self._held_substeps += np.count_nonzero(per_substep, axis=1)
        self._read(slice(None), objects[:, -1], fingers[:, -1])
        return per_substep.sum(axis=1), objects[:, -1]


class JacoEnv(TaskEnv, MujocoEnv, EzPickle):
    """Base class of the Jaco tasks' Gymnasium envs: the authors' arm, 7 torque actions in [-1, 1].

    A task defines :meth:`_build_spec` (its scene) and :meth:`make_task` (its :class:`JacoTask`).

    :param frame_skip: physics steps (0.01 s each) per control step
    :param obs_size: length of the observation vector
    :param render_mode: ``None``, ``"human"``, ``"rgb_array"`` or ``"depth_array"``
    :param width: rendered image width (pixels)
    :param height: rendered image height (pixels)
    :param default_camera_config: free-camera settings (distance, azimuth, elevation, lookat)
    :param ezpickle_kwargs: the subclass's constructor arguments (so the env can be pickled)
    :param horizon: None, or the number of steps after which the task terminates every episode itself
        (``terminated=True``, not bootstrapped; see :class:`~dnc_envs.task.Episodes`)
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 20}

    def __init__(
        self,
        frame_skip: int,
        obs_size: int,
        render_mode: str | None,
        width: int,
        height: int,
        default_camera_config: dict[str, Any],
        ezpickle_kwargs: dict[str, Any],
        horizon: int | None = None,
    ) -> None:
        self.horizon = check_horizon(horizon)
        check_render_mode(render_mode, self.metadata["render_modes"])
        check_image_size("width", width)
        check_image_size("height", height)
        EzPickle.__init__(self, **ezpickle_kwargs)
        obs_space = spaces.Box(-np.inf, np.inf, shape=(obs_size,), dtype=np.float64)
        # the model is built in code; the path given to MujocoEnv is the folder its meshes are read from
        MujocoEnv.__init__(
            self, kinova_mesh_dir(), frame_skip, obs_space, render_mode=render_mode, width=width, height=height,
            default_camera_config=default_camera_config,
        )
        self._init_task()

    # --- model -------------------------------------------------------------------------------------------------
    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """Compile (or copy from the module cache) the task's scene instead of loading a file."""
        model = cached_model(type(self), self._build_spec)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

    def _build_spec(self) -> mujoco.MjSpec:
        """The task's scene: ground, arm, objects and motors (override)."""
        raise NotImplementedError

    # --- state readings --------------------------------------------------------------------------------------------
    @property
    def object_position(self) -> np.ndarray:
        """Centre of mass of the box or ball as MuJoCo last computed it (m, a copy)."""
        return self.data.subtree_com[self._task.object_body].copy()

    @property
    def finger_centre(self) -> np.ndarray:
        """Mean of the three finger links' centres of mass as MuJoCo last computed it (m, a copy)."""
        return finger_centre(self.data.subtree_com[self._task.finger_bodies])
