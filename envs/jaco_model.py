"""The Kinova Jaco arm as the authors simulated it, built with :class:`mujoco.MjSpec`.

The kinematic tree, inertials, joint ranges and defaults are those of the MuJoCo 1.31 model-library arm
that the authors' ``dnc/envs/assets/{picker,lob,catch}.xml`` use (numbers are facts; their files are not
copied). Their STL meshes are replaced by the meshes dm-control installs (``dm_control/third_party/kinova``),
which are the same Kinova parts: placed in the authors' link frames by a rotation about each joint axis,
their convex hulls match the authors' within 3 mm on the base and links 1, 3, 4 and 5 and within about
1 cm on link 2 and the hand (``docs/environments_jaco.rst``). The authors' fingers are single links, while
dm-control's have two; each finger is therefore a capsule sized to the authors' finger.

World frame (the authors'): the ground plane is z = 0, the arm's base body stands at (0, 0, 0.25) on a
capsule pedestal, and +x points from the arm towards the box, the lobbing goal and the ball's thrower.
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco

#: the authors' option: 0.01 s Euler steps with 10 solver iterations and g = 9.8
TIMESTEP = 0.01
GRAVITY = 9.8
SOLVER_ITERATIONS = 10
#: the authors' defaults: every joint limited, damping 0.5, armature 0.01; every geom's contact margin 1 mm
JOINT_DAMPING = 0.5
JOINT_ARMATURE = 0.01
GEOM_MARGIN = 0.001
#: height of the arm's base body above the ground (it stands on a capsule pedestal)
BASE_HEIGHT = 0.25
#: each finger hinge enters the finger tendon with this coefficient
FINGER_TENDON_COEF = 0.1
ARM_JOINTS = tuple(f"jaco_joint_{i}" for i in range(1, 7))
FINGER_JOINTS = tuple(f"jaco_joint_finger_{i}" for i in range(1, 4))
FINGER_BODIES = tuple(f"jaco_link_finger_{i}" for i in range(1, 4))
ACTION_DIM = len(ARM_JOINTS) + 1

_DARK = (0.07, 0.07, 0.1, 1.0)
_HAND = (0.13, 0.13, 0.13, 1.0)
_LIGHT = (0.7, 0.7, 0.7, 1.0)


@dataclass(frozen=True)
class Inertial:
    """A body's mass properties (the authors' ``<inertial>``)."""

    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    mass: float
    diaginertia: tuple[float, float, float]


@dataclass(frozen=True)
class Link:
    """One body of the arm: its frame in the parent, its hinge and its mass properties.

    ``mesh`` names the dm-control mesh drawn (and collided) in this body and ``mesh_turn`` the rotation
    (degrees, about the body's z axis, the joint axis) that places it in the authors' frame; a link without
    a mesh is a finger, drawn as a capsule.
    """

    name: str
    parent: str
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    inertial: Inertial
    joint: str | None = None
    axis: tuple[float, float, float] = (0.0, 0.0, -1.0)
    range: tuple[float, float] = (-0.698132, 0.698132)
    ref: float = 0.0
    mesh: str | None = None
    mesh_turn: float = 0.0


_WRIST = Inertial((0.00914824, 4.53141e-08, -0.0370941), (0.971237, -1.92989e-05, -0.238115, 3.23646e-05), 0.227408,
                  (0.000176463, 0.00017225, 0.000108303))
_FINGER = Inertial((0.0485761, -0.000715511, 2.09499e-08), (0.507589, 0.507348, 0.492543, 0.492294), 0.0379077,
                   (4.00709e-05, 4.00528e-05, 2.156e-06))

#: the authors' tree, root first. Joint 5's reference angle -2.8 is also its initial angle (qpos0), which
#: lies outside its range [-0.698, 0.698]: at every reset the limit pushes the wrist back into range, as in
#: the authors' simulation.
JACO_LINKS: tuple[Link, ...] = (
    Link("jaco_link_base", "world", (0.0, 0.0, BASE_HEIGHT), (1.0, 0.0, 0.0, 0.0),
         Inertial((-3.14012e-08, 0.000451919, 0.0770704), (1.0, -0.000920048, 6.51183e-06, 5.62643e-05), 0.787504,
                  (0.00187445, 0.00186316, 0.000676952)), mesh="base", mesh_turn=180.0),
    Link("jaco_link_1", "jaco_link_base", (0.0, 0.0, 0.1535), (0.0, 0.0, 1.0, 0.0),
         Inertial((-1.14317e-06, 0.0102141, -0.0637045), (0.702792, 0.0778988, -0.0778994, 0.702813), 0.613151,
                  (0.00149348, 0.00144012, 0.000401632)),
         joint="jaco_joint_1", range=(-0.5, 0.5), mesh="shoulder", mesh_turn=180.0),
    Link("jaco_link_2", "jaco_link_1", (0.0, 0.0, -0.1185), (0.0, 0.0, 0.707107, 0.707107),
         Inertial((0.206657, -1.55187e-07, -0.030675), (1.0, 0.0, 0.0, 0.0), 1.85031, (0.0402753, 0.0398125, 0.00121953)),
         joint="jaco_joint_2", axis=(0.0, 0.0, 1.0), range=(-1.5, 0.7), mesh="arm", mesh_turn=90.0),
    Link("jaco_link_3", "jaco_link_2", (0.41, 0.0, 0.0), (0.0, 0.707107, 0.707107, 0.0),
         Inertial((0.0847979, -1.18469e-07, -0.020283), (2.33799e-05, 0.694869, 1.96996e-05, 0.719136), 0.70372,
                  (0.00386732, 0.00373181, 0.000358773)),
         joint="jaco_joint_3", mesh="forearm", mesh_turn=-90.0),
    Link("jaco_link_4", "jaco_link_3", (0.207, 0.0, -0.01125), (0.0, 0.707107, 0.0, -0.707107), _WRIST,
         joint="jaco_joint_4", mesh="wrist", mesh_turn=90.0),
    Link("jaco_link_5", "jaco_link_4", (0.0343, 0.0, -0.06588), (0.887011, 0.0, -0.461749, 0.0), _WRIST,
         joint="jaco_joint_5", ref=-2.8, mesh="wrist", mesh_turn=90.0),
    Link("jaco_link_hand", "jaco_link_5", (0.0343, 0.0, -0.06588), (0.627211, -0.326506, -0.326506, 0.627211),
         Inertial((0.0036132, -6.2241e-05, -0.0583749), (0.669114, -0.237618, -0.23799, 0.66271), 0.58074,
                  (0.000817146, 0.000671192, 0.000606807)),
         joint="jaco_joint_6", mesh="hand_3finger_main", mesh_turn=90.0),
    Link("jaco_link_finger_1", "jaco_link_hand", (-0.03978, 0.0, -0.10071), (-0.414818, -0.329751, -0.663854, 0.52772),
         _FINGER, joint="jaco_joint_finger_1", axis=(0.0, 0.0, 1.0), range=(0.0, 0.698132)),
    Link("jaco_link_finger_2", "jaco_link_hand", (0.03569, -0.0216, -0.10071), (0.625248, -0.567602, 0.434845, 0.312735),
         _FINGER, joint="jaco_joint_finger_2", axis=(0.0, 0.0, 1.0), range=(0.0, 0.698132)),
    Link("jaco_link_finger_3", "jaco_link_hand", (0.03569, 0.0216, -0.10071), (0.561254, -0.620653, 0.321748, 0.443014),
         _FINGER, joint="jaco_joint_finger_3", axis=(0.0, 0.0, 1.0), range=(0.0, 0.698132)),
)
#: the authors' finger reaches from 5 mm behind its hinge to 11.4 cm in front, 2 cm thick: a capsule along x
FINGER_CAPSULE = {"fromto": (0.005, 0.0, 0.0, 0.104, 0.0, 0.0), "radius": 0.01}
#: the authors' pedestal under the base body
PEDESTAL_CAPSULE = {"pos": (0.0, 0.0, -0.125), "radius": 0.045, "half_length": 0.125}
#: the palm's light-grey insert, drawn only (it lies inside the hand's hull)
_HAND_INSERT = "hand_3finger_insert"


def kinova_mesh_dir() -> str:
    """The folder of dm-control's installed Kinova meshes (read, never copied)."""
    import dm_control

    return os.path.join(os.path.dirname(dm_control.__file__), "third_party", "kinova", "meshes_decimated")


def _turn_quat(degrees: float) -> list[float]:
    """Quaternion of a rotation by ``degrees`` about z."""
    half = math.radians(degrees) / 2
    return [math.cos(half), 0.0, 0.0, math.sin(half)]


def new_scene(name: str, ground_half_size: float = 4.0) -> mujoco.MjSpec:
    """An empty world with the authors' physics options, a light and the ground plane at z = 0.

    :param name: the model's name
    :param ground_half_size: drawn half-size of the ground (m); the plane collides everywhere
    :return: the spec, to which the task adds its objects and the arm
    """
    spec = mujoco.MjSpec()
    spec.modelname = name
    spec.compiler.degree = False
    spec.option.timestep = TIMESTEP
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_EULER
    spec.option.gravity = [0.0, 0.0, -GRAVITY]
    spec.option.iterations = SOLVER_ITERATIONS
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.75, 0.82, 0.9], rgb2=[0.35, 0.4, 0.5], width=256, height=256)
    spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                     rgb1=[0.72, 0.74, 0.76], rgb2=[0.6, 0.62, 0.65], width=256, height=256)
    spec.add_material(name="ground", textures=["", "grid"], texrepeat=[16, 16], reflectance=0.05)
    spec.worldbody.add_light(pos=[1.0, 1.0, 3.0], dir=[-0.3, -0.3, -1.0], diffuse=[0.9, 0.9, 0.9])
    spec.worldbody.add_light(pos=[-1.0, -1.5, 2.5], dir=[0.3, 0.5, -1.0], diffuse=[0.3, 0.3, 0.3])
    add_geom(spec.worldbody, name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[ground_half_size, ground_half_size, 1.0],
             material="ground", conaffinity=1)
    return spec


