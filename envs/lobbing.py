"""Lobbing: pick a box up from the ground and throw it into a goal box out of reach, as the authors ran it
(``dnc/envs/lob.py``)."""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from .jaco import BOX_START_HEIGHT, HoldingTask, JacoEnv, add_box, box_start_states, uniform_square
from .jaco_model import TIMESTEP, add_geom, add_jaco, add_limited_joint, add_motors, new_scene
from .simulation import Readout, Simulation
from .task import EVERY, Columns, Records, Slots
from .validation import check_point, check_scalar

#: the authors' ``lob.xml`` motors (twice Picking's): joint 1, joints 2-6, finger tendon
LOBBING_GEARS = (10.0, 20.0, 20.0, 20.0, 20.0, 20.0, 20.0)
FRAME_SKIP = 5
#: the box starts on the ground here (the authors' fixed start)
BOX_START = (0.6, 0.2, BOX_START_HEIGHT)
#: the goal body's position before its slide joints move it by the episode's offset
GOAL_HOME = (1.5, -0.2, 0.0)
#: the landing pays LANDING_REWARD x (1 - min(1, d / d0)), or all of it within ON_TARGET (m, horizontal)
LANDING_REWARD = 40.0
ON_TARGET = 0.1
#: a landing counts only after the box was held for more than this many physics steps
MIN_HELD_SUBSTEPS = 10
#: geoms a landing box touches: the ground and the goal's four walls (not its floor plate)
LANDING_GEOMS = ("ground", "goal_wall1", "goal_wall2", "goal_wall3", "goal_wall4")
_GOAL_QPOS = slice(16, 18)  # goal_slidey, goal_slidex (the authors' joint order)

# The authors' goal box: (name, type, pos, size, conaffinity, mass or None for density 1000, rgba); contype 1.
_BOX, _CAPSULE, _SPHERE = mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_SPHERE
_WHITE = (1.0, 1.0, 1.0, 1.0)
_GOAL_GEOMS = (
    ("goal_bottom", _BOX, (0.0, 0.0, 0.005), (0.075, 0.075, 0.001), 1, 1000.0, (1.0, 1.0, 0.0, 1.0)),
    ("goal_wall1", _BOX, (0.0, 0.075, 0.054), (0.075, 0.001, 0.05), 0, 1000.0, _WHITE),
    ("goal_wall2", _BOX, (0.0, -0.075, 0.054), (0.075, 0.001, 0.05), 0, 1000.0, _WHITE),
    ("goal_wall3", _BOX, (0.075, 0.0, 0.054), (0.001, 0.075, 0.05), 0, 1000.0, _WHITE),
    ("goal_wall4", _BOX, (-0.076, 0.0, 0.054), (0.001, 0.075, 0.05), 0, 1000.0, _WHITE),
    # the two small spheres the authors mark the goal with (bodies of their own there; same masses here)
    ("goal_marker1", _SPHERE, (0.075, 0.0, 0.1), (0.005, 0.0, 0.0), 1, None, (1.0, 0.0, 1.0, 1.0)),
    ("goal_marker2", _SPHERE, (-0.075, 0.0, 0.1), (0.005, 0.0, 0.0), 1, None, (1.0, 0.0, 1.0, 1.0)),
)
_GOAL_POSTS = ((0.073, 0.073), (0.073, -0.073), (-0.073, 0.073), (-0.073, -0.073))


def landing_reward(object_pos: np.ndarray, goal_pos: np.ndarray, initial_distance: np.ndarray | float) -> np.ndarray:
    """The authors' reward for the landing (any leading batch axes).

    :param object_pos: box centre at the landing (..., 3) or (..., 2)
    :param goal_pos: goal centre at the landing (..., 3) or (..., 2)
    :param initial_distance: box-to-goal distance at the reset (...); the authors measure it in 3-D
    :return: 40 if the horizontal distance ``d`` is below 0.1 m, else ``40 (1 - min(1, d / initial_distance))``
    """
    d = np.linalg.norm(np.asarray(object_pos)[..., :2] - np.asarray(goal_pos)[..., :2], axis=-1)
    shaped = LANDING_REWARD * (1.0 - np.minimum(1.0, d / initial_distance))
    return np.where(d < ON_TARGET, LANDING_REWARD, shaped)


def lobbing_landed(box_touches_landing: np.ndarray | bool, held_substeps: np.ndarray | int) -> np.ndarray:
    """The authors' end of a Lobbing episode: the box touches the ground or a goal wall after a hold.

    :param box_touches_landing: whether the box is in contact with the ground or a goal wall (...)
    :param held_substeps: physics steps with the box held so far (...)
    """
    return np.asarray(box_touches_landing) & (np.asarray(held_substeps) > MIN_HELD_SUBSTEPS)


