"""Catching: catch a ball thrown at the arm from a random position with a random velocity (Ghosh et al., 2018)."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np
from dnc_envs.jaco import (
    DEFAULT_FINGER_TORQUE,
    N_JACO_JOINTS,
    TABLE_EXTENT,
    TABLE_HEIGHT,
    JacoEnv,
    check_positive,
    check_range,
)

# Open hand at (0.4, 0, 0.45) with the fingers pointing at the thrower (+x), elbow raised.
CATCH_HOME_QPOS = (0.328, 3.109, 5.585, 0.108, 1.109, 0.316)
GRAVITY = 9.81
# A soft, non-bouncy ball (think foam or beanbag): overdamped contact (time constant 0.02 s, damping ratio 5)
# that takes priority over the hand's hard dm-control contacts. A hard ball bounced off the palm at a third
# of its speed, faster than any hand can close.
BALL_CONTACT = {"priority": 1, "solref": [0.02, 5.0]}


class CatchingEnv(JacoEnv):
    """Jaco catching task: reward 1 on every step the ball is in the air and within ``reach_distance`` of the hand.

    The ball starts at ``x = start_x`` with ``vx = speed_x`` (fixed); its start height and side offset and
    its vertical and sideways velocities are uniform in the given ranges. The default ranges send every ball
    through the plane ``x = 0.4`` within about 13 cm (side and height) of the home end-effector position,
    which the arm can cover in the ~0.37 s flight (checked in ``docs/environments_jaco.rst``).

    Observation (34): ``[0:9]`` arm and finger angles, ``[9:12]`` ball position, ``[12:16]`` ball quaternion,
    ``[16:25]`` arm and finger velocities, ``[25:28]`` ball linear velocity, ``[28:31]`` ball angular velocity,
    ``[31:34]`` end-effector position.

    :param start_x: x of the ball's start (m)
    :param speed_x: x velocity of the ball at the start (m/s, negative: towards the arm)
    :param start_y_range: (low, high) of the ball's start y (m)
    :param start_z_range: (low, high) of the ball's start z (m, table top = 0)
    :param vel_y_range: (low, high) of the ball's start y velocity (m/s)
    :param vel_z_range: (low, high) of the ball's start z velocity (m/s)
    :param ball_radius: radius of the ball (m)
    :param ball_mass: mass of the ball (kg)
    :param reach_distance: largest ball to end-effector distance that scores (m); the paper uses 8 cm
    :param arm_noise: half width of the uniform noise on the arm's home joint angles (rad)
    :param finger_torque: torque per finger hinge at finger action 1 (N m)
    :param gravity_compensation: cancel gravity on the arm and hand, as the Jaco's torque mode does
    :param render_mode: ``None``, ``"human"``, ``"rgb_array"`` or ``"depth_array"``
    :param width: rendered image width (pixels)
    :param height: rendered image height (pixels)
    """

    # 50 Hz control: timestep 0.005 s x frame_skip 4 (see the docs for why catching is faster).
    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 50}
    # Observation indices of the ball's start y, z and its start y, z velocities (the randomized values).
    context_features: tuple[int, ...] = (10, 11, 26, 27)
    context_grid: tuple[tuple[int, float], tuple[int, float]] = ((10, 0.0), (11, 0.57))

    def __init__(
        self,
        start_x: float = 3.0,
        speed_x: float = -7.0,
        start_y_range: tuple[float, float] = (-0.075, 0.075),
        start_z_range: tuple[float, float] = (0.495, 0.645),
        vel_y_range: tuple[float, float] = (-0.15, 0.15),
        vel_z_range: tuple[float, float] = (1.35, 1.65),
        ball_radius: float = 0.04,
        ball_mass: float = 0.1,
        reach_distance: float = 0.08,
        arm_noise: float = 0.01,
        finger_torque: float = DEFAULT_FINGER_TORQUE,
        gravity_compensation: bool = True,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
    ) -> None:
        check_positive(ball_radius=ball_radius, ball_mass=ball_mass, reach_distance=reach_distance)
        if not (np.isfinite(start_x) and np.isfinite(speed_x) and speed_x < 0 and start_x > 0):
            raise ValueError(f"start_x must be > 0 and speed_x < 0 (thrown towards the arm), got {start_x!r}, {speed_x!r}")
        ranges = {"start_y_range": start_y_range, "start_z_range": start_z_range, "vel_y_range": vel_y_range,
                  "vel_z_range": vel_z_range}
        for name, (low, high) in ranges.items():
            check_range(name, low, high)
        self.start_x = float(start_x)
        self.speed_x = float(speed_x)
        # order: start y, start z, velocity y, velocity z (as in context_features)
        self.start_low = np.array([start_y_range[0], start_z_range[0], vel_y_range[0], vel_z_range[0]], dtype=np.float64)
        self.start_high = np.array([start_y_range[1], start_z_range[1], vel_y_range[1], vel_z_range[1]], dtype=np.float64)
        self.ball_radius = float(ball_radius)
        self.ball_mass = float(ball_mass)
        self.reach_distance = float(reach_distance)
        centre = (self.start_low + self.start_high) / 2
        self.context_grid = ((10, float(centre[0])), (11, float(centre[1])))
        kwargs = dict(start_x=start_x, speed_x=speed_x, start_y_range=tuple(start_y_range),
                      start_z_range=tuple(start_z_range), vel_y_range=tuple(vel_y_range), vel_z_range=tuple(vel_z_range),
                      ball_radius=ball_radius, ball_mass=ball_mass, reach_distance=reach_distance, arm_noise=arm_noise,
                      finger_torque=finger_torque, gravity_compensation=gravity_compensation,
                      render_mode=render_mode, width=width, height=height)
        super().__init__(
            obs_dim=34, timestep=0.005, frame_skip=4, home_qpos=CATCH_HOME_QPOS, arm_noise=arm_noise,
            finger_torque=finger_torque, gravity_compensation=gravity_compensation,
            model_key=(self.ball_radius, self.ball_mass), render_mode=render_mode, width=width, height=height,
            default_camera_config={"distance": 2.6, "azimuth": 100.0, "elevation": -12.0, "lookat": np.array([1.3, 0.0, 0.3])},
            ezpickle_kwargs=kwargs,
        )
        m = self.model
        joint = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "ball")
        self._ball_qpos, self._ball_dof = m.jnt_qposadr[joint], m.jnt_dofadr[joint]

    def _add_objects(self, spec: mujoco.MjSpec) -> None:
        """Add the free ball (after the arm, so its 7 qpos follow the 9 Jaco joints)."""
        body = spec.worldbody.add_body(name="ball", pos=[self.start_x, 0.0, 0.5])
        body.add_freejoint(name="ball")
        body.add_geom(name="ball", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[self.ball_radius, 0, 0],
                      mass=self.ball_mass, rgba=[0.95, 0.8, 0.1, 1.0], condim=4, **BALL_CONTACT)

    @property
    def ball_position(self) -> np.ndarray:
        """Current ball centre (view into qpos)."""
        return self.data.qpos[self._ball_qpos:self._ball_qpos + 3]

    def crossing_point(self, plane_x: float = 0.4) -> np.ndarray:
        """(y, z) where the ball's free flight from its current state crosses the plane ``x = plane_x``.

        :param plane_x: x of the plane (m)
        :return: the crossing (y, z), ignoring contacts and air drag
        """
        pos = self.ball_position
        vel = self.data.qvel[self._ball_dof:self._ball_dof + 3]
        t = (plane_x - pos[0]) / vel[0]
        return np.array([pos[1] + vel[1] * t, pos[2] + vel[2] * t - 0.5 * GRAVITY * t * t])

    def reset_model(self) -> np.ndarray:
        """Arm at home with small noise; ball launched with a uniform start height/offset and velocity."""
        qpos = self.init_qpos.copy()
        qpos[:N_JACO_JOINTS] = self._home_arm_qpos()
        y, z, vy, vz = self.np_random.uniform(self.start_low, self.start_high)
        qpos[self._ball_qpos:self._ball_qpos + 7] = [self.start_x, y, z, 1.0, 0.0, 0.0, 0.0]
        qvel = np.zeros(self.model.nv)
        qvel[self._ball_dof:self._ball_dof + 3] = [self.speed_x, vy, vz]
        self._set_state(qpos, qvel)
        return self._get_obs()

    def _get_obs(self) -> np.ndarray:
        return np.concatenate([self.data.qpos, self.data.qvel, self.finger_centre])

    def _ball_in_air(self) -> bool:
        """Ball clear of the table top (over the table) or of the floor (elsewhere) by more than 1 cm."""
        x, y, z = self.ball_position
        x0, x1, y0, y1 = TABLE_EXTENT
        ground = 0.0 if (x0 <= x <= x1 and y0 <= y <= y1) else -TABLE_HEIGHT
        return bool(z - self.ball_radius > ground + 0.01)

    def _evaluate(self) -> tuple[float, bool, dict[str, Any]]:
        distance = float(np.linalg.norm(self.ball_position - self.finger_centre))
        in_air = self._ball_in_air()
        caught = in_air and distance <= self.reach_distance
        return float(caught), False, {"is_success": caught, "ball_in_air": in_air, "distance_to_hand": distance}

    def _get_reset_info(self) -> dict[str, Any]:
        distance = float(np.linalg.norm(self.ball_position - self.finger_centre))
        return {"is_success": False, "ball_in_air": True, "distance_to_hand": distance}

    def _unstable_info(self) -> dict[str, Any]:
        return {"ball_in_air": False, "distance_to_hand": float("inf")}
