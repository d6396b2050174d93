"""The peer tasks of the grid (issue 24): standard tasks with wide goal and object distributions, written elsewhere.

* Gymnasium's ``Pusher-v5``: a 7-DoF arm pushes a cylinder to a goal; the cylinder's start is drawn per episode
  (x offset in U(-0.3, 0), y offset in U(-0.2, 0.2), redrawn until it is more than 0.17 m from the goal), the goal
  is the same in every episode. Box observation of 23 entries.
* Gymnasium's ``Reacher-v5``: a 2-link arm brings its fingertip to a target drawn per episode uniformly in the
  disc of radius 0.2 m around its base (the arm's start near rest). Box observation of 10 entries.
* gymnasium-robotics' ``FetchPushDense-v4`` and ``FetchPickAndPlaceDense-v4``: the Fetch arm moves a block to a
  goal; the block's start (within 0.15 m of the gripper in x and y, at least 0.1 m from it) and the goal (within
  0.15 m in each axis; for pick-and-place in the air for half the episodes) are drawn per episode. Dict
  observations (``observation``, ``achieved_goal``, ``desired_goal``), ``info["is_success"]`` every step.
* gymnasium-robotics' ``PointMaze_UMazeDense-v3``: a point mass (force actions) in a U-shaped maze of 7 free cells
  reaches a goal and stays there; the goal and the start are drawn per episode in two different cells (each with
  uniform noise of a quarter cell), so that the way round the U's wall depends on both. Dense reward
  ``exp(-distance to the goal)`` per step for 300 steps, the goal fixed for the episode; Dict observations as
  Fetch's, ``info["success"]`` (within 0.45 m of the goal) every step.
* gymnasium-robotics' ``AntMaze_Open_Diverse_GRDense-v5``: Gymnasium's ant in an open arena walks to a goal; the
  ant's start and the goal are both drawn per episode anywhere in the arena (AntPosition-v0's structure). Dense
  reward from the distance to the goal, 700 steps; Dict observations and ``info["success"]`` as PointMaze's.

These goal envs report a success flag but no distance: :class:`GoalDistance` adds ``info["distance_to_goal"]``.

What k-means clusters the initial states on (``context_features``, see :func:`sb3_dnc.dnc.contexts.select_features`)
is declared per task here and read by the tasks of :mod:`sb3_dnc.benchmark.budgets`; why each, in
``docs/benchmarks/peer_tasks.rst``.
"""

from __future__ import annotations

import importlib
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np

#: Pusher-v5's observation entries of the object's x and y (17, 18; 19 is its height, the same in every episode).
#: 20-22 hold the goal's position, which Pusher-v5 never moves, and 0-16 the arm (joint angles at 0 and velocities
#: within 0.005 of 0 at the start, and the fingertip's position that follows from them).
PUSHER_OBJECT_XY = (17, 18)
#: Reacher-v5's observation entries of the target's x and y (4, 5): the only thing drawn wide per episode (the arm
#: starts within 0.1 rad of straight and near rest)
REACHER_TARGET_XY = (4, 5)
#: the Dict keys of gymnasium-robotics' goal envs: at reset ``achieved_goal`` is the start of what must reach the goal
#: (Fetch's block, the same three numbers as ``observation[3:6]``; PointMaze's point, ``observation[0:2]``) and
#: ``desired_goal`` the goal
START_AND_GOAL = ("achieved_goal", "desired_goal")


class GoalDistance(gym.Wrapper):
    """
    Report a goal env's distance to its goal as ``info["distance_to_goal"]``, at reset and every step: the
    Euclidean distance between the Dict observation's ``achieved_goal`` and ``desired_goal`` (what
    gymnasium-robotics' success flags threshold, in the env's units).

    :param env: an env whose observation space is a Dict with both keys
    :raises ValueError: for an env without them
    """

    def __init__(self, env: gym.Env) -> None:
        space = env.observation_space
        if not isinstance(space, gym.spaces.Dict) or any(key not in space.spaces for key in START_AND_GOAL):
            name = env.spec.id if env.spec is not None else type(env).__name__
            raise ValueError(f"GoalDistance needs a Dict observation with the keys {', '.join(START_AND_GOAL)}; "
                             f"{name} observes {space}")
        super().__init__(env)

    def reset(self, **kwargs: Any) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        observation, info = self.env.reset(**kwargs)
        return observation, self._with_distance(observation, info)

    def step(self, action: Any) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        observation, reward, terminated, truncated, info = self.env.step(action)
        return observation, reward, terminated, truncated, self._with_distance(observation, info)

    @staticmethod
    def _with_distance(observation: dict[str, np.ndarray], info: dict[str, Any]) -> dict[str, Any]:
        distance = np.linalg.norm(observation["achieved_goal"] - observation["desired_goal"])
        return {**info, "distance_to_goal": float(distance)}


