"""Shared Kinova Jaco scene and base environment for the Picking, Lobbing and Catching tasks.

The arm and hand come from dm-control's installed model files (``dm_control/third_party/kinova``); nothing is
copied into this repository. :func:`build_jaco_spec` composes them with :class:`mujoco.MjSpec` into a scene
with a floor, a table and torque actuators; each task adds its object on top of that spec.

World frame: the origin is the arm's base on the table top, z points up, x points away from the table's back
edge (towards the lobbing targets and the ball thrower). The floor lies ``TABLE_HEIGHT`` below the table top.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable, Sequence
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium.envs.mujoco import MujocoEnv
from gymnasium.utils import EzPickle

# Peak joint torques from Kinova's datasheet (the values dm-control uses as force limits), in N m.
ARM_TORQUE_LIMITS = (30.5, 30.5, 30.5, 6.8, 6.8, 6.8)
# Torque on each finger hinge at full finger action. dm-control's hand uses +-1 N m per finger (~25 N grip);
# against the hinges' damping that closes the hand in ~0.8 s, too slow to catch a ball, so we use 2 N m.
DEFAULT_FINGER_TORQUE = 2.0
TABLE_HEIGHT = 0.4
# Table top extent in the world frame (x_min, x_max, y_min, y_max); the arm base sits at the origin.
TABLE_EXTENT = (-0.3, 0.8, -0.6, 0.6)
FINGER_OPEN = 0.15  # lower limit of the finger hinges (open hand)
N_ARM_JOINTS = 6
N_HAND_JOINTS = 3
N_JACO_JOINTS = N_ARM_JOINTS + N_HAND_JOINTS
ACTION_DIM = N_ARM_JOINTS + 1
HAND_PREFIX = "hand_"

# MuJoCo resets the simulation by itself when it meets these; we turn them into a terminated episode.
_INSTABILITY_WARNINGS = (
    int(mujoco.mjtWarning.mjWARN_BADQPOS),
    int(mujoco.mjtWarning.mjWARN_BADQVEL),
    int(mujoco.mjtWarning.mjWARN_BADQACC),
)


def kinova_model_dir() -> str:
    """Return the folder of dm-control's installed Kinova Jaco model files."""
    import dm_control

    return os.path.join(os.path.dirname(dm_control.__file__), "third_party", "kinova")


def _load_part(filename: str) -> mujoco.MjSpec:
    """Load one dm-control Jaco MJCF file as a spec with absolute mesh paths (so it can be attached anywhere)."""
    folder = kinova_model_dir()
    spec = mujoco.MjSpec.from_file(os.path.join(folder, filename))
    mesh_dir = os.path.join(folder, spec.meshdir)
    for mesh in spec.meshes:
        mesh.file = os.path.join(mesh_dir, mesh.file)
    spec.meshdir = ""
    return spec


def _add_table_and_floor(spec: mujoco.MjSpec) -> None:
    """Add lights, a checkered floor and the table the arm stands on."""
    spec.add_texture(
        name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.35, 0.4, 0.45], rgb2=[0.25, 0.3, 0.35], width=256, height=256,
    )
    spec.add_material(name="floor", textures=["", "grid"], texrepeat=[8, 8], reflectance=0.1)
    spec.add_material(name="table", rgba=[0.6, 0.45, 0.3, 1.0])
    world = spec.worldbody
    world.add_light(pos=[0.5, -1.0, 3.0], dir=[-0.2, 0.3, -1.0], diffuse=[0.7, 0.7, 0.7])
    world.add_light(pos=[1.5, 1.0, 2.5], dir=[-0.3, -0.3, -1.0], diffuse=[0.3, 0.3, 0.3])
    world.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[6.0, 6.0, 0.1], pos=[1.0, 0.0, -TABLE_HEIGHT],
        material="floor",
    )
    x0, x1, y0, y1 = TABLE_EXTENT
    world.add_geom(
        name="table", type=mujoco.mjtGeom.mjGEOM_BOX, material="table",
        size=[(x1 - x0) / 2, (y1 - y0) / 2, TABLE_HEIGHT / 2],
        pos=[(x1 + x0) / 2, (y1 + y0) / 2, -TABLE_HEIGHT / 2],
    )


