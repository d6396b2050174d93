"""How far from its base the Jaco arm can hold a box still in the air, ours and in the authors' model files.

Usage::

    python benchmarks/probe_jaco_holding.py [--poses 50000] [--authors-repo /work/.mirror/dibyaghosh+dnc/repo/.git]

The arm's motors are weak for its mass (gear 5-20, controls clipped to [-1, 1], no gravity compensation:
the authors' ``picker.xml``, ``lob.xml``, ``catch.xml``). For each task's model the script draws poses of
the six arm joints uniformly within their ranges (fingers open, the object parked far away), keeps the
*free-air* poses (no arm geom touching the ground), and calls a pose *holdable* when the static torques at
zero velocity (gravity on the arm plus the weight of the task's object carried at the finger centre,
``J^T m g`` through the three finger links) are within every motor's maximum, gear times the largest
control. It prints per
model, for poses with the finger centre 0.08-0.30 m high (where the holding reward counts a box):

* how many of them are holdable,
* the largest horizontal distance of the finger centre from the base axis among holdable ones (sampled, so
  a lower bound on the true reach), and how many free-air poses were sampled beyond it,
* among poses that reach as far as the nearest box start (``BOX_START_RADIUS``: the box starts 0.51-0.76 m
  from the base axis, the square (0.6, 0.2) +- 0.1), how many were sampled and the smallest of their
  largest motor torque ratios (above 1: no such pose can be held).

The figures are in ``docs/environments_jaco.rst``.
"""

from __future__ import annotations

import argparse
import os
import tempfile

import dnc_envs  # noqa: F401  (registers the tasks)
import gymnasium as gym
import mujoco
import numpy as np
from dnc_envs.jaco_model import ARM_JOINTS, FINGER_BODIES, GRAVITY
from probe_jaco import AUTHORS_FILES, AUTHORS_REPO, extract_authors_assets

HELD_HEIGHTS = (0.08, 0.30)  # m: the finger centre where a held box would be scored
BOX_START_RADIUS = float(np.hypot(0.5, 0.1))  # m: the nearest box start from the base axis
PARKED = (5.0, 5.0, 0.1)  # the object's position while poses are probed: out of every contact


def probe_model(model: mujoco.MjModel, object_mass: float, poses: int, seed: int = 0) -> dict[str, float]:
    """Sample arm poses of ``model`` and measure the static holding margin (see the module docstring)."""
    data = mujoco.MjData(model)
    joints = [model.joint(name) for name in ARM_JOINTS]
    arm = np.array([joint.qposadr[0] for joint in joints])
    arm_dofs = np.array([joint.dofadr[0] for joint in joints])
    motors = [a for a in range(model.nu) if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT]
    max_torque = np.zeros(model.nv)
    for a in motors:
        max_torque[model.jnt_dofadr[model.actuator_trnid[a, 0]]] = model.actuator_gear[a, 0] * model.actuator_ctrlrange[a, 1]
    fingers = [model.body(name).id for name in FINGER_BODIES]
    floor = {g for g in range(model.ngeom) if model.geom_bodyid[g] == 0}
    object_qpos = model.joint(model.body("object").jntadr[0]).qposadr[0]
    low, high = np.array([joint.range for joint in joints]).T
    rng = np.random.default_rng(seed)
    jac = np.zeros((3, model.nv))
    weight = np.array([0.0, 0.0, -object_mass * GRAVITY])
    centres, ratios, free = np.zeros((poses, 3)), np.zeros(poses), np.zeros(poses, bool)
    for i in range(poses):
        data.qpos[:] = model.qpos0
        data.qpos[arm] = rng.uniform(low, high)
        data.qpos[object_qpos:object_qpos + 3] = PARKED
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        centre = data.subtree_com[fingers].mean(axis=0)
        torque = data.qfrc_bias.copy()  # gravity alone at zero velocity
        for body in fingers:  # the object's weight, shared by the three finger links
            mujoco.mj_jac(model, data, jac, None, centre, body)
            torque -= jac.T @ weight / len(fingers)
        centres[i] = centre
        ratios[i] = np.max(np.abs(torque[arm_dofs]) / max_torque[arm_dofs])
        free[i] = not any(data.contact.geom[c, 0] in floor or data.contact.geom[c, 1] in floor
                          for c in range(data.ncon))
    radius = np.linalg.norm(centres[:, :2], axis=1)
    lifted = free & (centres[:, 2] >= HELD_HEIGHTS[0]) & (centres[:, 2] <= HELD_HEIGHTS[1])
    holdable = lifted & (ratios <= 1.0)
    reach = radius[holdable].max() if holdable.any() else float("nan")
    result = {"lifted": lifted.sum(), "holdable": holdable.sum(), "reach": reach,
              "beyond": (lifted & (radius > reach)).sum()}
    at_box = lifted & (radius >= BOX_START_RADIUS)
    result["at box"] = at_box.sum()
    result["min ratio at box"] = ratios[at_box].min() if at_box.any() else float("nan")
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--poses", type=int, default=50_000)
    parser.add_argument("--authors-repo", default=AUTHORS_REPO, help="git directory of github dibyaghosh/dnc")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        assets = extract_authors_assets(args.authors_repo, folder)
        print(f"{'task':12s} {'model':8s} {'lifted':>7s} {'holdable':>9s} {'reach m':>8s} {'beyond':>7s} "
              f"{'at box':>7s} {'min ratio there':>16s}")
        for env_id, file in AUTHORS_FILES.items():
            ours = gym.make(env_id).unwrapped.model
            mass = float(ours.body("object").mass[0])
            models = {"ours": ours, "authors": mujoco.MjModel.from_xml_path(os.path.join(assets, file))}
            for name, model in models.items():
                r = probe_model(model, mass, args.poses)
                print(f"{env_id:12s} {name:8s} {r['lifted']:7d} {r['holdable']:9d} {r['reach']:8.3f} {r['beyond']:7d} "
                      f"{r['at box']:7d} {r['min ratio at box']:16.2f}")
    print(f"\nobject mass: Picking and Lobbing box, Catching ball; poses with the finger centre {HELD_HEIGHTS} m high,"
          " no arm geom on the ground; ratio = largest |static torque| / motor maximum (> 1: cannot hold)")


if __name__ == "__main__":
    main()
