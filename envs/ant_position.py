"""AntPosition: the ant walks to a goal drawn on a 5 m circle (Ghosh et al., ICLR 2018), as the authors ran it.

The physics, observation, reward, termination and reset follow the authors' released ``dnc/envs/ant.py``
and ``dnc/envs/assets/ant.xml`` (rllab's ant plus a free ``goal`` body). The model is built at run time
from Gymnasium's installed ``ant.xml`` with ``MjSpec``: the two robots are the same, and the edits below
turn Gymnasium's file into the authors' model (time step, contact softness, goal body, initial pose).
See ``docs/environments_locomotion.rst`` for the formulas and every difference from the paper.

The task is defined once, over a batch of simulations, by :class:`AntPositionTask` (reset sampling,
observation, reward, termination, info), from plain functions of state arrays (:func:`ant_observation`,
:func:`ant_reward_terms`, :func:`ant_terminated`). :class:`AntPositionEnv` is one slot of it on its own
``MjData``; ``dnc_envs.make_batched_vec_env("AntPosition-v0", n)`` runs ``n`` slots on MuJoCo's batch.
"""

from __future__ import annotations

import inspect
from typing import Any

import mujoco
import numpy as np
from gymnasium import utils
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.spaces import Box

from .simulation import Readout, Simulation
from .task import EVERY, Columns, Records, Slots, Task, TaskEnv, repeat_rows, uniform, unknown_observations
from .validation import check_horizon, check_interval, check_scalar, render_kwargs

#: Gymnasium's ant model, edited in :meth:`AntPositionEnv._initialize_simulation`
ANT_XML = "ant.xml"
#: the authors' ``option``: 0.02 s RK4 steps (Gymnasium's file says 0.01 s), two per env step
TIMESTEP = 0.02
FRAME_SKIP = 2
#: the authors' default contact impedance (dmin, dmax, width); Gymnasium's file keeps MuJoCo's default
SOLIMP = (0.8, 0.8, 0.01)
#: initial free-joint pose of the goal body: x, y are replaced by the goal; the quaternion (1, 1, 0, 0),
#: unnormalised as the authors wrote it, turns the pole about x so that it stands upright
GOAL_INIT_QPOS = (0.0, 0.0, 0.15, 1.0, 1.0, 0.0, 0.0)
#: the authors zero these velocities after the reset noise (ankle_2, hip_3, ankle_3: a quirk, kept)
ZEROED_QVEL = slice(9, 12)
#: the contact sensor counting torso-floor contacts
TORSO_FLOOR_SENSOR = "torso_floor_contact"

# Observation layout (148 entries); the class docstring lists every entry.
_N_QPOS, _N_QVEL, _N_BODIES = 22, 20, 15
_CONTACT_START = _N_QPOS + _N_QVEL  # 42
_XMAT_START = _CONTACT_START + 6 * _N_BODIES  # 132
_GOAL_START = _XMAT_START + 9  # 141
_COM_START = _GOAL_START + 2  # 143
_OBS_SIZE = _COM_START + 3 + 2  # 148
_GOAL_QPOS_XY = slice(15, 17)  # goal body's free-joint x, y

# A fixed, slightly tilted top-down view of the whole goal circle; pass default_camera_config to change it.
ANT_POSITION_CAMERA_CONFIG: dict[str, Any] = {
    "distance": 16.0,
    "elevation": -60.0,
    "azimuth": 90.0,
    "lookat": np.array([0.0, 0.0, 0.0]),
}

# Gymnasium Ant-v5 arguments users may carry over, and why this task refuses them.
_ANT_V5_HINTS = {
    "healthy_reward": "the authors' reward has no alive bonus",
    "forward_reward_weight": "the reward pays closeness to the goal, not forward speed",
    "terminate_when_unhealthy": "the authors always end the episode when the ant falls",
    "contact_force_range": "contact forces are clipped to [-1, 1] as in the authors' code",
    "xml_file": "the model is Gymnasium's ant.xml edited into the authors' model",
    "frame_skip": "the control step is the authors' 2 x 0.02 s",
    "main_body": "the task follows the torso subtree",
    "include_cfrc_ext_in_observation": "the observation is the authors' 148 entries",
    "exclude_current_positions_from_observation": "the observation is the authors' 148 entries",
}


