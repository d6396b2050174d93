"""Picking: lift a box from a random spot on the ground, as the authors ran it (``dnc/envs/picker.py``)."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from .jaco import BOX_START_HEIGHT, HoldingTask, JacoEnv, add_box, box_start_states, uniform_square
from .jaco_model import TIMESTEP, add_jaco, add_motors, new_scene
from .simulation import Readout, Simulation
from .task import EVERY, Columns, Records, Slots
from .validation import check_point, check_scalar

#: the authors' ``picker.xml`` motors: joint 1, joints 2-6, finger tendon
PICKING_GEARS = (5.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0)
FRAME_SKIP = 5
#: the authors' "PctPicked": an episode picked the box if it was held for more than this (s)
PICKED_TIME = 0.3


def picking_terminated(step_reward: np.ndarray | float, held_substeps: np.ndarray | int) -> np.ndarray:
    """The authors' end of a Picking episode: a step without reward after the box had been held (dropped).

    :param step_reward: reward of the control step (...)
    :param held_substeps: physics steps with the box held so far, this step included (...)
    """
    return (np.asarray(step_reward) == 0.0) & (np.asarray(held_substeps) > 0)


class PickingTask(HoldingTask):
    """
    Picking over a batch of slots (see :class:`PickingEnv` for the task and its observation).

    :param model: the compiled model (:meth:`PickingEnv._build_spec`)
    :param n: number of slots
    :param box_centre: (x, y) centre of the square the box starts in (m)
    :param box_noise: half-width of that square (m)
    """

    readout = Readout(frame_skip=FRAME_SKIP, fields=("subtree_com",), substep_fields=("subtree_com",))
    obs_size = 34

    def __init__(self, model: mujoco.MjModel, n: int, box_centre: np.ndarray, box_noise: float) -> None:
        super().__init__(model, n)
        self._box_centre, self._box_noise = box_centre, box_noise
        self.start_draws = 2 + self.nv  # the box's x, y, then the velocity noise

    def start_states_from(self, slots: np.ndarray, draws: np.ndarray, sim: Simulation) -> tuple[np.ndarray, np.ndarray]:
        """The authors' reset: initial pose with the shoulder at -1 rad, velocity noise, box at a random spot."""
        return self._starts(draws)

    def preview(self, draws: np.ndarray) -> np.ndarray:
        return self._state_preview(*self._starts(draws))

    def _starts(self, draws: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        box = np.empty((len(draws), 3))
        box[:, :2] = uniform_square(draws[:, :2], self._box_centre, self._box_noise)
        box[:, 2] = BOX_START_HEIGHT
        return box_start_states(self._init_qpos, self._init_qvel, box, draws[:, 2:])

    def observe(self, slots: Slots, sim: Simulation) -> np.ndarray:
        return np.concatenate([sim.qpos[slots], sim.qvel[slots], self._reading_fingers[slots]], axis=-1)

    def state_info(self, slots: Slots, sim: Simulation) -> Columns:
        time_in_hand = self._held_substeps[slots] * TIMESTEP
        return {**super().state_info(slots, sim), "time_in_hand": time_in_hand, "is_success": time_in_hand > PICKED_TIME}

    def _get_rew(self, records: Records) -> tuple[np.ndarray, Columns]:
        """
        :param records: the step's substep records
        :return: the rewards (the holding reward summed over the physics steps) and their terms
        """
        hold, _ = self._hold(records)
        return hold, {"reward_hold": hold}

    def score_step(
        self, sim: Simulation, records: Records, ctrl: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, Columns]:
        reward, reward_info = self._get_rew(records)
        terminated = picking_terminated(reward, self._held_substeps)
        return self.observe(EVERY, sim), reward, terminated, {**self.state_info(EVERY, sim), **reward_info}


class PickingEnv(JacoEnv):
    """Jaco Picking: grasp an 8 cm box placed at random on the ground and hold it as high as possible.

    Reward of a control step (5 physics steps of 0.01 s): the sum over its physics steps ``k`` of the box
    height ``z_k`` where the box is held, i.e. ``z_k >= 0.08`` m, ``|box_k - fingers_k| < 0.1`` m and
    ``x_k > 0.2`` m, and 0 otherwise (``fingers`` is the finger centre). The episode ends on the first step
    without reward after the box had been held. ``info["is_success"]``: the box has been held for more than
    0.3 s (the authors' "PctPicked"). The arm starts with the shoulder at -1 rad and joint 5 at its
    reference angle -2.8 rad, outside its range, so the limit swings the wrist back at once.

    Observation (34 entries, float64):

    ========  ============================================================================================
    index     content
    ========  ============================================================================================
    0-5       arm joint angles 1-6 (rad)
    6-8       finger joint angles 1-3 (rad)
    9-11      box position x, y, z (m); 9-10 are ``context_features``
    12-15     box orientation quaternion (w, x, y, z)
    16-24     joint velocities, same order as 0-8 (rad/s)
    25-27     box linear velocity (world frame, m/s)
    28-30     box angular velocity (box frame, rad/s)
    31-33     finger centre: mean of the three finger links' centres of mass (m), as MuJoCo computed it at
              the start of the last physics step (the authors' reading)
    ========  ============================================================================================

    :param box_centre: (x, y) centre of the square the box starts in (m)
    :param box_noise: half-width of that square (m); the authors' 0.1, a 20 cm square
    :param render_mode: ``None``, ``"human"``, ``"rgb_array"`` or ``"depth_array"``
    :param width: rendered image width (pixels)
    :param height: rendered image height (pixels)
    :param default_camera_config: free-camera settings; ``None`` for a view of arm and box square
    :param horizon: None (default): episodes end by the task's own rule or are truncated by the time limit
        (``max_episode_steps``), which SB3 bootstraps; an integer: the task also ends every episode after
        that many steps as a termination (``terminated=True``), which SB3 does not bootstrap (rllab's horizon)
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 20}
    #: observation indices of the box's start x, y (the authors cluster on the box position; z is constant)
    context_features: tuple[int, ...] = (9, 10)
    #: manual 2 x 2 partition at the centre of the box square
    context_grid: tuple[tuple[int, float], tuple[int, float]] = ((9, 0.6), (10, 0.2))

    def __init__(
        self,
        box_centre: tuple[float, float] = (0.6, 0.2),
        box_noise: float = 0.1,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        default_camera_config: dict[str, Any] | None = None,
        horizon: int | None = None,
    ) -> None:
        self._box_centre = check_point("box_centre", box_centre)
        self._box_noise = check_scalar("box_noise", box_noise)
        self.context_grid = ((9, float(self._box_centre[0])), (10, float(self._box_centre[1])))
        camera = default_camera_config or {"distance": 1.7, "azimuth": 135.0, "elevation": -25.0,
                                           "lookat": np.array([0.35, 0.1, 0.25])}
        super().__init__(
            frame_skip=FRAME_SKIP, obs_size=PickingTask.obs_size, render_mode=render_mode,
            width=width, height=height, default_camera_config=camera,
            ezpickle_kwargs=dict(box_centre=box_centre, box_noise=box_noise, render_mode=render_mode, width=width,
                                 height=height, default_camera_config=default_camera_config, horizon=horizon),
            horizon=horizon,
        )

    def make_task(self, n: int) -> PickingTask:
        """The task with this env's arguments, for ``n`` slots."""
        return PickingTask(self.model, n, self._box_centre, self._box_noise)

    def _build_spec(self) -> mujoco.MjSpec:
        spec = new_scene("picking")
        add_jaco(spec)
        add_box(spec)
        add_motors(spec, PICKING_GEARS)
        return spec

    @property
    def time_in_hand(self) -> float:
        """Time the box has been held this episode (s)."""
        return self._task.time_in_hand(0)
