"""Random-action probes of AntPosition-v0 and Stairs-v0, and AntPosition next to the authors' own model.

Usage::

    python benchmarks/probe_locomotion.py [--episodes 200] [--authors-repo GIT_DIR | --authors-xml FILE]
                                          [--images DIR] [--stairs-only]
                                          [--stair-randomization trajectory|stair|both]

For each task two policies play seeded episodes of the registered length:

* ``untrained``: unit-Gaussian actions clipped to the bounds (a fresh Gaussian policy with log-std 0);
* ``uniform``: actions uniform over the bounds.

Printed per task and policy: mean return (and its standard deviation), mean episode length, the
fraction of episodes with any step of positive reward, the fraction with a positive return, the
task's progress measure and the success rate (``info["is_success"]`` at the last step).

With the authors' repository (``--authors-repo``, a git directory of github.com/dibyaghosh/dnc) or their
``ant.xml`` (``--authors-xml``), the script also loads the authors' model file into MuJoCo, for the
measurement only (it is extracted to a temporary directory and never copied into this repository), and

1. compares its compiled physics arrays with those of ``AntPosition-v0``'s model;
2. steps a minimal re-implementation of their ``dnc/envs/ant.py`` step/reset (:class:`AuthorsAnt`, written
   from their code's formulas, independent of ``dnc_envs``) and ``AntPosition-v0`` from the same initial
   state with the same actions, and prints the largest differences of observation and reward;
3. runs the same probes on the authors' model, side by side with ours.

``--images DIR`` renders the two pictures of ``docs/environments_locomotion.rst`` into DIR.
``--stair-randomization`` picks Stairs' ``stair_randomization`` (default: the env's default, ``trajectory``;
``both`` runs one row per value); ``--stairs-only`` skips AntPosition.
"""

from __future__ import annotations

import argparse
import inspect
import os
import subprocess
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering for --images

import gymnasium as gym
import mujoco
import numpy as np
from dnc_envs import TASKS  # importing the package registers the task ids
from dnc_envs.ant_position import AntPositionEnv
from dnc_envs.stairs import STAIR_RANDOMIZATIONS

ANT_ID, STAIRS_ID = "AntPosition-v0", "Stairs-v0"
AUTHORS_ANT_XML = "dnc/envs/assets/ant.xml"
# compiled arrays that determine the physics; names and visuals are left out on purpose
PHYSICS_FIELDS = (
    "body_parentid", "body_pos", "body_quat", "body_mass", "body_inertia", "body_ipos", "body_iquat",
    "jnt_type", "jnt_axis", "jnt_pos", "jnt_range", "jnt_limited", "dof_damping", "dof_armature",
    "dof_frictionloss", "geom_type", "geom_bodyid", "geom_size", "geom_pos", "geom_quat", "geom_contype",
    "geom_conaffinity", "geom_condim", "geom_friction", "geom_margin", "geom_gap", "geom_solref", "geom_solimp",
    "actuator_trnid", "actuator_gear", "actuator_ctrlrange", "actuator_ctrllimited", "qpos0",
)
OPTION_FIELDS = ("timestep", "integrator", "cone", "solver", "iterations", "tolerance", "gravity", "impratio")


