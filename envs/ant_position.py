"""AntPosition: the ant walks to a goal drawn on a 5 m circle (Ghosh et al., ICLR 2018), as the authors ran it.

The physics, observation, reward, termination and reset follow the authors' released ``dnc/envs/ant.py``
and ``dnc/envs/assets/ant.xml`` (rllab's ant plus a free ``goal`` body). The model is built at run time
from Gymnasium's installed ``ant.xml`` with ``MjSpec``: the two robots are the same, and the edits below
turn Gymnasium's file into the authors' model (time step, contact softness, goal body, initial pose).
See ``docs/environments_locomotion.rst`` for the formulas and every difference from the paper.

Observation, reward and termination are plain functions of state arrays (:func:`ant_observation`,
:func:`ant_reward_terms`, :func:`ant_terminated`) that broadcast over leading batch axes; the environment
feeds them from its ``MjData``.
"""

from __future__ import annotations

import inspect
from typing import Any

import mujoco
import numpy as np
from gymnasium import utils
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.spaces import Box

from .validation import ActionChecker, InstabilityMonitor, check_interval, check_scalar, render_kwargs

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
    contact = np.clip(cfrc_ext, -1.0, 1.0).reshape(*batch, -1)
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
    distance = np.linalg.norm(ant_com[..., :2] - goal, axis=-1)
    contact = np.clip(cfrc_ext, -1.0, 1.0)
    return {
        "reward_distance": 1.0 - distance / goal_radius,
        "reward_ctrl": -ctrl_cost_weight * np.sum(np.square(action), axis=-1),
        "reward_contact": -contact_cost_weight * np.sum(np.square(contact), axis=(-2, -1)),
    }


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


def pair_in_contact(contact_geoms: np.ndarray, geom_a: int, geom_b: int) -> bool:
    """
    Whether MuJoCo's contact list holds a contact between two geoms (within their margin, as MuJoCo lists it).

    :param contact_geoms: ``data.contact.geom``, one (geom1, geom2) row per contact
    :param geom_a: one geom id
    :param geom_b: the other geom id
    """
    g1, g2 = contact_geoms[:, 0], contact_geoms[:, 1]
    return bool(np.any(((g1 == geom_a) & (g2 == geom_b)) | ((g1 == geom_b) & (g2 == geom_a))))