def _add_actuators(spec: mujoco.MjSpec, finger_torque: float) -> None:
    """Six arm torque motors and one motor on a fixed tendon that closes the three fingers together.

    Controls live in [-1, 1]; the gear turns them into torques at the joints' force limits.
    """
    for i, limit in enumerate(ARM_TORQUE_LIMITS):
        motor = spec.add_actuator(name=f"motor_{i + 1}", target=f"joint_{i + 1}", trntype=mujoco.mjtTrn.mjTRN_JOINT)
        motor.set_to_motor()
        motor.gear[0] = limit
        motor.ctrllimited = 1
        motor.ctrlrange = [-1.0, 1.0]
    tendon = spec.add_tendon(name="fingers")
    for i in range(N_HAND_JOINTS):
        tendon.wrap_joint(f"{HAND_PREFIX}finger_{i + 1}", 1.0)
    grip = spec.add_actuator(name="motor_fingers", target="fingers", trntype=mujoco.mjtTrn.mjTRN_TENDON)
    grip.set_to_motor()
    grip.gear[0] = finger_torque
    grip.ctrllimited = 1
    grip.ctrlrange = [-1.0, 1.0]


def build_jaco_spec(
    timestep: float = 0.01, finger_torque: float = DEFAULT_FINGER_TORQUE, gravity_compensation: bool = True
) -> mujoco.MjSpec:
    """Compose arm, hand, table, floor and actuators into one spec (tasks then add their objects).

    :param timestep: physics time step in seconds
    :param finger_torque: torque on each finger hinge at finger action 1 (N m)
    :param gravity_compensation: let MuJoCo cancel gravity on the arm and hand bodies, as the Jaco's own
        controller does in torque mode; the object stays fully subject to gravity
    :return: the composed, not yet compiled spec
    """
    # The arm's spec becomes the scene (its base body is a child of the world at the origin).
    spec = _load_part("jaco_arm.xml")
    spec.modelname = "jaco_scene"
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480
    _add_table_and_floor(spec)
    hand = _load_part("jaco_hand.xml")
    spec.attach(hand, site=spec.site("wristsite"), prefix=HAND_PREFIX)
    if gravity_compensation:
        for body in spec.bodies:
            if body.name.startswith("b_") or body.name.startswith(HAND_PREFIX):
                body.gravcomp = 1.0
    _add_actuators(spec, finger_torque)
    return spec


# Compiled models keyed by (task class, construction arguments); each env gets its own deep copy.
_MODEL_CACHE: dict[tuple, mujoco.MjModel] = {}


def cached_model(key: tuple, build: Callable[[], mujoco.MjSpec]) -> mujoco.MjModel:
    """Compile ``build()`` once per ``key`` and return a private copy of the compiled model.

    :param key: hashable description of everything that changes the model
    :param build: returns the spec to compile on a cache miss
    :return: a fresh :class:`mujoco.MjModel` the caller may modify
    """
    if key not in _MODEL_CACHE:
        _MODEL_CACHE[key] = build().compile()
    return copy.deepcopy(_MODEL_CACHE[key])