class AuthorsAnt:
    """
    The step and reset of the authors' ``dnc/envs/ant.py`` (rllab, ``normalize``-wrapped) on their model file.

    Written from their code for this measurement: observation, reward, termination and reset as they
    compute them, with MuJoCo 4 in place of mujoco-py 0.5 / MuJoCo 1.31.

    :param xml_path: the authors' ``ant.xml``
    """

    frame_skip = 2

    def __init__(self, xml_path: str) -> None:
        self.model = mujoco.MjModel.from_xml_path(xml_path)
        self.data = mujoco.MjData(self.model)
        self.init_qpos = self.model.numeric("init_qpos").data.copy()  # rllab reads the numeric init_qpos
        self.torso = self.model.body("torso").id
        self.torso_geom, self.floor_geom = self.model.geom("torso_geom").id, self.model.geom("floor").id
        self.goal = np.zeros(2)

    def reset(self, rng: np.random.Generator) -> np.ndarray:
        """Their ``reset``: init pose, qvel noise +-0.005 with qvel[9:12] = 0, goal on the 5 m circle."""
        qvel = rng.uniform(-0.005, 0.005, size=self.model.nv)
        qvel[9:12] = 0
        angle = rng.uniform(0.0, 2.0 * np.pi)
        return self.reset_to(5.0 * np.array([np.cos(angle), np.sin(angle)]), qvel)

    def reset_to(self, goal: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """The rest of their ``reset`` for a given goal and velocity: ``qpos[-7:-5] = goal``, ``set_state``."""
        self.goal = np.array(goal, dtype=np.float64)
        qpos = self.init_qpos.copy()
        qpos[-7:-5] = self.goal
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:], self.data.qvel[:] = qpos, qvel
        self._forward()
        return self.observation()

    def _forward(self) -> None:
        # mujoco-py's model.forward(); MuJoCo >= 2 computes cfrc_ext only on request
        mujoco.mj_forward(self.model, self.data)
        mujoco.mj_rnePostConstraint(self.model, self.data)

    def observation(self) -> np.ndarray:
        """Their ``get_current_obs``."""
        d = self.data
        com = d.subtree_com[self.torso]  # rllab's get_body_com
        return np.concatenate(
            [d.qpos, d.qvel, np.clip(d.cfrc_ext, -1, 1).ravel(), d.xmat[self.torso], self.goal, com, com[:2] - self.goal]
        )

    def touching(self) -> bool:
        """Their ``touching('torso_geom', 'floor')``: any listed contact between the two geoms."""
        pairs = {tuple(sorted((int(c.geom1), int(c.geom2)))) for c in self.data.contact}
        return tuple(sorted((self.torso_geom, self.floor_geom))) in pairs

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, dict]:
        """Their ``step`` after rllab's ``normalize`` (which maps [-1, 1] onto the ctrlrange and clips)."""
        lb, ub = self.model.actuator_ctrlrange.T
        action = np.clip(lb + (np.asarray(action) + 1.0) * 0.5 * (ub - lb), lb, ub)
        self.data.ctrl[:] = action
        for _ in range(self.frame_skip):
            mujoco.mj_step(self.model, self.data)
        self._forward()  # rllab's forward_dynamics ends with model.forward()
        com = self.data.subtree_com[self.torso]
        dist = np.linalg.norm(com[:2] - self.goal) / 5
        scaling = (ub - lb) * 0.5
        ctrl_cost = 0.5 * 1e-2 * np.sum(np.square(action / scaling))
        contact_cost = 0.5 * 1e-3 * np.sum(np.square(np.clip(self.data.cfrc_ext, -1, 1)))
        reward = 1 - dist - ctrl_cost - contact_cost
        state = np.concatenate([self.data.qpos, self.data.qvel])
        notdone = np.isfinite(state).all() and not self.touching() and 0.2 <= state[2] <= 1.0
        return self.observation(), float(reward), not notdone, {"distance_to_goal": 5 * dist}


# ---------------------------------------------------------------------------------------------- probes
@dataclass
class Probe:
    """Per-episode figures of one policy on one task."""

    returns: list[float]
    lengths: list[int]
    any_positive_step: list[bool]
    progress: list[float]
    success: list[bool]

    def row(self, label: str) -> str:
        r = np.array(self.returns)
        return (
            f"{label:<34} {r.mean():9.3f} {r.std():8.3f} {np.mean(self.lengths):8.1f} "
            f"{np.mean(self.any_positive_step):9.3f} {np.mean(r > 0):8.3f} {np.mean(self.progress):9.3f} "
            f"{np.mean(self.success):8.3f}"
        )


HEADER = (
    f"{'task / policy':<34} {'return':>9} {'sd':>8} {'length':>8} {'any r>0':>9} {'R > 0':>8} {'progress':>9} "
    f"{'success':>8}"
)

Policy = Callable[[np.random.Generator, int], np.ndarray]
POLICIES: dict[str, Policy] = {
    "untrained": lambda rng, n: np.clip(rng.standard_normal(n), -1.0, 1.0),
    "uniform": lambda rng, n: rng.uniform(-1.0, 1.0, n),
}


def probe_gym(
    env_id: str, policy: Policy, episodes: int, progress_key: str, best: Callable, **env_kwargs: Any
) -> Probe:
    """
    Play seeded episodes of a registered task (``TimeLimit`` included).

    :param env_id: the task id
    :param policy: maps (generator, action size) to an action
    :param episodes: number of episodes; episode ``k`` uses seed ``k`` for the env and the actions
    :param progress_key: info key of the task's progress measure
    :param best: reduces the episode's progress values (``min`` for a distance, ``max`` for progress)
    :param env_kwargs: the task's arguments
    """
    env = gym.make(env_id, **env_kwargs)
    n = env.action_space.shape[0]
    out = Probe([], [], [], [], [])
    for k in range(episodes):
        _, info = env.reset(seed=k)
        rng = np.random.default_rng(10_000 + k)
        rewards, values = [], [info[progress_key]]
        done = False
        while not done:
            _, reward, terminated, truncated, info = env.step(policy(rng, n))
            rewards.append(reward)
            values.append(info[progress_key])
            done = terminated or truncated
        _record(out, rewards, best(values), bool(info["is_success"]))
    env.close()
    return out


