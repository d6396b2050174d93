"""Catching: catch a ball thrown at the arm from a random height and side offset, as the authors ran it
(``dnc/envs/catch.py``)."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from .jaco import JacoEnv, JacoTask, distance, uniform_square
from .jaco_model import add_free_body, add_jaco, add_motors, new_scene
from .simulation import Readout, Simulation
from .task import EVERY, Columns, Records, Slots, repeat_rows
from .validation import check_point, check_scalar

#: the authors' ``catch.xml`` motors: joint 1, joints 2-6, finger tendon (Picking's, with twice the grip)
CATCHING_GEARS = (5.0, 10.0, 10.0, 10.0, 10.0, 10.0, 20.0)
#: two physics steps of 0.01 s per control step: 50 Hz
FRAME_SKIP = 2
BALL_RADIUS = 0.04
#: the authors' ball is almost massless (2.7e-9 kg)
BALL_DENSITY = 1e-5
#: the model's ``init_qpos`` numeric: the ball's free joint (position, unit quaternion) comes first, then the
#: arm (shoulder at -1.5, joint 4 at 1.5, joint 5 at -2.8 rad) and the fingers
CATCHING_INIT_QPOS = (3.0, 0.1, 1.0, 0.707, 0.0, 0.0, 0.707, 0.0, -1.5, 0.0, 1.5, -2.8, 0.0, 0.0, 0.0, 0.0)
#: the authors' reset adds 1 to qpos[6] (the ball quaternion's z, leaving it unnormalised until the first
#: step) and 1.5 to qpos[10] (joint 4, to 3.0 rad, outside its +-0.698 range: the limit swings it back)
RESET_INCREMENTS = {6: 1.0, 10: 1.5}
BALL_VELOCITY = (-7.0, 0.0, 0.0)
#: the ball scores while within this distance of the finger centre (m) ...
CATCH_REACH = 0.15
#: ... and higher than this (m)
CATCH_MIN_HEIGHT = 0.05
#: the authors' "PercentOK": an episode caught the ball if it scored on more than this many steps
CAUGHT_STEPS = 5
_BALL_YZ = slice(1, 3)
_RESET_QPOS = np.array(CATCHING_INIT_QPOS)
_RESET_QPOS[list(RESET_INCREMENTS)] += list(RESET_INCREMENTS.values())
_BALL_LINEAR_QVEL = slice(0, 3)


def catching_reward(ball_pos: np.ndarray, fingers: np.ndarray) -> np.ndarray:
    """The authors' reward per control step (any leading batch axes).

    :param ball_pos: ball centre (..., 3)
    :param fingers: finger centre (..., 3)
    :return: 1 where the ball is within 0.15 m of the finger centre and above 0.05 m, else 0 (...)
    """
    near = distance(ball_pos, fingers) < CATCH_REACH
    return np.where(near & (ball_pos[..., 2] > CATCH_MIN_HEIGHT), 1.0, 0.0)


class CatchingTask(JacoTask):
    """
    Catching over a batch of slots (see :class:`CatchingEnv` for the task and its observation).

    :param model: the compiled model (:meth:`CatchingEnv._build_spec`)
    :param n: number of slots
    :param start_yz: centre of the ball's start (y, z) (m)
    :param start_noise: half-width of the square the start (y, z) is drawn from (m)
    """

    # both physics steps, then mj_forward (rllab's forward_dynamics): one reading of the new state
    readout = Readout(frame_skip=FRAME_SKIP, forward=True, fields=("subtree_com",))
    obs_size = 31
    episode_attributes = ("steps_in_hand",)

    def __init__(self, model: mujoco.MjModel, n: int, start_yz: np.ndarray, start_noise: float) -> None:
        super().__init__(model, n)
        self._start_yz, self._start_noise = start_yz, start_noise
        self.start_draws = 2  # the ball's start y, z
        self._steps_in_hand = np.zeros(n, dtype=np.int64)

    def steps_in_hand(self, slot: int) -> int:
        """Steps on which a slot's ball scored this episode."""
        return int(self._steps_in_hand[slot])

    def start_states_from(self, slots: np.ndarray, draws: np.ndarray, sim: Simulation) -> tuple[np.ndarray, np.ndarray]:
        """The authors' reset: ``init_qpos`` with their two increments, the ball launched from a random (y, z)."""
        return self._starts(draws)

    def preview(self, draws: np.ndarray) -> np.ndarray:
        return self._state_preview(*self._starts(draws))

    def _starts(self, draws: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        qpos = repeat_rows(_RESET_QPOS, len(draws))
        qpos[:, _BALL_YZ] = uniform_square(draws, self._start_yz, self._start_noise)
        qvel = np.zeros((len(draws), self.nv))
        qvel[:, _BALL_LINEAR_QVEL] = BALL_VELOCITY
        return qpos, qvel

    def begin(self, slots: Slots, sim: Simulation) -> None:
        super().begin(slots, sim)
        self._steps_in_hand[slots] = 0

    def observe(self, slots: Slots, sim: Simulation) -> np.ndarray:
        return np.concatenate([sim.qpos[slots], sim.qvel[slots]], axis=-1)

    def state_info(self, slots: Slots, sim: Simulation) -> Columns:
        steps = self._steps_in_hand[slots]
        return {**super().state_info(slots, sim), "steps_in_hand": steps.copy(), "is_success": steps > CAUGHT_STEPS}

    def _get_rew(self, sim: Simulation) -> tuple[np.ndarray, Columns]:
        """
        :param sim: the simulation after the step (forwarded)
        :return: the rewards and their terms
        """
        self._read_current(EVERY, sim)  # of the new state
        reward = catching_reward(self._reading_object, self._reading_fingers)
        self._steps_in_hand += reward.astype(np.int64)
        return reward, {"reward_catch": reward}

    def score_step(
        self, sim: Simulation, records: Records, ctrl: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, Columns]:
        reward, reward_info = self._get_rew(sim)
        terminated = np.zeros(self.n, dtype=bool)  # the episode never ends early
        return self.observe(EVERY, sim), reward, terminated, {**self.state_info(EVERY, sim), **reward_info}


class CatchingEnv(JacoEnv):
    """Jaco Catching: a ball flies at the arm at 7 m/s from 3 m away; keep it in the hand.

    Reward of a control step (2 physics steps of 0.01 s, 50 Hz): 1 if the ball is within 0.15 m of the
    finger centre and above 0.05 m, else 0; the episode never ends early. ``info["is_success"]``: the ball
    scored on more than 5 steps (the authors' "PercentOK"). The ball starts at x = 3 m with the velocity
    (-7, 0, 0) m/s and (y, z) uniform in (0.1, 1.7) +- 0.2 m.

    Observation (31 entries, float64; no finger centre, as in the authors' code):

    ========  ============================================================================================
    index     content
    ========  ============================================================================================
    0-2       ball position x, y, z (m); 1-2 are ``context_features``
    3-6       ball orientation quaternion (w, x, y, z); unnormalised at the reset, as the authors set it
    7-12      arm joint angles 1-6 (rad)
    13-15     finger joint angles 1-3 (rad)
    16-18     ball linear velocity (world frame, m/s)
    19-21     ball angular velocity (ball frame, rad/s)
    22-30     joint velocities, same order as 7-15 (rad/s)
    ========  ============================================================================================

    :param start_yz: centre of the ball's start (y, z) (m)
    :param start_noise: half-width of the square the start (y, z) is drawn from (m); the authors' 0.2
    :param render_mode: ``None``, ``"human"``, ``"rgb_array"`` or ``"depth_array"``
    :param width: rendered image width (pixels)
    :param height: rendered image height (pixels)
    :param default_camera_config: free-camera settings; ``None`` for a side view of the flight
    :param horizon: None (default): episodes end by the task's own rule or are truncated by the time limit
        (``max_episode_steps``), which SB3 bootstraps; an integer: the task also ends every episode after
        that many steps as a termination (``terminated=True``), which SB3 does not bootstrap (rllab's horizon)
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 50}
    #: observation indices of the ball's start y, z (the authors' context columns)
    context_features: tuple[int, ...] = (1, 2)
    #: manual 2 x 2 partition at the centre of the start square
    context_grid: tuple[tuple[int, float], tuple[int, float]] = ((1, 0.1), (2, 1.7))

    def __init__(
        self,
        start_yz: tuple[float, float] = (0.1, 1.7),
        start_noise: float = 0.2,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        default_camera_config: dict[str, Any] | None = None,
        horizon: int | None = None,
    ) -> None:
        self._start_yz = check_point("start_yz", start_yz)
        self._start_noise = check_scalar("start_noise", start_noise)
        self.context_grid = ((1, float(self._start_yz[0])), (2, float(self._start_yz[1])))
        camera = default_camera_config or {"distance": 3.6, "azimuth": 95.0, "elevation": -10.0,
                                           "lookat": np.array([1.4, 0.0, 0.8])}
        super().__init__(
            frame_skip=FRAME_SKIP, obs_size=CatchingTask.obs_size, render_mode=render_mode,
            width=width, height=height, default_camera_config=camera,
            ezpickle_kwargs=dict(start_yz=start_yz, start_noise=start_noise, render_mode=render_mode, width=width,
                                 height=height, default_camera_config=default_camera_config, horizon=horizon),
            horizon=horizon,
        )
        self.init_qpos = np.array(CATCHING_INIT_QPOS)

    def make_task(self, n: int) -> CatchingTask:
        """The task with this env's arguments, for ``n`` slots."""
        return CatchingTask(self.model, n, self._start_yz, self._start_noise)

    def _build_spec(self) -> mujoco.MjSpec:
        spec = new_scene("catching")
        # the ball first: its free joint leads qpos and qvel, as in the authors' catch.xml
        add_free_body(spec, "object", (3.0, 0.0, 1.0), type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[BALL_RADIUS, 0.0, 0.0],
                      density=BALL_DENSITY, rgba=[0.95, 0.8, 0.1, 1.0])
        add_jaco(spec)
        add_motors(spec, CATCHING_GEARS)
        return spec
