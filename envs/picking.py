"""Picking: lift a box placed at a random spot on the table (Ghosh et al., ICLR 2018, Appendix B)."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from dnc_envs.jaco import DEFAULT_FINGER_TORQUE, N_JACO_JOINTS, JacoEnv, check_positive

# Elbow-up pose with the open hand pointing down, grip site 20 cm above the centre of the box square.
PICK_HOME_QPOS = (3.020, 3.853, 1.680, -0.309, 1.135, 0.924)


class PickingEnv(JacoEnv):
    """Jaco picking task: reward 1 on every step the box is lifted and within ``reach_distance`` of the hand.

    Observation (34): ``[0:9]`` arm joints 1-6 and fingers 1-3 angles, ``[9:12]`` box position,
    ``[12:16]`` box quaternion, ``[16:25]`` arm and finger joint velocities, ``[25:28]`` box linear velocity,
    ``[28:31]`` box angular velocity, ``[31:34]`` end-effector (grip site) position. See
    ``docs/environments_jaco.rst``.

    :param box_size: edge length of the cubic box (m)
    :param box_mass: mass of the box (kg)
    :param box_centre: (x, y) centre of the square the box is placed in (m, world frame)
    :param box_range: side length of that square (m); the paper uses 30 cm
    :param lift_margin: height above its resting height the box must be raised to count as "in the air" (m)
    :param reach_distance: largest box to end-effector distance that scores (m); the paper uses 8 cm
    :param arm_noise: half width of the uniform noise on the arm's home joint angles (rad)
    :param finger_torque: torque per finger hinge at finger action 1 (N m)
    :param gravity_compensation: cancel gravity on the arm and hand, as the Jaco's torque mode does
    :param render_mode: ``None``, ``"human"``, ``"rgb_array"`` or ``"depth_array"``
    :param width: rendered image width (pixels)
    :param height: rendered image height (pixels)
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 20}
    # Observation indices of the box x, y (the randomized initial-state values) and the 2x2 grid splits.
    context_features: tuple[int, ...] = (9, 10)
    context_grid: tuple[tuple[int, float], tuple[int, float]] = ((9, 0.5), (10, 0.0))

    def __init__(
        self,
        box_size: float = 0.05,
        box_mass: float = 0.1,
        box_centre: tuple[float, float] = (0.5, 0.0),
        box_range: float = 0.3,
        lift_margin: float = 0.03,
        reach_distance: float = 0.08,
        arm_noise: float = 0.01,
        finger_torque: float = DEFAULT_FINGER_TORQUE,
        gravity_compensation: bool = True,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
    ) -> None:
        check_positive(box_size=box_size, box_mass=box_mass, box_range=box_range, lift_margin=lift_margin,
                       reach_distance=reach_distance)
        centre = np.asarray(box_centre, dtype=np.float64)
        if centre.shape != (2,) or not np.all(np.isfinite(centre)):
            raise ValueError(f"box_centre must be two finite numbers (x, y), got {box_centre!r}")
        self.box_size = float(box_size)
        self.box_mass = float(box_mass)
        self.box_low = centre - box_range / 2
        self.box_high = centre + box_range / 2
        self.lift_margin = float(lift_margin)
        self.reach_distance = float(reach_distance)
        self.context_grid = ((9, float(centre[0])), (10, float(centre[1])))
        kwargs = dict(box_size=box_size, box_mass=box_mass, box_centre=tuple(box_centre), box_range=box_range,
                      lift_margin=lift_margin, reach_distance=reach_distance, arm_noise=arm_noise,
                      finger_torque=finger_torque, gravity_compensation=gravity_compensation,
                      render_mode=render_mode, width=width, height=height)
        super().__init__(
            obs_dim=34, timestep=0.01, frame_skip=5, home_qpos=PICK_HOME_QPOS, arm_noise=arm_noise,
            finger_torque=finger_torque, gravity_compensation=gravity_compensation,
            model_key=(self.box_size, self.box_mass), render_mode=render_mode, width=width, height=height,
            default_camera_config={"distance": 1.8, "azimuth": 140.0, "elevation": -30.0, "lookat": np.array([0.4, 0.0, 0.1])},
            ezpickle_kwargs=kwargs,
        )
        self._box_qpos = self.model.jnt_qposadr[mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, "box")]

    def _add_objects(self, spec: mujoco.MjSpec) -> None:
        """Add the free box (after the arm, so its 7 qpos follow the 9 Jaco joints)."""
        body = spec.worldbody.add_body(name="box", pos=[0.5, 0.0, self.box_size / 2])
        body.add_freejoint(name="box")
        half = self.box_size / 2
        body.add_geom(name="box", type=mujoco.mjtGeom.mjGEOM_BOX, size=[half, half, half], mass=self.box_mass,
                      rgba=[0.85, 0.2, 0.2, 1.0], condim=4)

    @property
    def rest_height(self) -> float:
        """Height of the box centre when it rests on the table."""
        return self.box_size / 2

    @property
    def box_position(self) -> np.ndarray:
        """Current box centre (view into qpos)."""
        return self.data.qpos[self._box_qpos:self._box_qpos + 3]

    def reset_model(self) -> np.ndarray:
        """Home pose with small joint noise; box upright at a uniform spot of the square, resting on the table."""
        qpos = self.init_qpos.copy()
        qpos[:N_JACO_JOINTS] = self._home_arm_qpos()
        xy = self.np_random.uniform(self.box_low, self.box_high)
        qpos[self._box_qpos:self._box_qpos + 7] = [xy[0], xy[1], self.rest_height, 1.0, 0.0, 0.0, 0.0]
        self._set_state(qpos, np.zeros(self.model.nv))
        return self._get_obs()

    def _get_obs(self) -> np.ndarray:
        return np.concatenate([self.data.qpos, self.data.qvel, self.finger_centre])

    def _scores(self) -> tuple[bool, bool, float]:
        """(lifted, near the hand, box to end-effector distance) for the current state."""
        box = self.box_position
        distance = float(np.linalg.norm(box - self.finger_centre))
        lifted = bool(box[2] > self.rest_height + self.lift_margin)
        return lifted, distance <= self.reach_distance, distance

    def _evaluate(self) -> tuple[float, bool, dict[str, Any]]:
        lifted, near, distance = self._scores()
        held = lifted and near
        info = {"is_success": held, "box_lifted": lifted, "distance_to_hand": distance}
        return float(held), False, info

    def _get_reset_info(self) -> dict[str, Any]:
        lifted, near, distance = self._scores()
        return {"is_success": False, "box_lifted": lifted, "distance_to_hand": distance}

    def _unstable_info(self) -> dict[str, Any]:
        return {"box_lifted": False, "distance_to_hand": float("inf")}