def ant_observation(
    qpos: np.ndarray, qvel: np.ndarray, cfrc_ext: np.ndarray, torso_xmat: np.ndarray, ant_com: np.ndarray, goal: np.ndarray
) -> np.ndarray:
    """
    The authors' 148-entry observation from state arrays (any leading batch axes).

    :param qpos: joint positions, ant then goal body (..., 22)
    :param qvel: joint velocities, ant then goal body (..., 20)
    :param cfrc_ext: external contact wrench of every body, world first (..., 15, 6)
    :param torso_xmat: torso orientation matrix, row-major (..., 9) or (..., 3, 3)
    :param ant_com: centre of mass of the torso's subtree, i.e. of the whole ant (..., 3)
    :param goal: goal position x, y (..., 2)
    :return: the observation (..., 148)
    """
    batch = qpos.shape[:-1]
    contact = clipped_contact(cfrc_ext).reshape(*batch, -1)
    return np.concatenate(
        (qpos, qvel, contact, np.reshape(torso_xmat, (*batch, 9)), goal, ant_com, ant_com[..., :2] - goal), axis=-1
    )


def ant_reward_terms(
    ant_com: np.ndarray,
    goal: np.ndarray,
    action: np.ndarray,
    cfrc_ext: np.ndarray,
    goal_radius: float,
    ctrl_cost_weight: float,
    contact_cost_weight: float,
) -> dict[str, np.ndarray]:
    """
    The authors' reward terms from state arrays (any leading batch axes); the reward is their sum.

    :param ant_com: centre of mass of the whole ant (..., 3)
    :param goal: goal position x, y (..., 2)
    :param action: the action clipped to [-1, 1] (..., 8)
    :param cfrc_ext: external contact wrench of every body (..., 15, 6)
    :param goal_radius: distance normaliser (the authors divide by the circle's radius, 5 m)
    :param ctrl_cost_weight: weight of ``sum(a^2)``
    :param contact_cost_weight: weight of ``sum(clip(cfrc_ext, -1, 1)^2)``
    :return: ``reward_distance`` = 1 - d / goal_radius, ``reward_ctrl`` and ``reward_contact`` (both <= 0)
    """
    distance = planar_distance(ant_com, goal)
    contact = clipped_contact(cfrc_ext)
    return {
        "reward_distance": 1.0 - distance / goal_radius,
        "reward_ctrl": -ctrl_cost_weight * np.square(action).sum(axis=-1),
        "reward_contact": -contact_cost_weight * np.square(contact).sum(axis=(-2, -1)),
    }


def clipped_contact(cfrc_ext: np.ndarray) -> np.ndarray:
    """The authors' ``clip(cfrc_ext, -1, 1)`` (as two bounds: ``np.clip`` costs more per call)."""
    return np.minimum(np.maximum(cfrc_ext, -1.0), 1.0)