def check_positive(**values: float) -> None:
    """Raise ``ValueError`` unless every keyword value is a finite number > 0."""
    for name, value in values.items():
        if not (isinstance(value, int | float | np.floating | np.integer) and np.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {value!r}")


def check_range(name: str, low: float, high: float) -> None:
    """Raise ``ValueError`` unless ``low < high`` are finite numbers."""
    if not (np.isfinite(low) and np.isfinite(high) and low < high):
        raise ValueError(f"{name} must be a finite interval (low, high) with low < high, got ({low!r}, {high!r})")


class JacoEnv(MujocoEnv, EzPickle):
    """Base class for the Jaco tasks: 7 torque actions in [-1, 1], cached model, safe stepping.

    Subclasses define ``_add_objects`` (extend the spec), ``reset_model``, ``_get_obs`` and ``_evaluate``
    (reward, terminated, info) and set ``metadata["render_fps"]`` to ``1 / (timestep * frame_skip)``.

    :param obs_dim: size of the observation vector
    :param timestep: physics time step (s)
    :param frame_skip: physics steps per control step
    :param home_qpos: six arm joint angles (rad) of the home pose, inside the joint limits
    :param arm_noise: half width of the uniform noise added to each arm joint at reset (rad)
    :param finger_torque: torque per finger hinge at finger action 1 (N m)
    :param gravity_compensation: cancel gravity on the arm and hand (see :func:`build_jaco_spec`)
    :param model_key: extra hashable values that identify the task's model for the compile cache
    :param render_mode: ``None``, ``"human"``, ``"rgb_array"`` or ``"depth_array"``
    :param width: rendered image width (pixels)
    :param height: rendered image height (pixels)
    :param default_camera_config: free-camera settings (distance, azimuth, elevation, lookat)
    :param ezpickle_kwargs: the subclass's constructor arguments (so the env can be pickled)
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 20}

    def __init__(
        self,
        obs_dim: int,
        timestep: float,
        frame_skip: int,
        home_qpos: Sequence[float],
        arm_noise: float,
        finger_torque: float,
        gravity_compensation: bool,
        model_key: tuple,
        render_mode: str | None,
        width: int,
        height: int,
        default_camera_config: dict[str, Any],
        ezpickle_kwargs: dict[str, Any],
    ) -> None:
        check_positive(finger_torque=finger_torque, width=width, height=height)
        if not (isinstance(frame_skip, int | np.integer) and frame_skip >= 1):
            raise ValueError(f"frame_skip must be an integer >= 1, got {frame_skip!r}")
        if not (np.isfinite(arm_noise) and arm_noise >= 0):
            raise ValueError(f"arm_noise must be a finite number >= 0, got {arm_noise!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        EzPickle.__init__(self, **ezpickle_kwargs)
        self._timestep = float(timestep)
        self._finger_torque = float(finger_torque)
        self._gravity_compensation = bool(gravity_compensation)
        self._model_key = (type(self).__name__, self._timestep, self._finger_torque, self._gravity_compensation, *model_key)
        self.home_qpos = np.asarray(home_qpos, dtype=np.float64)
        self.arm_noise = float(arm_noise)
        obs_space = spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float64)
        MujocoEnv.__init__(
            self, os.path.join(kinova_model_dir(), "jaco_arm.xml"), frame_skip, obs_space,
            render_mode=render_mode, width=width, height=height, default_camera_config=default_camera_config,
        )
        self._check_home_pose()
        self._cache_ids()
        self._warning_counts = self._instability_count()

    # --- model -------------------------------------------------------------------------------------------------
    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """Build (or copy from the module cache) the composed model instead of loading ``self.fullpath``."""

        def build() -> mujoco.MjSpec:
            spec = build_jaco_spec(self._timestep, self._finger_torque, self._gravity_compensation)
            self._add_objects(spec)
            return spec

        model = cached_model(self._model_key, build)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

    def _add_objects(self, spec: mujoco.MjSpec) -> None:
        """Add the task's objects to the composed spec (override)."""
        raise NotImplementedError

    def _check_home_pose(self) -> None:
        """Reject a home pose outside the arm's joint limits (qpos = 0 is outside for joints 2 and 3)."""
        if self.home_qpos.shape != (N_ARM_JOINTS,) or not np.all(np.isfinite(self.home_qpos)):
            raise ValueError(f"home_qpos must be {N_ARM_JOINTS} finite joint angles, got {self.home_qpos!r}")
        limited = self.model.jnt_limited[:N_ARM_JOINTS].astype(bool)
        low, high = self.model.jnt_range[:N_ARM_JOINTS].T
        margin = self.arm_noise
        inside = (self.home_qpos - margin >= low) & (self.home_qpos + margin <= high)
        if not np.all(inside | ~limited):
            raise ValueError(f"home_qpos +- arm_noise must lie inside the joint limits {self.model.jnt_range[:6].tolist()}")

    def _cache_ids(self) -> None:
        """Look up the site and geom ids used every step once."""
        m = self.model
        self._fingertip_geoms = np.array(
            [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{HAND_PREFIX}finger_tip_{i + 1}") for i in range(N_HAND_JOINTS)]
        )
        self._floor_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self._table_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "table")

    # --- helpers for subclasses ----------------------------------------------------------------------------------
    @property
    def finger_centre(self) -> np.ndarray:
        """World position of the end-effector: the mean of the three fingertip (distal link) centres.

        It follows the fingers as they close; a grasped 5 cm box sits about 2-3 cm from it.
        """
        return self.data.geom_xpos[self._fingertip_geoms].mean(axis=0)

    def _home_arm_qpos(self) -> np.ndarray:
        """Home pose (6 arm joints) plus uniform noise, and open fingers."""
        noise = self.np_random.uniform(-self.arm_noise, self.arm_noise, N_ARM_JOINTS) if self.arm_noise > 0 else 0.0
        return np.concatenate([self.home_qpos + noise, np.full(N_HAND_JOINTS, FINGER_OPEN)])

    def geom_touches(self, geom_id: int, others: Sequence[int] | None = None) -> bool:
        """Whether ``geom_id`` is in an active contact (with any geom, or only with ``others``)."""
        n = self.data.ncon
        if n == 0:
            return False
        pairs = self.data.contact.geom[:n]
        hit = (pairs[:, 0] == geom_id) | (pairs[:, 1] == geom_id)
        if others is None:
            return bool(hit.any())
        partner = np.where(pairs[:, 0] == geom_id, pairs[:, 1], pairs[:, 0])
        return bool(np.isin(partner[hit], others).any())

    # --- stepping ------------------------------------------------------------------------------------------------
    def _validate_action(self, action: Any) -> np.ndarray:
        """Return the action as float64 clipped to [-1, 1]; raise ``ValueError`` on wrong shape or NaN/inf."""
        try:
            a = np.asarray(action, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise ValueError(f"action must be numeric with shape ({ACTION_DIM},), got {action!r}") from err
        if a.shape != (ACTION_DIM,):
            raise ValueError(f"action must have shape ({ACTION_DIM},), got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite (no NaN or inf), got {a}")
        return np.clip(a, -1.0, 1.0)

    def _instability_count(self) -> int:
        """Total count of MuJoCo's bad-state warnings (each one means MuJoCo reset the state)."""
        return int(sum(self.data.warning[w].number for w in _INSTABILITY_WARNINGS))

    def _physics_unstable(self) -> bool:
        """True if the state is non-finite or MuJoCo reported (and auto-reset) a blow-up during the last step."""
        count = self._instability_count()
        blew_up = count != self._warning_counts
        self._warning_counts = count
        return blew_up or not (np.isfinite(self.data.qpos).all() and np.isfinite(self.data.qvel).all())

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply the torque action for ``frame_skip`` physics steps and score the new state.

        :param action: 7 values in [-1, 1] (6 arm joints, fingers); values outside are clipped
        :return: observation, reward, terminated, truncated (always False: the TimeLimit wrapper truncates), info
        """
        ctrl = self._validate_action(action)
        self.data.ctrl[:] = ctrl
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        if self._physics_unstable():
            info = self._unstable_info()
            info["physics_unstable"] = True
            info["is_success"] = False
            return np.zeros(self.observation_space.shape), 0.0, True, False, info
        reward, terminated, info = self._evaluate()
        info["physics_unstable"] = False
        if self.render_mode == "human":
            self.render()
        return self._get_obs(), float(reward), bool(terminated), False, info

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the episode (see :meth:`reset_model` of the task for the randomization)."""
        obs, info = super().reset(seed=seed, options=options)
        self._warning_counts = self._instability_count()
        return obs, info

    def _set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Write qpos/qvel and recompute positions (without MujocoEnv.set_state's asserts)."""
        self.data.qpos[:] = qpos
        self.data.qvel[:] = qvel
        mujoco.mj_forward(self.model, self.data)

    def _evaluate(self) -> tuple[float, bool, dict[str, Any]]:
        """Reward, terminated and info (with ``is_success``) of the current state (override)."""
        raise NotImplementedError

    def _unstable_info(self) -> dict[str, Any]:
        """Info entries (the task metric) to report when the physics blew up (override if needed)."""
        return {}