class AntPositionEnv(MujocoEnv, utils.EzPickle):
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
        utils.EzPickle.__init__(
            self,
            goal_radius=goal_radius,
            success_distance=success_distance,
            ctrl_cost_weight=ctrl_cost_weight,
            contact_cost_weight=contact_cost_weight,
            healthy_z_range=healthy_z_range,
            reset_noise_scale=reset_noise_scale,
            default_camera_config=default_camera_config,
            **kwargs,
        )
        camera = ANT_POSITION_CAMERA_CONFIG if default_camera_config is None else default_camera_config
        observation_space = Box(low=-np.inf, high=np.inf, shape=(_OBS_SIZE,), dtype=np.float64)
        MujocoEnv.__init__(
            self, ANT_XML, FRAME_SKIP, observation_space, default_camera_config=camera, **render_options
        )
        self.observation_structure = {
            "qpos": _N_QPOS, "qvel": _N_QVEL, "cfrc_ext": 6 * _N_BODIES, "torso_xmat": 9, "goal": 2, "ant_com": 3,
            "com_minus_goal": 2,
        }
        # the authors' initial pose: the model's numeric "init_qpos" (ant standing, goal body upright)
        self.init_qpos = self.model.numeric("init_qpos").data.copy()
        self._torso = self.model.body("torso").id
        self._torso_geom = self.model.geom("torso_geom").id
        self._floor_geom = self.model.geom("floor").id
        self._goal = np.array([self._goal_radius, 0.0])
        self._monitor = InstabilityMonitor(self.data)
        self._check_action = ActionChecker(self.action_space)
        self._last_obs = np.zeros(_OBS_SIZE)
        self._last_info: dict[str, Any] = {}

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

    def _step_mujoco_simulation(self, ctrl: np.ndarray, n_frames: int) -> None:
        self.data.ctrl[:] = ctrl
        mujoco.mj_step(self.model, self.data, nstep=n_frames)
        # rllab ends each step with model.forward(): positions, contacts and forces then describe the new
        # state (after mj_step alone they describe the state before the last substep)
        self._forward()

    def _forward(self) -> None:
        mujoco.mj_forward(self.model, self.data)
        mujoco.mj_rnePostConstraint(self.model, self.data)  # cfrc_ext is only computed on request

    # ------------------------------------------------------------------------------------- properties
    @property
    def goal(self) -> np.ndarray:
        """Goal position (x, y) in metres for the current episode (a copy)."""
        return self._goal.copy()

    def distance_to_goal(self) -> float:
        """Planar distance from the ant's centre of mass to the goal in metres."""
        return float(np.linalg.norm(self.data.subtree_com[self._torso, :2] - self._goal))

    def torso_on_floor(self) -> bool:
        """Whether the torso geom is in contact with the floor (within the contact margin)."""
        return pair_in_contact(self.data.contact.geom, self._torso_geom, self._floor_geom)

    # ------------------------------------------------------------------------------- obs / reward
    def _get_obs(self) -> np.ndarray:
        d = self.data
        return ant_observation(d.qpos, d.qvel, d.cfrc_ext, d.xmat[self._torso], d.subtree_com[self._torso], self._goal)

    def _get_rew(self, action: np.ndarray) -> tuple[float, dict[str, float]]:
        """
        :param action: the action clipped to the bounds
        :return: the reward and its terms
        """
        terms = ant_reward_terms(
            self.data.subtree_com[self._torso], self._goal, action, self.data.cfrc_ext, self._goal_radius,
            self._ctrl_cost_weight, self._contact_cost_weight,
        )
        reward_info = {key: float(value) for key, value in terms.items()}
        return sum(reward_info.values()), reward_info

    # ------------------------------------------------------------------------------------------- step
    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """
        Advance the simulation by one control step (two 0.02 s physics steps).

        :param action: 8 torques in [-1, 1] (clipped); wrong shape or non-finite entries raise ``ValueError``
        :return: observation, reward, terminated, truncated (always False: ``TimeLimit`` truncates), info
        """
        ctrl = self._check_action(action)
        self._step_mujoco_simulation(ctrl, self.frame_skip)
        if self._monitor.check():
            # the state is meaningless after a blow-up: repeat the last finite figures, flag the failure
            return self._last_obs.copy(), 0.0, True, False, {**self._last_info, "is_success": False, "physics_unstable": True}
        reward, reward_info = self._get_rew(ctrl)
        obs = self._get_obs()
        terminated = bool(ant_terminated(self.data.qpos, self.data.qvel, self.torso_on_floor(), self._healthy_z_range))
        info = {**self._state_info(), **reward_info, "physics_unstable": False}
        self._last_obs, self._last_info = obs, info
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, False, info

    def _state_info(self) -> dict[str, Any]:
        distance = self.distance_to_goal()
        return {
            "goal": self._goal.copy(),
            "distance_to_goal": distance,
            "normalized_distance": distance / self._goal_radius,
            "is_success": distance < self._success_distance,
        }

    # ------------------------------------------------------------------------------------------ reset
    def reset_model(self) -> np.ndarray:
        """The authors' reset: fixed pose, goal on the circle written into the goal body, small velocity noise."""
        angle = self.np_random.uniform(0.0, 2.0 * np.pi)
        self._goal = self._goal_radius * np.array([np.cos(angle), np.sin(angle)])
        qpos = self.init_qpos.copy()
        qpos[_GOAL_QPOS_XY] = self._goal
        noise = self._reset_noise_scale
        qvel = self.init_qvel + self.np_random.uniform(-noise, noise, size=self.model.nv)
        qvel[ZEROED_QVEL] = 0.0
        self.set_state(qpos, qvel)
        mujoco.mj_rnePostConstraint(self.model, self.data)  # set_state ran mj_forward
        self._monitor.reset()
        self._last_obs = self._get_obs()
        return self._last_obs.copy()

    def _get_reset_info(self) -> dict[str, Any]:
        self._last_info = {**self._state_info(), "physics_unstable": False}
        return dict(self._last_info)