class LobbingTask(HoldingTask):
    """
    Lobbing over a batch of slots (see :class:`LobbingEnv` for the task and its observation).

    Contact sensors (one per landing geom, counting its contacts with the box) tell a landing, as the
    authors' scan of the contact list did.

    :param model: the compiled model (:meth:`LobbingEnv._build_spec`)
    :param n: number of slots
    :param offset_centre: centre of the goal offsets, (y, x) (m)
    :param goal_noise: half-width of the square the goal offset is drawn from (m)
    """

    readout = Readout(frame_skip=FRAME_SKIP, fields=("subtree_com", "sensordata"), substep_fields=("subtree_com",))
    obs_size = 40

    def __init__(self, model: mujoco.MjModel, n: int, offset_centre: np.ndarray, goal_noise: float) -> None:
        super().__init__(model, n)
        self._offset_centre, self._goal_noise = offset_centre, goal_noise
        #: body id of the goal box; the env reads it from here
        self.goal_body = model.body("goal").id
        self._landing_sensors = np.array([model.sensor(f"box_on_{name}").adr[0] for name in LANDING_GEOMS])
        self._offset = np.tile(offset_centre, (n, 1))
        self._initial_distance = np.ones(n)
        self.start_draws = self.nv + 2  # the velocity noise, then the goal offset

    def start_states_from(self, slots: np.ndarray, draws: np.ndarray, sim: Simulation) -> tuple[np.ndarray, np.ndarray]:
        """The authors' reset: Picking's arm start, the box on the ground at (0.6, 0.2), a random goal offset."""
        qpos, qvel, self._offset[slots] = self._starts(draws)
        return qpos, qvel

    def preview(self, draws: np.ndarray) -> np.ndarray:
        qpos, qvel, offset = self._starts(draws)
        preview = self._state_preview(qpos, qvel)
        preview[:, -2:] = offset  # the observation's last entries
        return preview

    def _starts(self, draws: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The start qpos, qvel and goal offset of each row of random numbers (the velocity noise, the offset)."""
        qpos, qvel = box_start_states(self._init_qpos, self._init_qvel, np.array(BOX_START), draws[:, : self.nv])
        offset = uniform_square(draws[:, self.nv :], self._offset_centre, self._goal_noise)
        qpos[:, _GOAL_QPOS] += offset
        return qpos, qvel, offset

    def begin(self, slots: Slots, sim: Simulation) -> None:
        super().begin(slots, sim)
        coms = sim.field("subtree_com")[slots]
        self._initial_distance[slots] = np.linalg.norm(coms[:, self.object_body] - coms[:, self.goal_body], axis=-1)

    def observe(self, slots: Slots, sim: Simulation) -> np.ndarray:
        return np.concatenate(
            [sim.qpos[slots], sim.qvel[slots], self._reading_fingers[slots], self._offset[slots]], axis=-1
        )

    def state_info(self, slots: Slots, sim: Simulation) -> Columns:
        goal = sim.field("subtree_com")[slots, self.goal_body]
        distance = np.linalg.norm(self._reading_object[slots, :2] - goal[:, :2], axis=-1)
        return {
            **super().state_info(slots, sim),
            "distance_to_target": distance,
            "normalized_distance": distance / self._initial_distance[slots],
            "time_in_hand": self._held_substeps[slots] * TIMESTEP,
            "is_success": distance < ON_TARGET,
        }

    def _get_rew(self, sim: Simulation, records: Records) -> tuple[np.ndarray, np.ndarray, Columns]:
        """
        :param sim: the simulation after the step
        :param records: the step's substep records
        :return: the rewards (holding plus landing), whether the box landed, and the reward terms
        """
        hold, box = self._hold(records)
        touching = sim.field("sensordata")[:, self._landing_sensors].sum(axis=1) > 0
        landed = lobbing_landed(touching, self._held_substeps)
        goal = sim.field("subtree_com")[:, self.goal_body]
        landing = np.where(landed, landing_reward(box, goal, self._initial_distance), 0.0)
        return hold + landing, landed, {"reward_hold": hold, "reward_landing": landing}

    def score_step(
        self, sim: Simulation, records: Records, ctrl: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, Columns]:
        reward, landed, reward_info = self._get_rew(sim, records)
        return self.observe(EVERY, sim), reward, landed, {**self.state_info(EVERY, sim), **reward_info}


class LobbingEnv(JacoEnv):
    """Jaco Lobbing: pick the box up from the ground, then throw it into a goal box 0.5-1.4 m beyond it.

    Reward of a control step (5 physics steps of 0.01 s): Picking's holding reward (the sum over its
    physics steps of the box height where the box is held), plus, on the step where the box touches the
    ground or one of the goal's walls after it was held for more than 10 physics steps (a *landing*),
    ``40`` if the horizontal box-goal distance ``d`` is below 0.1 m and ``40 (1 - min(1, d / d0))``
    otherwise, with ``d0`` the box-goal distance at the reset (3-D, as the authors measure it). The episode
    ends at the landing. ``info["is_success"]``: the box is within 0.1 m (horizontally) of the goal centre
    (the authors' "PctInGoal", read at the last step). The arm starts as in Picking (twice its motor gears).

    Observation (40 entries, float64):

    ========  ============================================================================================
    index     content
    ========  ============================================================================================
    0-5       arm joint angles 1-6 (rad)
    6-8       finger joint angles 1-3 (rad)
    9-11      box position x, y, z (m)
    12-15     box orientation quaternion (w, x, y, z)
    16-17     goal slide joints: goal offset y, x from (1.5, -0.2) (m; the authors' joint order)
    18-26     joint velocities, same order as 0-8 (rad/s)
    27-29     box linear velocity (world frame, m/s)
    30-32     box angular velocity (box frame, rad/s)
    33-34     goal slide velocities y, x (m/s)
    35-37     finger centre (m), as MuJoCo computed it at the start of the last physics step
    38-39     the episode's goal offset y, x (m), fixed per episode; ``context_features``
    ========  ============================================================================================

    :param goal_offset_centre: centre of the goal offsets, (y, x) in the authors' order (m)
    :param goal_noise: half-width of the square the goal offset is drawn from (m); the authors' 0.4
    :param render_mode: ``None``, ``"human"``, ``"rgb_array"`` or ``"depth_array"``
    :param width: rendered image width (pixels)
    :param height: rendered image height (pixels)
    :param default_camera_config: free-camera settings; ``None`` for a view of the arm and the goal square
    :param horizon: None (default): episodes end by the task's own rule or are truncated by the time limit
        (``max_episode_steps``), which SB3 bootstraps; an integer: the task also ends every episode after
        that many steps as a termination (``terminated=True``), which SB3 does not bootstrap (rllab's horizon)
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array"], "render_fps": 20}
    #: observation indices of the goal offset (y, x), the randomised part of the initial state
    context_features: tuple[int, ...] = (38, 39)
    #: manual 2 x 2 partition at zero offset
    context_grid: tuple[tuple[int, float], tuple[int, float]] = ((38, 0.0), (39, 0.0))

    def __init__(
        self,
        goal_offset_centre: tuple[float, float] = (0.0, 0.0),
        goal_noise: float = 0.4,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        default_camera_config: dict[str, Any] | None = None,
        horizon: int | None = None,
    ) -> None:
        self._offset_centre = check_point("goal_offset_centre", goal_offset_centre)
        self._goal_noise = check_scalar("goal_noise", goal_noise)
        self.context_grid = ((38, float(self._offset_centre[0])), (39, float(self._offset_centre[1])))
        camera = default_camera_config or {"distance": 2.9, "azimuth": 150.0, "elevation": -28.0,
                                           "lookat": np.array([0.8, -0.1, 0.2])}
        super().__init__(
            frame_skip=FRAME_SKIP, obs_size=LobbingTask.obs_size, render_mode=render_mode,
            width=width, height=height, default_camera_config=camera,
            ezpickle_kwargs=dict(goal_offset_centre=goal_offset_centre, goal_noise=goal_noise, render_mode=render_mode,
                                 width=width, height=height, default_camera_config=default_camera_config,
                                 horizon=horizon),
            horizon=horizon,
        )

    def make_task(self, n: int) -> LobbingTask:
        """The task with this env's arguments, for ``n`` slots."""
        return LobbingTask(self.model, n, self._offset_centre, self._goal_noise)

    def _build_spec(self) -> mujoco.MjSpec:
        spec = new_scene("lobbing")
        add_jaco(spec, base_collides=False)
        add_box(spec)
        goal = spec.worldbody.add_body(name="goal", pos=list(GOAL_HOME))
        for name, kind, pos, size, conaffinity, mass, rgba in _GOAL_GEOMS:
            extra = {} if mass is None else {"mass": mass}
            add_geom(goal, name=name, type=kind, pos=list(pos), size=list(size), conaffinity=conaffinity,
                     rgba=list(rgba), **extra)
        for x, y in _GOAL_POSTS:
            add_geom(goal, type=_CAPSULE, fromto=[x, y, 0.0075, x, y, 0.1], size=[0.005, 0.0, 0.0], rgba=list(_WHITE))
        for axis, name in (((0.0, 1.0, 0.0), "goal_slidey"), ((1.0, 0.0, 0.0), "goal_slidex")):
            add_limited_joint(goal, name, axis, (-10.3213, 10.3), type=mujoco.mjtJoint.mjJNT_SLIDE, damping=1.0)
        add_motors(spec, LOBBING_GEARS)
        for name in LANDING_GEOMS:  # "found": the number of the box's contacts with each landing geom
            spec.add_sensor(name=f"box_on_{name}", type=mujoco.mjtSensor.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_GEOM,
                            objname="geom_object", reftype=mujoco.mjtObj.mjOBJ_GEOM, refname=name, intprm=[1, 0, 1])
        return spec

    # --- state readings ----------------------------------------------------------------------------------------
    @property
    def goal_position(self) -> np.ndarray:
        """Centre of mass of the goal body (its centre, 4.4 cm above the ground) as last computed (m, a copy)."""
        return self.data.subtree_com[self._task.goal_body].copy()

    def box_touches_landing(self) -> bool:
        """Whether the box is in contact with the ground or a goal wall (in MuJoCo's last contact detection)."""
        return bool(sum(self.data.sensor(f"box_on_{name}").data[0] for name in LANDING_GEOMS) > 0)