def add_geom(body: mujoco.MjsBody, contype: int = 1, conaffinity: int = 0, **attributes) -> mujoco.MjsGeom:
    """Add a geom with the authors' contact margin (by default one that hits the ground and objects only).

    The authors' arm geoms have contype 1 and conaffinity 0: they collide with the ground and the objects
    (conaffinity 1) but never with each other.
    """
    return body.add_geom(contype=contype, conaffinity=conaffinity, margin=GEOM_MARGIN, **attributes)


def add_limited_joint(body: mujoco.MjsBody, name: str, axis: Sequence[float], range_: Sequence[float], ref: float = 0.0,
              **attributes) -> mujoco.MjsJoint:
    """Add a limited joint (a hinge unless ``type=`` says otherwise) with the authors' damping and armature."""
    attributes.setdefault("damping", JOINT_DAMPING)
    return body.add_joint(name=name, axis=list(axis), range=list(range_), ref=ref, limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                          armature=JOINT_ARMATURE, **attributes)


def add_free_body(spec: mujoco.MjSpec, name: str, pos: Sequence[float], **geom: object) -> mujoco.MjsBody:
    """Add a free body (the box or the ball) with one geom that collides with the arm, the ground and walls.

    :param spec: the scene
    :param name: name of the body; its joint is ``<name>_joint`` and its geom ``geom_<name>``
    :param pos: initial position (m)
    :param geom: the geom's type, size and mass or density
    """
    body = spec.worldbody.add_body(name=name, pos=list(pos))
    # the authors' free joints are unlimited, undamped and without armature
    body.add_freejoint(name=f"{name}_joint")
    add_geom(body, name=f"geom_{name}", conaffinity=1, **geom)
    return body


