"""Random-action probes of the Jaco tasks, side by side with the authors' own model files.

Usage::

    python benchmarks/probe_jaco.py [--episodes 200] [--tasks Picking-v0 Lobbing-v0 Catching-v0]
        [--authors-repo /work/.mirror/dibyaghosh+dnc/repo/.git]

For each task the script plays the same seeded episodes (episode ``i`` resets with seed ``i`` and draws
its actions from ``numpy.random.default_rng(i)``) on

* **ours**: the registered environment (``gymnasium.make``, with its episode length), and
* **authors**: the authors' ``picker.xml``, ``lob.xml`` or ``catch.xml``, extracted from their repository
  (github ``dibyaghosh/dnc``) into a temporary folder, loaded with ``mujoco.MjModel.from_xml_path`` and
  driven by a minimal re-implementation of their ``reset``/``step``/reward (``dnc/envs/*.py``) below,
  with the same episode length. Nothing of theirs is written into this repository.

with two action distributions: uniform in [-1, 1] (a random policy) and unit Gaussians clipped to
[-1, 1] (what a fresh SB3 policy with ``log_std = 0`` and a near-zero mean does: the untrained policy).
It prints, per task, model and distribution, the fraction of episodes with any reward, the fraction in
which the finger centre came within 10 cm of the box or ball at some control step, the mean over episodes
of that closest distance and the mean return (both with their standard errors), and the success rate
(``info["is_success"]`` at the last step; for the authors' model the same definition from their
diagnostics). A last table compares the convex hulls' bounding boxes of
our collision meshes with the authors' meshes, link by link. The figures are in
``docs/environments_jaco.rst``.
"""

from __future__ import annotations

import argparse
import io
import os
import subprocess
import tarfile
import tempfile
from collections.abc import Callable
from dataclasses import dataclass

import dnc_envs  # noqa: F401  (registers the tasks)
import gymnasium as gym
import mujoco
import numpy as np
from dnc_envs.jaco import HOLD_MIN_HEIGHT, HOLD_MIN_X, HOLD_REACH

AUTHORS_REPO = "/work/.mirror/dibyaghosh+dnc/repo/.git"
AUTHORS_FILES = {"Picking-v0": "picker.xml", "Lobbing-v0": "lob.xml", "Catching-v0": "catch.xml"}
CLOSE = 0.1  # "came within 10 cm of the object"
Policy = Callable[[np.random.Generator], np.ndarray]
POLICIES: dict[str, Policy] = {
    "uniform": lambda rng: rng.uniform(-1.0, 1.0, 7),
    "gaussian": lambda rng: np.clip(rng.standard_normal(7), -1.0, 1.0),
}


# --- the authors' tasks, re-implemented on their model files (for this measurement only) --------------------------
class AuthorsTask:
    """The authors' environment logic on their compiled model; ``step`` returns (reward, done, distance, success)."""

    frame_skip = 5

    def __init__(self, model: mujoco.MjModel) -> None:
        self.m, self.d = model, mujoco.MjData(model)
        self.obj = model.body("object").id
        self.fingers = [model.body(f"jaco_link_finger_{i}").id for i in (1, 2, 3)]
        self.rng = np.random.default_rng(0)
        self.num_close = 0

    def com(self, body: int | list[int]) -> np.ndarray:
        return self.d.subtree_com[body]

    def finger_com(self) -> np.ndarray:
        return self.com(self.fingers).mean(axis=0)

    def distance(self) -> float:
        return float(np.linalg.norm(self.com(self.obj) - self.finger_com()))

    def hold_reward(self) -> float:
        """``picker.py``'s ``reward()`` / ``lob.py``'s ``timestep_reward()``."""
        p = self.com(self.obj)
        if p[2] < HOLD_MIN_HEIGHT:
            return 0.0
        if np.linalg.norm(p - self.finger_com()) < HOLD_REACH and p[0] > HOLD_MIN_X:
            self.num_close += 1
            return float(p[2])
        return 0.0

    def held_steps(self, action: np.ndarray) -> float:
        """The physics steps of one control step, summing the holding reward after each (their ``step`` loop)."""
        self.d.ctrl[:] = action
        reward = 0.0
        for _ in range(self.frame_skip):
            mujoco.mj_step(self.m, self.d)
            reward += self.hold_reward()
        return reward

    def noisy_reset(self) -> tuple[np.ndarray, np.ndarray]:
        """Shared start of ``picker.py``/``lob.py``'s reset: qpos0 with qpos[1] = -1, qvel noise."""
        mujoco.mj_resetData(self.m, self.d)
        qpos = self.m.qpos0.copy()
        qvel = self.rng.uniform(-0.005, 0.005, size=self.m.nv)
        qpos[1] = -1.0
        self.num_close = 0
        return qpos, qvel

    def set_state(self, qpos: np.ndarray, qvel: np.ndarray) -> None:
        self.d.qpos[:], self.d.qvel[:] = qpos, qvel
        mujoco.mj_forward(self.m, self.d)

    def reset(self, seed: int) -> float:
        """Start episode ``seed`` (reset noise from ``default_rng([seed, 1])``); return the hand-object distance."""
        self.rng = np.random.default_rng([seed, 1])
        self.start()
        return self.distance()

    def start(self) -> None:
        raise NotImplementedError

    def step(self, action: np.ndarray) -> tuple[float, bool, float, bool]:
        raise NotImplementedError


