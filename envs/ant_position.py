"""AntPosition: Gymnasium's Ant walks to a goal drawn on a circle (Ghosh et al., ICLR 2018, App. B).

The model is Gymnasium's own ``ant.xml`` (loaded from the installed package at run time) plus one
visual-only goal marker site, so the physics and step cost equal ``Ant-v5``'s. See
``docs/environments_locomotion.rst`` for the observation layout and the reward definition.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from gymnasium import utils
from gymnasium.envs.mujoco.ant_v5 import AntEnv
from gymnasium.spaces import Box

from .validation import ActionChecker, InstabilityMonitor

# A fixed top-down-ish view of the whole goal circle; pass default_camera_config to change it.
ANT_POSITION_CAMERA_CONFIG: dict[str, Any] = {
    "distance": 16.0,
    "elevation": -60.0,
    "azimuth": 90.0,
    "lookat": np.array([0.0, 0.0, 0.0]),
}

# Ant-v5 with x, y kept: qpos 15 + qvel 14 + clipped cfrc_ext of 13 bodies x 6 = 107 entries.
_ANT_OBS_SIZE = 107
_GOAL_SLICE = slice(107, 109)  # goal x, y (world frame, metres)
_GOAL_REL_SLICE = slice(109, 111)  # goal minus torso x, y (world frame, metres)
_NORM_DIST_INDEX = 111  # d' = distance / initial distance


class AntPositionEnv(AntEnv):
    """
    Ant position task: reach a goal placed uniformly at random on a circle around the start.

    Reward per step: ``1 - d' - ctrl_cost_weight * ||a||_2 - contact_cost_weight * ||c||_2`` with
    ``d'`` the torso-goal distance divided by its value right after reset, ``a`` the action clipped to
    the bounds and ``c`` the Ant-v5 contact-force vector (``cfrc_ext`` of the 13 non-world bodies,
    clipped to ``contact_force_range``). The episode ends when the torso leaves Ant-v5's healthy
    height range or the physics goes unstable.

    :param goal_radius: radius of the goal circle in metres (must be > 0)
    :param success_distance: distance to the goal in metres below which ``info["is_success"]`` is True
    :param ctrl_cost_weight: weight of the action norm in the reward
    :param contact_cost_weight: weight of the contact-force norm in the reward
    :param default_camera_config: MuJoCo free-camera settings for rendering
    :param kwargs: further keyword arguments of Gymnasium's ``AntEnv`` (e.g. ``render_mode``,
        ``reset_noise_scale``, ``healthy_z_range``, ``width``, ``height``)
    """

    #: observation indices of the goal position, the only randomised part of the initial state
    #: besides Ant-v5's small reset noise
    context_features: tuple[int, ...] = (_GOAL_SLICE.start, _GOAL_SLICE.start + 1)
    #: manual 2x2 partition: goal x at 0 and goal y at 0, i.e. the four quadrants
    context_grid: tuple[tuple[int, float], tuple[int, float]] = ((_GOAL_SLICE.start, 0.0), (_GOAL_SLICE.start + 1, 0.0))

    def __init__(
        self,
        goal_radius: float = 5.0,
        success_distance: float = 0.5,
        ctrl_cost_weight: float = 0.01,
        contact_cost_weight: float = 1e-3,
        default_camera_config: dict[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        if not np.isfinite(goal_radius) or goal_radius <= 0:
            raise ValueError(f"goal_radius must be a positive number of metres, got {goal_radius}.")
        if not np.isfinite(success_distance) or success_distance <= 0:
            raise ValueError(f"success_distance must be a positive number of metres, got {success_distance}.")
        for name in ("exclude_current_positions_from_observation", "include_cfrc_ext_in_observation"):
            if name in kwargs:
                raise ValueError(f"{name} is fixed by AntPositionEnv and cannot be passed.")
        self._goal_radius = float(goal_radius)
        self._success_distance = float(success_distance)
        # Set before AntEnv.__init__, which compiles the model through _initialize_simulation.
        self._goal = np.array([self._goal_radius, 0.0])
        self._initial_distance = self._goal_radius
        camera = ANT_POSITION_CAMERA_CONFIG if default_camera_config is None else default_camera_config
        super().__init__(
            ctrl_cost_weight=ctrl_cost_weight,
            contact_cost_weight=contact_cost_weight,
            default_camera_config=camera,
            # the ant must know where it is to reach an absolute goal
            exclude_current_positions_from_observation=False,
            include_cfrc_ext_in_observation=True,
            **kwargs,
        )
        # Re-record the constructor arguments for pickling/copying (AntEnv recorded its own).
        utils.EzPickle.__init__(
            self,
            goal_radius=goal_radius,
            success_distance=success_distance,
            ctrl_cost_weight=ctrl_cost_weight,
            contact_cost_weight=contact_cost_weight,
            default_camera_config=default_camera_config,
            **kwargs,
        )
        assert self.data.qpos.size + self.data.qvel.size + self.data.cfrc_ext[1:].size == _ANT_OBS_SIZE
        self.observation_space = Box(low=-np.inf, high=np.inf, shape=(_NORM_DIST_INDEX + 1,), dtype=np.float64)
        self.observation_structure = {**self.observation_structure, "goal": 2, "goal_relative": 2, "normalized_distance": 1}
        self._goal_site = self.model.site("goal").id
        self._monitor = InstabilityMonitor(self.data)
        self._check_action = ActionChecker(self.action_space)
        self._last_obs = np.zeros(self.observation_space.shape)
        self._last_info: dict[str, Any] = {}

    # ----------------------------------------------------------------------------------------- model
    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """Compile Gymnasium's ant model with an added goal marker (a site: no collisions, no cost)."""
        spec = mujoco.MjSpec.from_file(self.fullpath)
        spec.worldbody.add_site(
            name="goal",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[self._success_distance, 0.01, 0],
            pos=[self._goal[0], self._goal[1], 0.01],
            rgba=[0.9, 0.1, 0.1, 0.8],
        )
        model = spec.compile()
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

    # ------------------------------------------------------------------------------------- properties
    @property
    def goal(self) -> np.ndarray:
        """Goal position (x, y) in metres for the current episode (a copy)."""
        return self._goal.copy()

    @property
    def initial_distance(self) -> float:
        """Torso-to-goal distance right after the last reset, the normaliser of ``d'``."""
        return self._initial_distance

    def distance_to_goal(self) -> float:
        """Planar distance from the torso to the goal in metres."""
        return float(np.linalg.norm(self.data.qpos[:2] - self._goal))

    # ------------------------------------------------------------------------------------ observation
    def _get_obs(self) -> np.ndarray:
        ant_obs = super()._get_obs()  # qpos, qvel, clipped cfrc_ext[1:]
        goal_rel = self._goal - self.data.qpos[:2]
        norm_dist = np.linalg.norm(goal_rel) / self._initial_distance
        return np.concatenate((ant_obs, self._goal, goal_rel, (norm_dist,)))

    # ----------------------------------------------------------------------------------------- reward
    def _reward_terms(self, action: np.ndarray, distance: float) -> dict[str, float]:
        """Paper reward terms (App. B); ``action`` is already clipped."""
        contact = self.contact_forces[1:].ravel()
        return {
            "reward_distance": 1.0 - distance / self._initial_distance,
            "reward_ctrl": -self._ctrl_cost_weight * float(np.linalg.norm(action)),
            "reward_contact": -self._contact_cost_weight * float(np.linalg.norm(contact)),
        }

    # ------------------------------------------------------------------------------------------- step
    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """
        Advance the simulation by one control step (``frame_skip`` physics steps).

        :param action: 8 torques in [-1, 1]; wrong shape or non-finite entries raise ``ValueError``
        :return: observation, reward, terminated, truncated (always False: ``TimeLimit`` truncates), info
        """
        ctrl = self._check_action(action)
        self._step_mujoco_simulation(ctrl, self.frame_skip)
        if self._monitor.check():
            return self._last_obs.copy(), 0.0, True, False, self._unstable_info()
        distance = self.distance_to_goal()
        terms = self._reward_terms(ctrl, distance)
        obs = self._get_obs()
        self._last_obs = obs
        terminated = self._terminate_when_unhealthy and not self.is_healthy
        info = {**self._state_info(distance), **terms, "physics_unstable": False}
        self._last_info = info
        if self.render_mode == "human":
            self.render()
        return obs, float(sum(terms.values())), bool(terminated), False, info

    def _state_info(self, distance: float) -> dict[str, Any]:
        return {
            "x_position": float(self.data.qpos[0]),
            "y_position": float(self.data.qpos[1]),
            "goal": self._goal.copy(),
            "distance_to_goal": distance,
            "normalized_distance": distance / self._initial_distance,
            "is_success": bool(distance < self._success_distance),
        }

    def _unstable_info(self) -> dict[str, Any]:
        # The state is meaningless after a blow-up: repeat the last finite figures and flag the failure.
        return {**self._last_info, "is_success": False, "physics_unstable": True}

    # ------------------------------------------------------------------------------------------ reset
    def reset_model(self) -> np.ndarray:
        """Draw a goal on the circle, then apply Ant-v5's reset noise to the robot."""
        angle = self.np_random.uniform(0.0, 2.0 * np.pi)
        self._goal = self._goal_radius * np.array([np.cos(angle), np.sin(angle)])
        self.model.site_pos[self._goal_site, :2] = self._goal
        super().reset_model()  # noise + set_state (mj_forward)
        # guard the normaliser against a goal drawn (almost) under the torso for tiny radii
        self._initial_distance = max(self.distance_to_goal(), 1e-6)
        self._monitor.reset()
        self._last_obs = self._get_obs()
        return self._last_obs.copy()

    def _get_reset_info(self) -> dict[str, Any]:
        self._last_info = {**self._state_info(self._initial_distance), "physics_unstable": False}
        return dict(self._last_info)
