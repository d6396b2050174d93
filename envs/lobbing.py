"""Lobbing: throw a box held in the hand onto a random target out of reach (Ghosh et al., ICLR 2018)."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from dnc_envs.jaco import DEFAULT_FINGER_TORQUE, N_ARM_JOINTS, N_JACO_JOINTS, TABLE_HEIGHT, JacoEnv, check_positive
from dnc_envs.picking import PICK_HOME_QPOS

# Settled grasp states (qpos) keyed by model key: computed once per process, shared by all instances.
_GRASP_CACHE: dict[tuple, np.ndarray] = {}


class LobbingEnv(JacoEnv):
    """Jaco lobbing task: the episode ends when the thrown box lands; reward ``t_air + 40 max(0, 1 - d')``.

    The box starts grasped in the closed hand above the table. It counts as *thrown* once it touches
    nothing and is more than ``release_distance`` from the end-effector; it *lands* on the first later step
    on which it touches anything. ``d'`` is the horizontal landing distance to the target divided by the
    horizontal box-to-target distance at reset; ``t_air`` is the time (s) from the box's last contact to
    the landing.

    Observation (40): ``[0:9]`` arm and finger angles, ``[9:12]`` box position, ``[12:16]`` box quaternion,
    ``[16:18]`` target (x, y), ``[18:27]`` arm and finger velocities, ``[27:30]`` box linear velocity,
    ``[30:33]`` box angular velocity, ``[33:36]`` end-effector position, ``[36:38]`` target minus box (x, y),
    ``[38]`` time since the box's last contact (s), ``[39]`` thrown flag (0 or 1).

    :param target_centre: (x, y) centre of the target square on the floor (m, world frame)
    :param target_range: side length of the target square (m); the paper uses 1 m
    :param success_distance: largest normalized landing distance ``d'`` that counts as a success
    :param release_distance: box to end-effector distance beyond which a free box counts as thrown (m)
    :param box_size: edge length of the cubic box (m)
    :param box_mass: mass of the box (kg)
    :param finger_torque: torque per finger hinge at finger action 1 (N m)
    :param gravity_compensation: cancel gravity on the arm and hand, as the Jaco's torque mode does
    :param render_mode: ``None``, ``"human"``, ``"rgb_array"`` or ``"depth_array"``
    :param width: rendered image width (pixels)
    :param height: rendered image height (pixels)
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 20}
    context_features: tuple[int, ...] = (16, 17)
    context_grid: tuple[tuple[int, float], tuple[int, float]] = ((16, 1.5), (17, 0.0))
    TARGET_XY = slice(16, 18)

    def __init__(
        self,
        target_centre: tuple[float, float] = (1.5, 0.0),
        target_range: float = 1.0,
        success_distance: float = 0.1,
        release_distance: float = 0.1,
        box_size: float = 0.05,
        box_mass: float = 0.1,
        finger_torque: float = DEFAULT_FINGER_TORQUE,
        gravity_compensation: bool = True,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
    ) -> None:
        check_positive(target_range=target_range, success_distance=success_distance,
                       release_distance=release_distance, box_size=box_size, box_mass=box_mass)
        centre = np.asarray(target_centre, dtype=np.float64)
        if centre.shape != (2,) or not np.all(np.isfinite(centre)):
            raise ValueError(f"target_centre must be two finite numbers (x, y), got {target_centre!r}")
        self.target_low = centre - target_range / 2
        self.target_high = centre + target_range / 2
        self.success_distance = float(success_distance)
        self.release_distance = float(release_distance)
        self.box_size = float(box_size)
        self.box_mass = float(box_mass)
        self.context_grid = ((16, float(centre[0])), (17, float(centre[1])))
        self.target = centre.copy()
        self._reset_flight(initial_distance=1.0)
        kwargs = dict(target_centre=tuple(target_centre), target_range=target_range, success_distance=success_distance,
                      release_distance=release_distance, box_size=box_size, box_mass=box_mass,
                      finger_torque=finger_torque, gravity_compensation=gravity_compensation,
                      render_mode=render_mode, width=width, height=height)
        super().__init__(
            obs_dim=40, timestep=0.01, frame_skip=5, home_qpos=PICK_HOME_QPOS, arm_noise=0.0,
            finger_torque=finger_torque, gravity_compensation=gravity_compensation,
            model_key=(self.box_size, self.box_mass), render_mode=render_mode, width=width, height=height,
            default_camera_config={"distance": 3.2, "azimuth": 135.0, "elevation": -25.0, "lookat": np.array([0.9, 0.0, 0.0])},
            ezpickle_kwargs=kwargs,
        )
        m = self.model
        self._box_qpos = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "box")]
        self._box_dof = m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "box")]
        self._box_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "box")
        self._target_site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "target")
        self._grasp_qpos = self._grasp_state()

    # --- model and grasp ------------------------------------------------------------------------------------------
    def _add_objects(self, spec: mujoco.MjSpec) -> None:
        """Add the free box and a visual-only target disc on the floor."""
        body = spec.worldbody.add_body(name="box", pos=[0.5, 0.0, self.box_size / 2])
        body.add_freejoint(name="box")
        half = self.box_size / 2
        body.add_geom(name="box", type=mujoco.mjtGeom.mjGEOM_BOX, size=[half, half, half], mass=self.box_mass,
                      rgba=[0.85, 0.2, 0.2, 1.0], condim=4)
        spec.worldbody.add_site(name="target", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.1, 0.002, 0.0],
                                pos=[1.5, 0.0, -TABLE_HEIGHT + 0.002], rgba=[0.1, 0.8, 0.2, 0.8], group=0)

    def _grasp_state(self) -> np.ndarray:
        """qpos of the arm at home holding the box in its closed fingers (simulated once, then cached).

        The arm is pinned at home and the box pinned between the open fingers while they close for 0.6 s;
        then the box is released and the grasp settles for 0.6 s.
        """
        key = self._model_key
        if key not in _GRASP_CACHE:
            m, d = self.model, self.data
            mujoco.mj_resetData(m, d)
            d.qpos[:N_JACO_JOINTS] = self._home_arm_qpos()
            mujoco.mj_forward(m, d)
            # the hand's grip site (between the knuckles) is where the closing fingers wedge the box stably
            box = self.data.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "hand_gripsite")].copy()
            b, v = self._box_qpos, self._box_dof
            d.qpos[b:b + 7] = [*box, 1.0, 0.0, 0.0, 0.0]
            d.ctrl[:] = 0.0
            d.ctrl[-1] = 1.0
            n_pin, n_free = int(0.6 / m.opt.timestep), int(0.6 / m.opt.timestep)
            for i in range(n_pin + n_free):
                d.qpos[:N_ARM_JOINTS] = self.home_qpos
                d.qvel[:N_ARM_JOINTS] = 0.0
                if i < n_pin:
                    d.qpos[b:b + 7] = [*box, 1.0, 0.0, 0.0, 0.0]
                    d.qvel[v:v + 6] = 0.0
                mujoco.mj_step(m, d)
            _GRASP_CACHE[key] = d.qpos.copy()
            mujoco.mj_resetData(m, d)
        return _GRASP_CACHE[key].copy()

    # --- episode --------------------------------------------------------------------------------------------------
    def _reset_flight(self, initial_distance: float) -> None:
        """Clear the throw bookkeeping."""
        self._initial_distance = initial_distance
        self._since_contact = 0.0
        self._thrown = False

    @property
    def box_position(self) -> np.ndarray:
        """Current box centre (view into qpos)."""
        return self.data.qpos[self._box_qpos:self._box_qpos + 3]

    def horizontal_distance(self) -> float:
        """Horizontal distance from the box to the target (m)."""
        return float(np.hypot(*(self.target - self.box_position[:2])))

    def reset_model(self) -> np.ndarray:
        """Box grasped at home (deterministic); target uniform in the square on the floor."""
        self.target = self.np_random.uniform(self.target_low, self.target_high)
        self.model.site_pos[self._target_site, :2] = self.target
        self._set_state(self._grasp_qpos.copy(), np.zeros(self.model.nv))
        self._reset_flight(initial_distance=self.horizontal_distance())
        return self._get_obs()

    def _get_obs(self) -> np.ndarray:
        d = self.data
        to_target = self.target - self.box_position[:2]
        extra = [self._since_contact, float(self._thrown)]
        return np.concatenate([d.qpos, self.target, d.qvel, self.finger_centre, to_target, extra])

    def _evaluate(self) -> tuple[float, bool, dict[str, Any]]:
        touching = self.geom_touches(self._box_geom)
        landed = self._thrown and touching
        # Count this step's flight time before deciding; a landing step still had the box airborne most of it.
        self._since_contact = self._since_contact + self.dt if (landed or not touching) else 0.0
        if not touching and not self._thrown:
            self._thrown = bool(np.linalg.norm(self.box_position - self.finger_centre) > self.release_distance)
        distance = self.horizontal_distance()
        normalized = distance / self._initial_distance
        reward = 0.0
        if landed:
            reward = self._since_contact + 40.0 * max(0.0, 1.0 - normalized)
        info = {
            "is_success": bool(landed and normalized <= self.success_distance),
            "distance_to_target": distance,
            "normalized_distance": normalized,
            "thrown": self._thrown,
            "landed": landed,
            "t_air": self._since_contact,
        }
        return reward, landed, info

    def _get_reset_info(self) -> dict[str, Any]:
        return {"is_success": False, "distance_to_target": self.horizontal_distance(), "normalized_distance": 1.0,
                "thrown": False, "landed": False, "t_air": 0.0}

    def _unstable_info(self) -> dict[str, Any]:
        return {"distance_to_target": self._initial_distance, "normalized_distance": 1.0, "thrown": self._thrown,
                "landed": False, "t_air": 0.0}