def add_jaco(spec: mujoco.MjSpec, base_collides: bool = True) -> None:
    """Add the arm, its finger tendon and no actuators (see :func:`add_motors`) to a scene.

    :param spec: the scene from :func:`new_scene`
    :param base_collides: whether the base and pedestal collide with objects (the authors' ``lob.xml`` turns
        them off so a box may pass through them)
    """
    folder = kinova_mesh_dir()
    for mesh in {link.mesh for link in JACO_LINKS if link.mesh} | {_HAND_INSERT}:
        spec.add_mesh(name=mesh, file=os.path.join(folder, f"{mesh}.stl"))
    bodies = {"world": spec.worldbody}
    for link in JACO_LINKS:
        body = bodies[link.parent].add_body(name=link.name, pos=list(link.pos), quat=list(link.quat))
        bodies[link.name] = body
        body.explicitinertial = True
        body.mass = link.inertial.mass
        body.ipos = list(link.inertial.pos)
        body.iquat = list(link.inertial.quat)
        body.inertia = list(link.inertial.diaginertia)
        if link.joint is not None:
            add_limited_joint(body, link.joint, link.axis, link.range, ref=link.ref)
        _add_link_geoms(body, link, base_collides)
    tendon = spec.add_tendon(name="finger")
    for joint in FINGER_JOINTS:
        tendon.wrap_joint(joint, FINGER_TENDON_COEF)


