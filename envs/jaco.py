"""Base environment and shared reward terms of the Jaco tasks (Picking, Lobbing, Catching).

The tasks follow the authors' released ``dnc/envs/{picker,lob,catch}.py`` (rllab, MuJoCo 1.31), which
produced Table 1 of the paper; the arm is built by :mod:`dnc_envs.jaco_model`. Every difference from the
paper's Appendix B and from the authors' code is listed in ``docs/environments_jaco.rst``.

Rewards, terminations and observations are plain functions of state arrays that broadcast over leading
batch axes (:func:`finger_centre`, :func:`holding_reward`, and the tasks' own); the environments feed them
from their ``MjData``.

Reading positions: rllab's ``model.step()`` is ``mj_step``, after which MuJoCo's positions
(``subtree_com``) and contacts still describe the state at the start of that physics step. The authors
read them there; so do Picking and Lobbing (one reading per physics step). Catching ran rllab's
``model.forward()`` after its physics steps and reads the new state.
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

from .jaco_model import FINGER_BODIES, kinova_mesh_dir
from .validation import ActionChecker, InstabilityMonitor

#: the authors' holding test: the object counts as held while its centre is at least this high (m) ...
HOLD_MIN_HEIGHT = 0.08
#: ... closer than this to the finger centre (m) ...
HOLD_REACH = 0.1
#: ... and in front of the arm (x above this, m)
HOLD_MIN_X = 0.2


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


def touches(contact_pairs: np.ndarray, geom: int, partners: np.ndarray) -> bool:
    """Whether a contact list holds a contact between ``geom`` and any geom flagged in ``partners``.

    :param contact_pairs: (geom1, geom2) of each contact, MuJoCo's ``data.contact.geom[:ncon]``
    :param geom: the geom id
    :param partners: one flag per geom of the model (bool)
    """
    first, second = contact_pairs[:, 0], contact_pairs[:, 1]
    return bool(np.any(((first == geom) & partners[second]) | ((second == geom) & partners[first])))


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


def check_number(name: str, value: Any, minimum: float = 0.0) -> float:
    """Return ``value`` as a float; raise ``ValueError`` unless it is a finite number >= ``minimum``."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = float("nan")
    if not (np.isfinite(number) and number >= minimum):
        raise ValueError(f"{name} must be a finite number >= {minimum}, got {value!r}")
    return number


def check_point(name: str, value: Any, size: int = 2) -> np.ndarray:
    """Return ``value`` as a float array; raise ``ValueError`` unless it is ``size`` finite numbers."""
    try:
        point = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        point = np.full(0, np.nan)
    if point.shape != (size,) or not np.all(np.isfinite(point)):
        raise ValueError(f"{name} must be {size} finite numbers, got {value!r}")
    return point