def planar_distance(ant_com: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Planar distance from the ant's centre of mass (..., 3) to the goal (..., 2), as ``np.linalg.norm`` computes it."""
    return np.sqrt(np.square(ant_com[..., :2] - goal).sum(axis=-1))


def ant_terminated(
    qpos: np.ndarray, qvel: np.ndarray, torso_on_floor: np.ndarray | bool, healthy_z_range: tuple[float, float]
) -> np.ndarray:
    """
    The authors' end of episode (any leading batch axes).

    :param qpos: joint positions (..., 22); ``qpos[..., 2]`` is the torso height
    :param qvel: joint velocities (..., 20)
    :param torso_on_floor: whether the torso geom is in contact with the floor (...)
    :param healthy_z_range: allowed torso height, bounds included (the authors' [0.2, 1.0] m)
    :return: True where the state is non-finite, the torso touches the floor or its height leaves the range
    """
    z = qpos[..., 2]
    finite = np.isfinite(qpos).all(axis=-1) & np.isfinite(qvel).all(axis=-1)
    return ~finite | np.asarray(torso_on_floor) | (z < healthy_z_range[0]) | (z > healthy_z_range[1])


class AntPositionTask(Task):
    """
    AntPosition over a batch of slots (see :class:`AntPositionEnv` for the task and its observation).

    The model's sensors give what the authors read from the contact list and ``cfrc_ext``: a contact sensor
    counts the torso-floor contacts, and the torso's linear-acceleration sensor makes ``mj_forward`` run
    ``mj_rnePostConstraint``, which computes ``cfrc_ext`` (MuJoCo computes it only on request).

    :param model: the compiled model (:meth:`AntPositionEnv._initialize_simulation`)
    :param n: number of slots
    :param goal_radius: radius of the goal circle and distance normaliser (m)
    :param success_distance: success while the centre of mass is closer to the goal than this (m)
    :param ctrl_cost_weight: weight of ``sum(a^2)``
    :param contact_cost_weight: weight of ``sum(clip(cfrc_ext, -1, 1)^2)``
    :param healthy_z_range: allowed torso height, bounds included (m)
    :param reset_noise_scale: half-width of the uniform noise on the initial velocities
    """

    # rllab ends each step with model.forward(): positions, contacts and forces describe the new state
    readout = Readout(frame_skip=FRAME_SKIP, forward=True, fields=("cfrc_ext", "xmat", "subtree_com", "sensordata"))
    obs_size = _OBS_SIZE
    episode_attributes = ("goal",)

    def __init__(
        self,
        model: mujoco.MjModel,
        n: int,
        goal_radius: float,
        success_distance: float,
        ctrl_cost_weight: float,
        contact_cost_weight: float,
        healthy_z_range: tuple[float, float],
        reset_noise_scale: float,
    ) -> None:
        super().__init__(model, n)
        self._goal_radius = goal_radius
        self._success_distance = success_distance
        self._ctrl_cost_weight = ctrl_cost_weight
        self._contact_cost_weight = contact_cost_weight
        self._healthy_z_range = healthy_z_range
        self._reset_noise_scale = reset_noise_scale
        # the authors' initial pose: the model's numeric "init_qpos" (ant standing, goal body upright)
        self._init_qpos = model.numeric("init_qpos").data.copy()
        #: body id of the torso (its subtree is the whole ant); the env reads it from here
        self.torso_body = model.body("torso").id
        self._floor_contact = int(model.sensor(TORSO_FLOOR_SENSOR).adr[0])
        self._goals = np.tile([goal_radius, 0.0], (n, 1))
        self.start_draws = 1 + self.nv  # the goal's angle, then the velocity noise

    def goal(self, slot: int) -> np.ndarray:
        """Goal position (x, y) of a slot's episode in metres (a copy)."""
        return self._goals[slot].copy()

    def start_states_from(self, slots: np.ndarray, draws: np.ndarray, sim: Simulation) -> tuple[np.ndarray, np.ndarray]:
        """The authors' reset: fixed pose, goal on the circle written into the goal body, small velocity noise."""
        goals = self._goals_from(draws)
        self._goals[slots] = goals
        qpos = repeat_rows(self._init_qpos, len(slots))
        qpos[:, _GOAL_QPOS_XY] = goals
        noise = self._reset_noise_scale
        qvel = uniform(draws[:, 1:], -noise, noise)
        qvel[:, ZEROED_QVEL] = 0.0
        return qpos, qvel

    def preview(self, draws: np.ndarray) -> np.ndarray:
        preview = unknown_observations(len(draws), self.obs_size)
        preview[:, _GOAL_START : _GOAL_START + 2] = self._goals_from(draws)
        return preview

    def _goals_from(self, draws: np.ndarray) -> np.ndarray:
        """The goal on the circle of each row of random numbers (the angle is its first)."""
        angle = uniform(draws[:, 0], 0.0, 2.0 * np.pi)
        return self._goal_radius * np.column_stack((np.cos(angle), np.sin(angle)))

    def observe(self, slots: Slots, sim: Simulation) -> np.ndarray:
        return ant_observation(
            sim.qpos[slots], sim.qvel[slots], sim.field("cfrc_ext")[slots], sim.field("xmat")[slots, self.torso_body],
            sim.field("subtree_com")[slots, self.torso_body], self._goals[slots],
        )

    def state_info(self, slots: Slots, sim: Simulation) -> Columns:
        distance = planar_distance(sim.field("subtree_com")[slots, self.torso_body], self._goals[slots])
        return {
            "goal": self._goals[slots].copy(),
            "distance_to_goal": distance,
            "normalized_distance": distance / self._goal_radius,
            "is_success": distance < self._success_distance,
        }

    def _get_rew(self, sim: Simulation, ctrl: np.ndarray) -> tuple[np.ndarray, Columns]:
        """
        :param sim: the simulation after the step
        :param ctrl: the actions clipped to the bounds (n, 8)
        :return: the rewards and their terms
        """
        reward_info = ant_reward_terms(
            sim.field("subtree_com")[:, self.torso_body], self._goals, ctrl, sim.field("cfrc_ext"), self._goal_radius,
            self._ctrl_cost_weight, self._contact_cost_weight,
        )
        return sum(reward_info.values()), reward_info

    def score_step(
        self, sim: Simulation, records: Records, ctrl: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, Columns]:
        reward, reward_info = self._get_rew(sim, ctrl)
        torso_on_floor = sim.field("sensordata")[:, self._floor_contact] > 0
        terminated = ant_terminated(sim.qpos, sim.qvel, torso_on_floor, self._healthy_z_range)
        return self.observe(EVERY, sim), reward, terminated, {**self.state_info(EVERY, sim), **reward_info}


class AntPositionEnv(TaskEnv, MujocoEnv, utils.EzPickle):
    """
    Ant position task: reach a goal placed uniformly at random on a 5 m circle around the start.

    Reward per step (the authors' ``ant.py``): ``1 - d / goal_radius - ctrl_cost_weight * sum(a^2) -
    contact_cost_weight * sum(clip(cfrc_ext, -1, 1)^2)``, with ``d`` the planar distance from the ant's
    centre of mass to the goal, ``a`` the action clipped to [-1, 1] and ``cfrc_ext`` the contact wrench of
    all 15 bodies (world, the ant's 13, the goal body). The episode ends when the state is non-finite, the
    torso touches the floor or the torso height leaves ``healthy_z_range``.

    Observation (148 entries, float64):

    ========  ===========================================================================================
    index     content
    ========  ===========================================================================================
    0-2       torso position x, y, z (m)
    3-6       torso orientation quaternion (w, x, y, z)
    7-14      hip_1, ankle_1, hip_2, ankle_2, hip_3, ankle_3, hip_4, ankle_4 angles (rad)
    15-21     goal body position x, y, z (m) and quaternion (its free joint)
    22-27     torso linear (world frame, m/s) and angular (body frame, rad/s) velocity
    28-35     joint velocities, same order as 7-14 (rad/s)
    36-41     goal body linear and angular velocity
    42-131    ``cfrc_ext`` of the 15 bodies (world, torso, the 12 leg bodies, goal), 6 each (torque,
              force), clipped to [-1, 1]
    132-140   torso orientation matrix (row-major)
    141-142   goal x, y (m) - ``context_features``
    143-145   centre of mass of the ant (the torso's subtree; rllab's ``get_body_com("torso")``) (m)
    146-147   ant centre of mass x, y minus goal x, y (m)
    ========  ===========================================================================================

    :param goal_radius: radius of the goal circle and normaliser of the distance term (m, > 0)
    :param success_distance: ``info["is_success"]`` is True while the ant's centre of mass is closer to the
        goal than this (m, > 0); read at the last step, "ended within 0.5 m"
    :param ctrl_cost_weight: weight of ``sum(a^2)`` (the authors' 0.5 * 1e-2)
    :param contact_cost_weight: weight of ``sum(clip(cfrc_ext, -1, 1)^2)`` (the authors' 0.5 * 1e-3)
    :param healthy_z_range: allowed torso height, bounds included (m)
    :param reset_noise_scale: half-width of the uniform noise on the initial velocities (the authors' 0.005)
    :param default_camera_config: MuJoCo free-camera settings for rendering
    :param horizon: None (default): episodes end by the task's own rule or are truncated by the time limit
        (``max_episode_steps``), which SB3 bootstraps; an integer: the task also ends every episode after
        that many steps as a termination (``terminated=True``), which SB3 does not bootstrap (rllab's horizon)
    :param kwargs: rendering options of Gymnasium's ``MujocoEnv`` (``render_mode``, ``width``, ``height``,
        ``camera_id``, ``camera_name``, ``max_geom``, ``visual_options``); anything else raises ``ValueError``
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array", "rgbd_tuple"], "render_fps": 25}
    #: observation indices of the goal, the only randomised part of the initial state besides the
    #: authors' small velocity noise
    context_features: tuple[int, ...] = (_GOAL_START, _GOAL_START + 1)
    #: manual 2x2 partition: goal x at 0 and goal y at 0, i.e. the four quadrants
    context_grid: tuple[tuple[int, float], tuple[int, float]] = ((_GOAL_START, 0.0), (_GOAL_START + 1, 0.0))

    def __init__(
        self,
        goal_radius: float = 5.0,
        success_distance: float = 0.5,
        ctrl_cost_weight: float = 0.5e-2,
        contact_cost_weight: float = 0.5e-3,
        healthy_z_range: tuple[float, float] = (0.2, 1.0),
        reset_noise_scale: float = 0.005,
        default_camera_config: dict[str, Any] | None = None,
        horizon: int | None = None,
        **kwargs: Any,
    ) -> None:
        own_args = [name for name in inspect.signature(AntPositionEnv.__init__).parameters if name not in ("self", "kwargs")]
        render_options = render_kwargs(type(self).__name__, kwargs, own_args, _ANT_V5_HINTS)
        self._goal_radius = check_scalar("goal_radius", goal_radius, strict=True, unit="m")
        self._success_distance = check_scalar("success_distance", success_distance, strict=True, unit="m")
        self._ctrl_cost_weight = check_scalar("ctrl_cost_weight", ctrl_cost_weight)
        self._contact_cost_weight = check_scalar("contact_cost_weight", contact_cost_weight)
        self._healthy_z_range = check_interval("healthy_z_range", healthy_z_range)
        self._reset_noise_scale = check_scalar("reset_noise_scale", reset_noise_scale)
        self.horizon = check_horizon(horizon)
        utils.EzPickle.__init__(
            self,
            goal_radius=goal_radius,
            success_distance=success_distance,
            ctrl_cost_weight=ctrl_cost_weight,
            contact_cost_weight=contact_cost_weight,
            healthy_z_range=healthy_z_range,
            reset_noise_scale=reset_noise_scale,
            default_camera_config=default_camera_config,
            horizon=horizon,
            **kwargs,
        )
        camera = ANT_POSITION_CAMERA_CONFIG if default_camera_config is None else default_camera_config
        observation_space = Box(low=-np.inf, high=np.inf, shape=(_OBS_SIZE,), dtype=np.float64)
        MujocoEnv.__init__(
            self, ANT_XML, FRAME_SKIP, observation_space, default_camera_config=camera, **render_options
        )
        # the authors' initial pose: the model's numeric "init_qpos" (ant standing, goal body upright)
        self.init_qpos = self.model.numeric("init_qpos").data.copy()
        self._init_task()

    def make_task(self, n: int) -> AntPositionTask:
        """The task with this env's arguments, for ``n`` slots."""
        return AntPositionTask(
            self.model, n, self._goal_radius, self._success_distance, self._ctrl_cost_weight,
            self._contact_cost_weight, self._healthy_z_range, self._reset_noise_scale,
        )

    # ----------------------------------------------------------------------------------------- model
    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """Compile Gymnasium's ant edited into the authors' model (called by ``MujocoEnv.__init__``)."""
        spec = mujoco.MjSpec.from_file(self.fullpath)
        spec.option.timestep = TIMESTEP
        goal = spec.worldbody.add_body(name="goal", pos=[0.4, 0.1, 0.04])
        goal.add_freejoint(name="goal_root")
        # contype 1 / conaffinity 2 collide with the floor (conaffinity 1) but not with the ant (conaffinity 0)
        parts = {"contype": 1, "conaffinity": 2, "mass": 0.2}
        # a 1 m box, invisible, that keeps the marker standing on the floor
        goal.add_geom(name="goal_box", type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.5, 0.5, 0.5], rgba=[0.5, 0.6, 0.8, 0], **parts)
        goal.add_geom(name="goal_pole", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.08, 0, 0],
                      fromto=[0, -0.3, 0, 0, 1.3, 0], rgba=[1, 1, 1, 1], **parts)
        goal.add_geom(name="goal_flag", type=mujoco.mjtGeom.mjGEOM_BOX, pos=[0.4, 0.95, 0], size=[0.4, 0.25, 0.05],
                      rgba=[0, 1, 0, 1], **parts)
        # "found": the number of torso-floor contacts (within the margin, as MuJoCo lists contacts)
        spec.add_sensor(name=TORSO_FLOOR_SENSOR, type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_GEOM,
                        objname="torso_geom", reftype=mujoco.mjtObj.mjOBJ_GEOM, refname="floor", intprm=[1, 0, 1])
        # an acceleration sensor makes mj_forward run mj_rnePostConstraint, which computes cfrc_ext
        spec.add_sensor(name="torso_linacc", type=mujoco.mjtSensor.mjSENS_FRAMELINACC, objtype=mujoco.mjtObj.mjOBJ_BODY,
                        objname="torso")
        for geom in spec.geoms:
            geom.solimp[:3] = SOLIMP
        init = spec.numerics[0]
        assert init.name == "init_qpos"
        init.data = list(init.data) + list(GOAL_INIT_QPOS)
        init.size = len(init.data)
        model = spec.compile()
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

    # ------------------------------------------------------------------------------------- properties
    @property
    def goal(self) -> np.ndarray:
        """Goal position (x, y) in metres for the current episode (a copy)."""
        return self._task.goal(0)

    def distance_to_goal(self) -> float:
        """Planar distance from the ant's centre of mass to the goal in metres."""
        return float(np.linalg.norm(self.data.subtree_com[self._task.torso_body, :2] - self._task.goal(0)))

    def torso_on_floor(self) -> bool:
        """Whether the torso geom touches the floor (within the contact margin) in MuJoCo's last contact detection."""
        return bool(self.data.sensor(TORSO_FLOOR_SENSOR).data[0] > 0)