def _add_link_geoms(body: mujoco.MjsBody, link: Link, base_collides: bool) -> None:
    """The link's mesh (drawn and collided, like the authors' one mesh geom per link) or finger capsule."""
    contype = 1 if (base_collides or link.joint is not None) else 0
    mesh = mujoco.mjtGeom.mjGEOM_MESH
    if link.mesh is None:
        add_geom(body, type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=list(FINGER_CAPSULE["fromto"]),
                 size=[FINGER_CAPSULE["radius"], 0.0, 0.0], rgba=list(_LIGHT))
        return
    rgba = _HAND if link.joint == ARM_JOINTS[-1] else _DARK
    add_geom(body, contype=contype, type=mesh, meshname=link.mesh, quat=_turn_quat(link.mesh_turn), rgba=list(rgba))
    if link.joint is None:
        p = PEDESTAL_CAPSULE
        add_geom(body, contype=contype, type=mujoco.mjtGeom.mjGEOM_CAPSULE, pos=list(p["pos"]),
                 size=[p["radius"], p["half_length"], 0.0], rgba=list(_DARK))
    elif link.joint == ARM_JOINTS[-1]:
        add_geom(body, contype=0, type=mesh, meshname=_HAND_INSERT, quat=_turn_quat(link.mesh_turn), rgba=list(_LIGHT))


def add_motors(spec: mujoco.MjSpec, gears: Sequence[float]) -> None:
    """Add the authors' seven torque motors: one per arm joint and one on the finger tendon, controls in [-1, 1].

    :param spec: a scene with the arm
    :param gears: the seven gears (joints 1-6, finger tendon); the task files use different ones
    """
    if len(gears) != ACTION_DIM:
        raise ValueError(f"gears must give {ACTION_DIM} values (joints 1-6, fingers), got {len(gears)}")
    targets = [(joint, mujoco.mjtTrn.mjTRN_JOINT) for joint in ARM_JOINTS] + [("finger", mujoco.mjtTrn.mjTRN_TENDON)]
    for (target, transmission), gear in zip(targets, gears, strict=True):
        motor = spec.add_actuator(name=f"A{target}", target=target, trntype=transmission)
        motor.set_to_motor()
        motor.gear[0] = gear
        motor.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        motor.ctrlrange = [-1.0, 1.0]