def probe_authors(xml_path: str, policy: Policy, episodes: int, horizon: int, success_distance: float) -> Probe:
    """The same probe on the authors' model through :class:`AuthorsAnt` (progress: closest distance, m)."""
    ant = AuthorsAnt(xml_path)
    out = Probe([], [], [], [], [])
    for k in range(episodes):
        rng = np.random.default_rng(20_000 + k)
        ant.reset(rng)
        rewards, distances = [], [5.0]
        for _ in range(horizon):
            _, reward, done, info = ant.step(policy(rng, ant.model.nu))
            rewards.append(reward)
            distances.append(info["distance_to_goal"])
            if done:
                break
        _record(out, rewards, min(distances), distances[-1] < success_distance)
    return out


def _record(out: Probe, rewards: list[float], progress: float, success: bool) -> None:
    out.returns.append(float(np.sum(rewards)))
    out.lengths.append(len(rewards))
    out.any_positive_step.append(bool(np.max(rewards) > 0))
    out.progress.append(progress)
    out.success.append(success)


# ------------------------------------------------------------------------------------- authors' model
def authors_xml(repo: str | None, xml: str | None, workdir: str) -> str | None:
    """Path of the authors' ``ant.xml``: given, or extracted from their repository into ``workdir``."""
    if xml is not None:
        return xml
    if repo is None:
        return None
    archive = subprocess.run(["git", f"--git-dir={repo}", "archive", "HEAD", AUTHORS_ANT_XML], check=True, capture_output=True)
    subprocess.run(["tar", "-x", "-C", workdir], input=archive.stdout, check=True)
    return os.path.join(workdir, AUTHORS_ANT_XML)


def compare_models(ours: mujoco.MjModel, theirs: mujoco.MjModel) -> None:
    """Print the largest difference of every physics array and option between the two compiled models."""
    print(f"compiled model: ours nq={ours.nq} nv={ours.nv} nbody={ours.nbody} ngeom={ours.ngeom}; "
          f"authors' nq={theirs.nq} nv={theirs.nv} nbody={theirs.nbody} ngeom={theirs.ngeom}")
    worst = 0.0
    for name in PHYSICS_FIELDS:
        a, b = np.asarray(getattr(ours, name), dtype=np.float64), np.asarray(getattr(theirs, name), dtype=np.float64)
        if a.shape != b.shape:
            print(f"  {name}: shapes differ {a.shape} vs {b.shape}")
            continue
        worst = max(worst, float(np.abs(a - b).max(initial=0.0)))
    options = {name: (getattr(ours.opt, name), getattr(theirs.opt, name)) for name in OPTION_FIELDS}
    differing = {k: v for k, v in options.items() if not np.allclose(np.asarray(v[0], float), np.asarray(v[1], float))}
    print(f"  largest difference over {len(PHYSICS_FIELDS)} physics arrays: {worst:.3g}; "
          f"differing options: {differing or 'none'} (timestep {ours.opt.timestep}, integrator {ours.opt.integrator})")


def compare_trajectories(xml_path: str, episodes: int, steps: int) -> None:
    """Step AntPosition-v0 and :class:`AuthorsAnt` from the same initial state with the same actions."""
    env = gym.make(ANT_ID).unwrapped
    ant = AuthorsAnt(xml_path)
    obs_diff = reward_diff = 0.0
    done_mismatch = compared = 0
    for k in range(episodes):
        ours, _ = env.reset(seed=k)
        theirs = ant.reset_to(env.goal, env.data.qvel.copy())
        obs_diff = max(obs_diff, float(np.abs(ours - theirs).max()))
        rng = np.random.default_rng(k)
        for _ in range(steps):
            action = rng.uniform(-1.5, 1.5, env.action_space.shape)  # also exercises the clipping
            ours, r_ours, done_ours, _, _ = env.step(action)
            theirs, r_theirs, done_theirs, _ = ant.step(action)
            obs_diff = max(obs_diff, float(np.abs(ours - theirs).max()))
            reward_diff = max(reward_diff, abs(r_ours - r_theirs))
            done_mismatch += done_ours != done_theirs
            compared += 1
            if done_ours or done_theirs:
                break
    print(f"same initial state and actions, {episodes} episodes, {compared} steps: largest |obs difference| "
          f"{obs_diff:.3g}, largest |reward difference| {reward_diff:.3g}, termination disagreements {done_mismatch}")