class JacoEnv(MujocoEnv, EzPickle):
    """Base class of the Jaco tasks: the authors' arm, 7 torque actions in [-1, 1], safe stepping.

    A task defines :meth:`_build_spec` (its scene), ``reset_model``, ``_get_obs``, :meth:`_get_rew`,
    :meth:`_terminated` and :meth:`_state_info`, and may replace :meth:`_simulate` (how the physics steps
    of one control step run and what is read after them).

    :param frame_skip: physics steps (0.01 s each) per control step
    :param obs_size: length of the observation vector
    :param object_body: name of the body whose centre of mass is the task's object (box or ball)
    :param render_mode: ``None``, ``"human"``, ``"rgb_array"`` or ``"depth_array"``
    :param width: rendered image width (pixels)
    :param height: rendered image height (pixels)
    :param default_camera_config: free-camera settings (distance, azimuth, elevation, lookat)
    :param ezpickle_kwargs: the subclass's constructor arguments (so the env can be pickled)
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 20}

    def __init__(
        self,
        frame_skip: int,
        obs_size: int,
        object_body: str,
        render_mode: str | None,
        width: int,
        height: int,
        default_camera_config: dict[str, Any],
        ezpickle_kwargs: dict[str, Any],
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        for name, size in (("width", width), ("height", height)):
            if not (isinstance(size, int | np.integer) and size > 0):
                raise ValueError(f"{name} must be a positive integer (pixels), got {size!r}")
        EzPickle.__init__(self, **ezpickle_kwargs)
        obs_space = spaces.Box(-np.inf, np.inf, shape=(obs_size,), dtype=np.float64)
        # the model is built in code; the path given to MujocoEnv is the folder its meshes are read from
        MujocoEnv.__init__(
            self, kinova_mesh_dir(), frame_skip, obs_space, render_mode=render_mode, width=width, height=height,
            default_camera_config=default_camera_config,
        )
        self._object = self.model.body(object_body).id
        self._fingers = np.array([self.model.body(name).id for name in FINGER_BODIES])
        self._tracked = np.array([self._object, *self._fingers])  # the bodies read after each physics step
        self._reading = (np.zeros(3), np.zeros(3))  # (object, finger centre) of the last reading
        self._check_action = ActionChecker(self.action_space)
        self._monitor = InstabilityMonitor(self.data)
        self._last_obs = np.zeros(obs_size)
        self._last_info: dict[str, Any] = {}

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
        return self.data.subtree_com[self._object].copy()

    @property
    def finger_centre(self) -> np.ndarray:
        """Mean of the three finger links' centres of mass as MuJoCo last computed it (m, a copy)."""
        return finger_centre(self.data.subtree_com[self._fingers])

    def _read_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """(object centre, finger centre) from the positions MuJoCo last computed; kept for the observation."""
        coms = self.data.subtree_com[self._tracked]
        self._reading = (coms[0], finger_centre(coms[1:]))
        return self._reading

    def _simulate(self) -> tuple[np.ndarray, np.ndarray]:
        """Run the physics steps of one control step, reading the positions after each (as rllab did).

        :return: object centres and finger centres, one row per physics step (frame_skip, 3) each
        """
        coms = np.empty((self.frame_skip, len(self._tracked), 3))
        for k in range(self.frame_skip):
            mujoco.mj_step(self.model, self.data)
            coms[k] = self.data.subtree_com[self._tracked]
        objects, fingers = coms[:, 0], finger_centre(coms[:, 1:])
        self._reading = (objects[-1], fingers[-1])
        return objects, fingers

    # --- stepping ------------------------------------------------------------------------------------------------
    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply the 7 motor controls for one control step and score it as the authors did.

        :param action: 7 values in [-1, 1] (arm joints 1-6, fingers); values outside are clipped, a wrong
            shape or a NaN/inf entry raises ``ValueError`` before anything reaches the simulation
        :return: observation, reward, terminated, truncated (always False: the TimeLimit wrapper truncates), info
        """
        self.data.ctrl[:] = self._control(action)
        objects, fingers = self._simulate()
        if self._monitor.check():
            # the state is meaningless after a blow-up: repeat the last finite figures, flag the failure
            return self._last_obs.copy(), 0.0, True, False, {**self._last_info, "is_success": False, "physics_unstable": True}
        reward, reward_info = self._get_rew(objects, fingers)
        terminated = self._terminated(reward)
        obs = self._get_obs()
        info = {**self._state_info(objects[-1], fingers[-1]), **reward_info, "physics_unstable": False}
        self._last_obs, self._last_info = obs, info
        if self.render_mode == "human":
            self.render()
        return obs.copy(), reward, terminated, False, info

    def _control(self, action: Any) -> np.ndarray:
        """The action as motor controls: float64, clipped to [-1, 1]; ``ValueError`` if it is not 7 finite numbers."""
        try:
            numbers = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise ValueError(f"Expected an action of 7 numbers in [-1, 1], got {action!r}.") from err
        return self._check_action(numbers)

    def _get_rew(self, objects: np.ndarray, fingers: np.ndarray) -> tuple[float, dict[str, Any]]:
        """Reward of the control step and its terms, from the readings of :meth:`_simulate` (override)."""
        raise NotImplementedError

    def _terminated(self, reward: float) -> bool:
        """Whether the episode ends after a step that earned ``reward`` (override; default never)."""
        return False

    def _state_info(self, object_pos: np.ndarray, fingers: np.ndarray) -> dict[str, Any]:
        """Info entries every task reports; tasks extend it with their metrics.

        :param object_pos: the object's centre (m)
        :param fingers: the finger centre (m)
        """
        return {"distance_to_hand": float(distance(object_pos, fingers)), "object_position": object_pos.copy()}

    def _set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Write the state as the authors' ``set_state`` did (then ``mj_forward``) and start a new episode."""
        self.set_state(qpos, qvel)
        self._monitor.reset()

    def _finish_reset(self) -> np.ndarray:
        """Read the reset state's positions, record its observation (for blow-up steps) and return a copy."""
        self._read_positions()
        self._last_obs = self._get_obs()
        return self._last_obs.copy()

    def _get_reset_info(self) -> dict[str, Any]:
        objects, fingers = self._reading
        self._last_info = {**self._state_info(objects, fingers), "physics_unstable": False}
        return dict(self._last_info)

    @staticmethod
    def _uniform_square(rng: np.random.Generator, centre: Sequence[float], half_width: float) -> np.ndarray:
        """A point uniform in the square ``centre +- half_width`` (the authors' ``2 (rand - 0.5) noise``)."""
        return np.asarray(centre, dtype=np.float64) + rng.uniform(-half_width, half_width, size=len(centre))