class AuthorsPicker(AuthorsTask):
    def start(self) -> None:
        qpos, qvel = self.noisy_reset()
        qpos[9:12] = [0.6 + self.rng.uniform(-0.1, 0.1), 0.2 + self.rng.uniform(-0.1, 0.1), 0.03]
        qvel[9:12] = 0.0
        self.set_state(qpos, qvel)

    def step(self, action: np.ndarray) -> tuple[float, bool, float, bool]:
        reward = self.held_steps(action)
        done = reward == 0 and self.num_close > 0
        return reward, done, self.distance(), self.num_close * 0.01 > 0.3  # "PctPicked"


class AuthorsLobber(AuthorsTask):
    def __init__(self, model: mujoco.MjModel) -> None:
        super().__init__(model)
        self.goal = model.body("goal").id
        self.obj_geom = model.geom("geom_object").id
        self.landing = {model.geom(name).id for name in ("ground", "goal_wall1", "goal_wall2", "goal_wall3", "goal_wall4")}

    def start(self) -> None:
        qpos, qvel = self.noisy_reset()
        qpos[9:12] = [0.6, 0.2, 0.03]
        qvel[9:12] = 0.0
        qpos[-2:] += self.rng.uniform(-0.4, 0.4, 2)
        self.set_state(qpos, qvel)
        self.d0 = float(np.linalg.norm(self.com(self.obj) - self.com(self.goal)))

    def touching(self) -> bool:
        pairs = self.d.contact.geom[: self.d.ncon]
        return any((a == self.obj_geom and b in self.landing) or (b == self.obj_geom and a in self.landing) for a, b in pairs)

    def step(self, action: np.ndarray) -> tuple[float, bool, float, bool]:
        reward = self.held_steps(action)
        done = self.touching() and self.num_close > 10
        d_goal = float(np.linalg.norm((self.com(self.obj) - self.com(self.goal))[:2]))
        if done:
            reward += 40.0 if d_goal < 0.1 else 40.0 * (1.0 - min(1.0, d_goal / self.d0))
        return reward, done, self.distance(), d_goal < 0.1  # "PctInGoal"


class AuthorsCatcher(AuthorsTask):
    frame_skip = 2

    def start(self) -> None:
        mujoco.mj_resetData(self.m, self.d)
        qpos = self.m.numeric("init_qpos").data.copy()
        qvel = np.zeros(self.m.nv)
        qpos[6] += 1.0
        qpos[10] += 1.5
        qvel[:3] = [-7.0, 0.0, 0.0]
        qpos[1:3] = np.array([0.1, 1.7]) + self.rng.uniform(-0.2, 0.2, 2)
        self.set_state(qpos, qvel)
        self.in_hand = 0

    def step(self, action: np.ndarray) -> tuple[float, bool, float, bool]:
        self.d.ctrl[:] = action
        mujoco.mj_step(self.m, self.d, nstep=self.frame_skip)
        mujoco.mj_forward(self.m, self.d)
        dist = self.distance()
        reward = 1.0 if (dist < 0.15 and self.com(self.obj)[2] > 0.05) else 0.0
        self.in_hand += int(reward)
        return reward, False, dist, self.in_hand > 5  # "PercentOK"


AUTHORS_TASKS = {"Picking-v0": AuthorsPicker, "Lobbing-v0": AuthorsLobber, "Catching-v0": AuthorsCatcher}