# --------------------------------------------------------------------------------------------- images
def render_images(directory: str) -> None:
    """Render the two pictures of the docs (480x360)."""
    os.makedirs(directory, exist_ok=True)
    import matplotlib.pyplot as plt

    ant = gym.make(ANT_ID, render_mode="rgb_array", width=480, height=360)
    ant.reset(seed=2)
    for _ in range(10):
        ant.step(np.zeros(8))
    plt.imsave(os.path.join(directory, "ant_position.png"), ant.render())
    ant.close()
    stairs = gym.make(STAIRS_ID, render_mode="rgb_array", width=480, height=360, camera_id=-1,
                      default_camera_config={"distance": 4.5, "lookat": np.array((1.5, 0.0, 0.9)), "elevation": -10.0,
                                             "azimuth": 90.0})
    stairs.reset(seed=2)
    env = stairs.unwrapped
    qpos = env.init_qpos.copy()
    qpos[0] = env.stair_starts[2] + 0.25  # on the third stair, the right leg lifted towards the fourth
    qpos[1] += float(env.terrain_height(qpos[0]))
    qpos[3:5] = (-0.9, -1.0)  # right thigh forward, knee bent
    env.set_state(qpos, np.zeros(env.model.nv))
    plt.imsave(os.path.join(directory, "stairs.png"), stairs.render())
    stairs.close()


# ----------------------------------------------------------------------------------------------- main
def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200, help="episodes per task and policy")
    parser.add_argument("--authors-repo", default=None, help="git directory of github.com/dibyaghosh/dnc")
    parser.add_argument("--authors-xml", default=None, help="the authors' ant.xml (instead of --authors-repo)")
    parser.add_argument("--images", default=None, help="also render the docs' pictures into this directory")
    parser.add_argument("--stairs-only", action="store_true", help="probe Stairs only (no AntPosition)")
    parser.add_argument("--stair-randomization", choices=("default", "both", *STAIR_RANDOMIZATIONS), default="default",
                        help="Stairs' stair_randomization: the env's default, one value, or both (a row each)")
    args = parser.parse_args()
    if args.stair_randomization == "default":
        stair_modes: list[str | None] = [None]
    else:
        stair_modes = list(STAIR_RANDOMIZATIONS) if args.stair_randomization == "both" else [args.stair_randomization]

    ant_horizon, stairs_horizon = TASKS[ANT_ID][1], TASKS[STAIRS_ID][1]
    success_distance = inspect.signature(AntPositionEnv).parameters["success_distance"].default
    with tempfile.TemporaryDirectory() as workdir:
        xml = None if args.stairs_only else authors_xml(args.authors_repo, args.authors_xml, workdir)
        if xml is not None:
            compare_models(gym.make(ANT_ID).unwrapped.model, mujoco.MjModel.from_xml_path(xml))
            compare_trajectories(xml, episodes=20, steps=ant_horizon)
        elif not args.stairs_only:
            print("note: no --authors-repo / --authors-xml given, so no side-by-side with the authors' model")
        print(f"\n{args.episodes} seeded episodes per row; AntPosition {ant_horizon} steps (progress: closest "
              f"distance to the goal, m), Stairs {stairs_horizon} steps (progress: largest forward progress, m)")
        print(HEADER)
        for name, policy in POLICIES.items():
            if args.stairs_only:
                break
            print(probe_gym(ANT_ID, policy, args.episodes, "distance_to_goal", min).row(f"{ANT_ID} {name}"))
            if xml is not None:
                print(probe_authors(xml, policy, args.episodes, ant_horizon, success_distance).row(f"authors' ant {name}"))
        for mode in stair_modes:
            kwargs = {} if mode is None else {"stair_randomization": mode}
            for name, policy in POLICIES.items():
                label = f"{STAIRS_ID} {name}" + ("" if mode is None else f" ({mode})")
                print(probe_gym(STAIRS_ID, policy, args.episodes, "forward_progress", max, **kwargs).row(label))
    print_stairs_control_cost()
    if args.images is not None:
        render_images(args.images)
        print(f"\nimages written to {args.images}")


def print_stairs_control_cost(samples: int = 200_000) -> None:
    """Per-step control cost of the untrained policy on Stairs: this reading, its closed form, the literal one."""
    rng = np.random.default_rng(0)
    a = np.clip(rng.standard_normal((samples, 6)), -1.0, 1.0)
    closed_form = 0.5e-2 * 6 * (1.0 - 2.0 * np.exp(-0.5) / np.sqrt(2.0 * np.pi))
    print(f"\nStairs control cost per step, untrained policy ({samples} sampled actions): 0.5e-2 * sum(a^2) = "
          f"{0.5e-2 * np.square(a).sum(axis=1).mean():.5f} (closed form {closed_form:.5f}); the literal reading "
          f"0.5 * ||a||_2 would be {0.5 * np.linalg.norm(a, axis=1).mean():.4f}; alive bonus 0.01")


if __name__ == "__main__":
    main()