ROBOTICS_MODULE = "gymnasium_robotics"
#: the module that registers a task family's ids -> (the distribution that installs it, the extra of setup.cfg)
TASK_PACKAGES: dict[str, tuple[str, str]] = {ROBOTICS_MODULE: ("gymnasium-robotics", "peers")}

# Joint types' qpos and qvel sizes, keyed by the plain int of mujoco.mjtJoint
_JOINT_SIZES = {
    int(mujoco.mjtJoint.mjJNT_FREE): (7, 6),
    int(mujoco.mjtJoint.mjJNT_BALL): (4, 3),
    int(mujoco.mjtJoint.mjJNT_SLIDE): (1, 1),
    int(mujoco.mjtJoint.mjJNT_HINGE): (1, 1),
}


def import_task_package(module: str | None) -> None:
    """
    Import the package that registers a task's Gymnasium ids (nothing for None), and for gymnasium-robotics
    repair its joint accessors under MuJoCo 4 (:func:`repair_joint_accessors`).

    :param module: the module's name (a key of :data:`TASK_PACKAGES`), or None
    """
    if module is None:
        return
    if module not in TASK_PACKAGES:
        raise ValueError(f"Unknown task package {module!r}; expected None or one of {sorted(TASK_PACKAGES)}")
    distribution, extra = TASK_PACKAGES[module]
    try:
        importlib.import_module(module)  # registers the ids
    except ImportError as error:
        raise ImportError(
            f"The task needs {distribution}, which is not installed: pip install -e \".[{extra}]\" (the {extra!r} "
            f"extra of setup.cfg)"
        ) from error
    if module == ROBOTICS_MODULE:
        repair_joint_accessors()


def enum_membership_broken() -> bool:
    """
    Whether ``model.jnt_type[j] in (mujoco.mjtJoint.mjJNT_HINGE, ...)`` is False for a hinge, as with MuJoCo 4's
    enums: ``enum == numpy.int32`` is False there (``numpy.int32 == enum`` is still True), and a tuple's ``in``
    compares with the enum on the left.
    """
    hinge = mujoco.mjtJoint.mjJNT_HINGE
    return np.int32(int(hinge)) not in (hinge,)


def _joint_slice(model: Any, name: str, velocity: bool) -> slice:
    joint = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
    if joint == -1:
        raise ValueError(f"Joint {name!r} is not part of the model; expected one of its joint names")
    size = _JOINT_SIZES[int(model.jnt_type[joint])][int(velocity)]
    start = int((model.jnt_dofadr if velocity else model.jnt_qposadr)[joint])
    return slice(start, start + size)


def _set(target: np.ndarray, where: slice, name: str, value: Any) -> None:
    value = np.asarray(value)
    size = where.stop - where.start
    if size > 1 and value.shape != (size,):
        raise ValueError(f"Value of joint {name!r} has shape {value.shape}; expected ({size},)")
    target[where] = value


def set_joint_qpos(model: Any, data: Any, name: str, value: Any) -> None:
    """gymnasium-robotics' ``set_joint_qpos``, with the joint type read as a plain int."""
    _set(data.qpos, _joint_slice(model, name, velocity=False), name, value)


def set_joint_qvel(model: Any, data: Any, name: str, value: Any) -> None:
    """gymnasium-robotics' ``set_joint_qvel``, with the joint type read as a plain int."""
    _set(data.qvel, _joint_slice(model, name, velocity=True), name, value)


def get_joint_qpos(model: Any, data: Any, name: str) -> np.ndarray:
    """gymnasium-robotics' ``get_joint_qpos``, with the joint type read as a plain int."""
    return data.qpos[_joint_slice(model, name, velocity=False)].copy()


def get_joint_qvel(model: Any, data: Any, name: str) -> np.ndarray:
    """gymnasium-robotics' ``get_joint_qvel``, with the joint type read as a plain int."""
    return data.qvel[_joint_slice(model, name, velocity=True)].copy()


def repair_joint_accessors() -> bool:
    """
    Replace gymnasium-robotics' four joint accessors (``gymnasium_robotics.utils.mujoco_utils``) where MuJoCo's
    enums break them: their ``assert joint_type in (mjJNT_HINGE, mjJNT_SLIDE)`` fails for every hinge and slide
    joint under MuJoCo 4 (:func:`enum_membership_broken`), so no Fetch env can be made (gymnasium-robotics
    1.4.2 with mujoco 4.1). The replacements read the same qpos and qvel slices. The Fetch envs call them through
    the module (``self._utils``), so replacing the module's functions is enough.

    :return: whether the accessors were replaced (False: this MuJoCo's enums compare as the package expects)
    """
    if not enum_membership_broken():
        return False
    from gymnasium_robotics.utils import mujoco_utils

    mujoco_utils.set_joint_qpos = set_joint_qpos
    mujoco_utils.set_joint_qvel = set_joint_qvel
    mujoco_utils.get_joint_qpos = get_joint_qpos
    mujoco_utils.get_joint_qvel = get_joint_qvel
    return True