def extract_authors_assets(repo: str, folder: str) -> str:
    """Extract ``dnc/envs/assets`` of the authors' repository into ``folder``; return the assets path."""
    archive = subprocess.run(["git", f"--git-dir={repo}", "archive", "HEAD", "dnc/envs/assets"], check=True,
                             capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(folder, filter="data")
    return os.path.join(folder, "dnc", "envs", "assets")


# --- measurement ---------------------------------------------------------------------------------------------------
@dataclass
class Summary:
    """Per-episode figures of one probe."""

    returns: np.ndarray
    closest: np.ndarray
    success: np.ndarray

    def row(self) -> str:
        n = len(self.returns)
        sem = self.returns.std(ddof=1) / np.sqrt(n) if n > 1 else 0.0
        closest_sem = self.closest.std(ddof=1) / np.sqrt(n) if n > 1 else 0.0
        return (f"{np.mean(self.returns > 0):8.1%} {np.mean(self.closest < CLOSE):8.1%} "
                f"{self.closest.mean():6.3f} +- {closest_sem:5.3f} "
                f"{self.returns.mean():8.3f} +- {sem:5.3f} {np.mean(self.success):8.1%}")


class OursTask:
    """A registered environment behind the interface of :class:`AuthorsTask` (its TimeLimit ends episodes)."""

    def __init__(self, env_id: str) -> None:
        self.env = gym.make(env_id)

    def reset(self, seed: int) -> float:
        return self.env.reset(seed=seed)[1]["distance_to_hand"]

    def step(self, action: np.ndarray) -> tuple[float, bool, float, bool]:
        _, reward, terminated, truncated, info = self.env.step(action)
        return reward, terminated or truncated, info["distance_to_hand"], info["is_success"]


def probe(task: OursTask | AuthorsTask, horizon: int, policy: Policy, episodes: int) -> Summary:
    """Play ``episodes`` seeded episodes of at most ``horizon`` steps; episode ``i`` uses seed ``i``."""
    returns, closest, success = np.zeros(episodes), np.full(episodes, np.inf), np.zeros(episodes, bool)
    for i in range(episodes):
        rng = np.random.default_rng(i)
        closest[i] = task.reset(i)
        for _ in range(horizon):
            reward, done, dist, success[i] = task.step(policy(rng))
            returns[i] += reward
            closest[i] = min(closest[i], dist)
            if done:
                break
    return Summary(returns, closest, success)


def compare_hulls(assets: str) -> None:
    """Bounding boxes (in each link's frame) of our collision meshes against the authors' meshes."""
    ours = gym.make("Picking-v0").unwrapped.model
    theirs = mujoco.MjModel.from_xml_path(os.path.join(assets, "picker.xml"))
    print(f"\n{'link':20s} {'largest bbox difference (mm)':>30s}")
    for body in range(1, theirs.nbody):
        name = theirs.body(body).name
        boxes = [_mesh_bbox(model, model.body(name).id) for model in (ours, theirs)]
        if all(b is not None for b in boxes):
            print(f"{name:20s} {1000 * np.abs(boxes[0] - boxes[1]).max():30.1f}")


def _mesh_bbox(model: mujoco.MjModel, body: int) -> np.ndarray | None:
    """(min, max) corners of the vertices of a body's colliding mesh geoms, in the body frame."""
    points = []
    for g in np.flatnonzero((model.geom_bodyid == body) & (model.geom_type == mujoco.mjtGeom.mjGEOM_MESH)):
        if model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0:
            continue  # drawn only
        mesh = model.geom_dataid[g]
        start = model.mesh_vertadr[mesh]
        vertices = model.mesh_vert[start:start + model.mesh_vertnum[mesh]]
        rotation = np.zeros(9)
        mujoco.mju_quat2Mat(rotation, model.geom_quat[g])
        points.append(vertices @ rotation.reshape(3, 3).T + model.geom_pos[g])
    if not points:
        return None
    points = np.concatenate(points)
    return np.stack([points.min(axis=0), points.max(axis=0)])


PICTURE_TIMES = {"Picking-v0": 0.5, "Lobbing-v0": 0.5, "Catching-v0": 0.34}  # s: the sag; the ball at the hand


def render_pictures(folder: str) -> None:
    """Save ``<task>.png`` per task: the reset state and the state some time later (``PICTURE_TIMES``) under
    zero actions, side by side."""
    from PIL import Image

    for env_id, seconds in PICTURE_TIMES.items():
        env = gym.make(env_id, render_mode="rgb_array", width=480, height=400)
        env.reset(seed=1)
        frames = [env.render()]
        for _ in range(round(seconds / env.unwrapped.dt)):
            env.step(np.zeros(7))
        frames.append(env.render())
        Image.fromarray(np.concatenate(frames, axis=1)).save(os.path.join(folder, f"{env_id[:-3].lower()}.png"))
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--tasks", nargs="+", default=list(AUTHORS_FILES), choices=list(AUTHORS_FILES))
    parser.add_argument("--authors-repo", default=AUTHORS_REPO, help="git directory of github dibyaghosh/dnc")
    parser.add_argument("--pictures", metavar="DIR", help="only save the docs' pictures of the tasks into DIR")
    args = parser.parse_args()
    if args.pictures:
        render_pictures(args.pictures)
        return
    with tempfile.TemporaryDirectory() as folder:
        assets = extract_authors_assets(args.authors_repo, folder)
        print(f"{args.episodes} seeded episodes per row; 'close': finger centre within {CLOSE} m of the object\n")
        print(f"{'task':12s} {'model':8s} {'actions':9s} {'rewarded':>8s} {'close':>8s} {'closest (m)':>15s} "
              f"{'mean return':>16s} {'success':>8s}")
        for env_id in args.tasks:
            horizon = gym.spec(env_id).max_episode_steps
            task = AUTHORS_TASKS[env_id](mujoco.MjModel.from_xml_path(os.path.join(assets, AUTHORS_FILES[env_id])))
            for name, policy in POLICIES.items():
                for model, player in (("ours", OursTask(env_id)), ("authors", task)):
                    print(f"{env_id:12s} {model:8s} {name:9s} {probe(player, horizon, policy, args.episodes).row()}")
        compare_hulls(assets)


if __name__ == "__main__":
    main()
