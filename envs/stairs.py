"""Stairs: a planar biped climbs randomised stairs (Ghosh et al., ICLR 2018, Appendix B).

The authors never released this task; the paper's text is the specification, read with the authors'
conventions (their Ant's control cost). The robot is Gymnasium's installed ``walker2d_v5.xml`` with stair
bodies added through ``MjSpec`` once, at construction. Each reset draws a new staircase and moves/resizes
those bodies in place (no recompilation), updating every quantity the collision pipeline precomputed at
compile time. See ``docs/environments_locomotion.rst`` for the formulas and every design choice.

The task is defined once, over a batch of simulations, by :class:`StairsTask` (stair layouts, reset
sampling, observation, reward, termination, info), from plain functions of state arrays and of the
layouts (:func:`terrain_height`, :func:`stairs_observation`, :func:`stairs_reward_terms`,
:func:`stairs_healthy`). :class:`StairsEnv` is one slot of it on its own ``MjData``;
``dnc_envs.make_batched_vec_env("Stairs-v0", n)`` runs ``n`` slots, each with its own staircase.
"""

from __future__ import annotations

import inspect
from typing import Any

import mujoco
import numpy as np
from gymnasium import utils
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
from gymnasium.spaces import Box

from .simulation import Readout, Simulation
from .task import EVERY, Columns, Records, Slots, Task, TaskEnv, uniform
from .validation import check_horizon, check_interval, check_scalar, render_kwargs

#: Gymnasium's walker model (RK4, 0.002 s), stepped 4 times per env step as in Walker2d-v5
WALKER_XML = "walker2d_v5.xml"
FRAME_SKIP = 4
#: x offsets (metres, relative to the torso) of the 25 terrain-height samples: 0.5 m behind to 1 m ahead
TERRAIN_OFFSETS = np.linspace(-0.5, 1.0, 25)
#: x of the first stair's front edge; the walker starts at x = 0 with its toes at about x = 0.26
FIRST_STAIR_X = 0.3
#: length of the flat landing after the last stair (long enough that no episode reaches its end)
LANDING_LENGTH = 50.0
#: half-width (y) of the stair boxes; the walker is planar, this is only for the picture
STAIR_HALF_WIDTH = 1.0
#: the healthy-height reference is the terrain this far behind the torso (the lower of the two stairs a
#: walker straddles, since the stairs only go up)
HEALTH_LOOKBACK = 0.3
#: Walker2d-v5's clip of the observed velocities
VELOCITY_CLIP = 10.0
#: values of ``stair_randomization``: one rise and one tread per episode (the paper's "on each trajectory"),
#: or a rise and a tread drawn for every stair
STAIR_RANDOMIZATIONS = ("trajectory", "stair")

STAIRS_CAMERA_CONFIG: dict[str, Any] = {
    "trackbodyid": 1,
    "distance": 5.0,
    "lookat": np.array((0.0, 0.0, 1.0)),
    "elevation": -15.0,
    "azimuth": 90.0,
}

#: x offsets (relative to the torso) of every terrain lookup of a step: under the torso, the health
#: reference behind it, then the 25 observed samples
TERRAIN_LOOKUP = np.concatenate(([0.0, -HEALTH_LOOKBACK], TERRAIN_OFFSETS))
_PROPRIO_SIZE = 17  # torso height above terrain, 7 angles, 9 clipped velocities
_HEIGHTS_START = _PROPRIO_SIZE
_OBS_SIZE = _PROPRIO_SIZE + len(TERRAIN_OFFSETS)

# Gymnasium Walker2d-v5 arguments users may carry over, and why this task refuses them.
_WALKER_V5_HINTS = {
    "healthy_reward": "the paper's 0.01 alive bonus is the argument alive_bonus",
    "terminate_when_unhealthy": "the episode always ends when the walker falls",
    "exclude_current_positions_from_observation": "x is never observed: the terrain samples locate the walker",
    "xml_file": "the model is Gymnasium's walker2d_v5.xml plus the stairs",
    "frame_skip": "the control step is Walker2d-v5's 4 x 0.002 s",
}


def terrain_height(x: np.ndarray | float, edges: np.ndarray, edge_values: np.ndarray) -> np.ndarray:
    """
    Height of the terrain surface (floor, stair top or landing) at world x, from one stair layout.

    :param x: world x coordinate(s) in metres, any shape
    :param edges: increasing x of every stair's front edge, then the landing's far end (e,)
    :param edge_values: terrain height left of the first edge, between consecutive edges and past the last
        (e + 1,)
    :return: terrain height(s) in metres, the shape of ``x``
    """
    return edge_values[edges.searchsorted(x, side="right")]


def terrain_lookup(qpos: np.ndarray, edges: np.ndarray, edge_values: np.ndarray) -> np.ndarray:
    """
    Terrain heights a step needs, at the torso's x plus each of :data:`TERRAIN_LOOKUP`, for a batch of slots.

    :param qpos: walker joint positions (k, nq); ``qpos[:, 0]`` is the torso's x
    :param edges: each slot's layout edges (k, e), see :func:`terrain_height`
    :param edge_values: each slot's layout heights (k, e + 1), see :func:`terrain_height`
    :return: (k, 27): under the torso, ``HEALTH_LOOKBACK`` behind it, then the 25 samples (m)
    """
    x = qpos[:, :1] + TERRAIN_LOOKUP
    # one binary search per slot: cheaper than comparing every lookup with every edge up to ~32 slots
    return np.array([terrain_height(row, e, v) for row, e, v in zip(x, edges, edge_values)]).reshape(x.shape)


def stairs_observation(qpos: np.ndarray, qvel: np.ndarray, terrain: np.ndarray) -> np.ndarray:
    """
    The 42-entry observation from state arrays (any leading batch axes).

    :param qpos: walker joint positions (..., 9): rootx, rootz, rooty (pitch), then the 6 joint angles
    :param qvel: walker joint velocities (..., 9)
    :param terrain: the step's terrain lookups (..., 27), see :func:`terrain_lookup`
    :return: torso height above the terrain under it, pitch and joint angles, clipped velocities, and the
        25 terrain samples relative to the terrain under the torso (..., 42)
    """
    ground = terrain[..., :1]
    # Walker2d-v5's velocity clip, as two bounds (np.clip costs more per call)
    velocity = np.minimum(np.maximum(qvel[..., :9], -VELOCITY_CLIP), VELOCITY_CLIP)
    return np.concatenate((qpos[..., 1:2] - ground, qpos[..., 2:9], velocity, terrain[..., 2:] - ground), axis=-1)


def stairs_reward_terms(
    x_velocity: np.ndarray | float,
    action: np.ndarray,
    forward_reward_weight: float,
    ctrl_cost_weight: float,
    alive_bonus: float,
) -> dict[str, np.ndarray | float]:
    """
    The reward terms (any leading batch axes); the reward is their sum.

    :param x_velocity: torso x displacement over the step divided by the step's duration (m/s)
    :param action: the action clipped to [-1, 1] (..., 6)
    :param forward_reward_weight: weight of ``v_x``
    :param ctrl_cost_weight: weight of ``sum(a^2)`` (0.5 * 1e-2, the authors' reading of "0.01 ||a||")
    :param alive_bonus: constant paid every step
    :return: ``reward_forward``, ``reward_ctrl`` (<= 0) and ``reward_alive`` (the constant, broadcast in a sum)
    """
    return {
        "reward_forward": forward_reward_weight * x_velocity,
        "reward_ctrl": -ctrl_cost_weight * np.square(action).sum(axis=-1),
        "reward_alive": alive_bonus,
    }


def stairs_healthy(
    qpos: np.ndarray,
    terrain: np.ndarray,
    healthy_z_range: tuple[float, float],
    healthy_angle_range: tuple[float, float],
) -> np.ndarray:
    """
    Walker2d's health check measured from the terrain instead of the floor (any leading batch axes).

    :param qpos: walker joint positions (..., 9)
    :param terrain: the step's terrain lookups (..., 27), see :func:`terrain_lookup`; the torso height is
        measured from the terrain ``HEALTH_LOOKBACK`` behind the torso
    :param healthy_z_range: open interval of allowed torso heights above that ground (m)
    :param healthy_angle_range: open interval of allowed torso pitch (rad)
    :return: True where the walker has not fallen
    """
    z_rel = qpos[..., 1] - terrain[..., 1]
    angle = qpos[..., 2]
    return (
        (healthy_z_range[0] < z_rel) & (z_rel < healthy_z_range[1])
        & (healthy_angle_range[0] < angle) & (angle < healthy_angle_range[1])
    )


def stairs_climbed(rear_foot_x: np.ndarray | float, stair_starts: np.ndarray) -> np.ndarray:
    """
    :param rear_foot_x: x of the rear foot (the lesser of the two foot capsule centres) (...)
    :param stair_starts: x of every stair's front edge (..., n_stairs)
    :return: number of stairs whose front edge the rear foot has passed (...)
    """
    return np.sum(stair_starts <= np.asarray(rear_foot_x)[..., None], axis=-1)


def check_stair_randomization(value: str) -> str:
    """
    :param value: a ``stair_randomization`` argument
    :return: the value, one of :data:`STAIR_RANDOMIZATIONS`
    :raises ValueError: naming the allowed values otherwise
    """
    if not isinstance(value, str) or value not in STAIR_RANDOMIZATIONS:
        raise ValueError(
            f"stair_randomization must be 'trajectory' (one rise and one tread per episode) or 'stair' (a rise and "
            f"a tread drawn for each stair), got {value!r}."
        )
    return value


def _context_indices(
    height_range: tuple[float, float], length_range: tuple[float, float], margin: float
) -> tuple[tuple[int, ...], tuple[tuple[int, float], tuple[int, float]]]:
    """
    Observation indices carrying the stair layout at reset, and the 2x2 grid on the first two stairs.

    :param height_range: stair rise range (metres)
    :param length_range: stair length range (metres)
    :param margin: slack for the reset noise on the walker's x position (metres)
    :return: (context_features, context_grid)
    """
    on_stairs = np.flatnonzero(FIRST_STAIR_X + margin < TERRAIN_OFFSETS)
    features = tuple(int(_HEIGHTS_START + k) for k in on_stairs)
    # samples that lie on stair 1, and on stair 2, whatever lengths are drawn
    first = on_stairs[TERRAIN_OFFSETS[on_stairs] < FIRST_STAIR_X + length_range[0] - margin]
    lo2, hi2 = FIRST_STAIR_X + length_range[1] + margin, FIRST_STAIR_X + 2 * length_range[0] - margin
    second = np.flatnonzero((lo2 < TERRAIN_OFFSETS) & (hi2 > TERRAIN_OFFSETS))
    k1 = int(first[len(first) // 2]) if len(first) else int(on_stairs[0])
    k2 = int(second[-1]) if len(second) else len(TERRAIN_OFFSETS) - 1  # fallback: the farthest sample
    mid = 0.5 * (height_range[0] + height_range[1])
    # stair 2's sample shows its top h1 + h2, whose median is twice the range centre
    grid = ((_HEIGHTS_START + k1, mid), (_HEIGHTS_START + k2, 2.0 * mid))
    return features, grid


_DEFAULT_CONTEXT = _context_indices((0.05, 0.25), (0.5, 0.6), 5e-3 + 1e-3)


def layout_edges(heights: np.ndarray, lengths: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """
    Where the stairs of k layouts begin and how high they are, as :func:`terrain_lookup` reads them.

    :param heights: rise of each stair (k, n_stairs) (m)
    :param lengths: tread length of each stair (k, n_stairs) (m)
    :return: the front edges of the stairs and of the landing (k, n_stairs + 1), the stairs' tops (k, n_stairs),
        and the layouts' ``edges`` (k, n_stairs + 1) and ``edge_values`` (k, n_stairs + 2)
    """
    k = heights.shape[1]
    starts = np.empty((len(heights), k + 1))
    starts[:, 0] = 0.0
    np.cumsum(lengths, axis=1, out=starts[:, 1:])
    starts += FIRST_STAIR_X
    tops = np.cumsum(heights, axis=1)
    edges = starts.copy()
    edges[:, k] += LANDING_LENGTH
    edge_values = np.zeros((len(heights), k + 2))  # the floor (0) before the first edge and past the landing
    edge_values[:, 1:-1] = tops
    return starts, tops, edges, edge_values


class StairLayouts:
    """
    Where each slot's stairs are, and how to write a staircase into a model without recompiling it.

    Collision detection uses each geom's bounding sphere (``geom_rbound``) and box (``geom_aabb``) and the
    body's bounding-volume tree (``bvh_aabb``), all computed at compile time, so a new layout writes all of
    them (see :meth:`StairsEnv._build_spec` for the stair body).

    :param model: the compiled walker-plus-stairs model
    :param n: number of slots
    :param n_stairs: number of stairs
    """

    def __init__(self, model: mujoco.MjModel, n: int, n_stairs: int) -> None:
        self._n_stairs = n_stairs
        names = [f"stair_{i}" for i in range(n_stairs)] + ["landing"]
        self._geoms = np.array([model.geom(f"{name}_geom").id for name in names])
        body = model.body("stairs").id
        # the refit writes world-frame boxes, valid only if the body's inertial frame is the world frame
        assert np.allclose(model.body_ipos[body], 0) and np.allclose(model.body_iquat[body], [1, 0, 0, 0])
        adr, num = model.body_bvhadr[body], model.body_bvhnum[body]
        self._bvh_nodes = np.arange(adr, adr + num)
        # A node's box is the union of its two children's (a leaf's: its stair geom's box). Group the inner
        # nodes by depth, so that a refit computes a whole level, every slot at once, from the level below.
        child = model.bvh_child[adr : adr + num]  # indices relative to the body's first node; -1 at leaves
        position = {int(geom): k for k, geom in enumerate(self._geoms)}
        leaves = np.flatnonzero(child[:, 0] < 0)
        self._leaf_nodes = leaves
        self._leaf_geoms = np.array([position[int(model.bvh_nodeid[adr + node])] for node in leaves])
        inner = np.flatnonzero(child[:, 0] >= 0)
        assert (child[inner] > inner[:, None]).all()  # MuJoCo lists a node before its children
        depth = np.zeros(num, dtype=np.int64)
        for node in inner:
            depth[child[node]] = depth[node] + 1
        #: (nodes, their two children) per depth, deepest first
        self._levels = [(inner[depth[inner] == d], child[inner[depth[inner] == d]].T)
                        for d in sorted(set(depth[inner].tolist()), reverse=True)]
        self.heights = np.zeros((n, n_stairs))
        self.lengths = np.zeros((n, n_stairs))
        self.starts = np.zeros((n, n_stairs))
        #: terrain(x) = edge_values[number of edges <= x]: floor, each stair top, floor past the landing
        self.edges = np.zeros((n, n_stairs + 1))
        self.edge_values = np.zeros((n, n_stairs + 2))

    def install(self, slots: np.ndarray, heights: np.ndarray, lengths: np.ndarray, sim: Simulation | None) -> None:
        """
        Make staircases the slots' layouts, and write them into the slots' models (the caller forwards after).

        :param slots: the slots (k,)
        :param heights: rise of each stair (k, n_stairs) (metres)
        :param lengths: tread length of each stair (k, n_stairs) (metres)
        :param sim: the simulation whose models get the stairs; None to set the layouts only (they must then
            already be the models', as the compiled mid-range stairs are)
        """
        k = self._n_stairs
        starts, tops, self.edges[slots], self.edge_values[slots] = layout_edges(heights, lengths)
        self.heights[slots], self.lengths[slots], self.starts[slots] = heights, lengths, starts[:, :k]
        if sim is None:
            return
        # one box per stair and one for the landing, from the floor up to their tops; zero-height boxes are
        # invalid, so a 0.1 mm sliver stands in for a flat stair
        half = np.empty((len(slots), k + 1, 3))
        half[:, :k, 0], half[:, k, 0] = lengths / 2, LANDING_LENGTH / 2
        half[:, :, 1] = STAIR_HALF_WIDTH
        half[:, :k, 2] = np.maximum(tops / 2, 5e-5)
        half[:, k, 2] = half[:, k - 1, 2]
        center = np.zeros((len(slots), k + 1, 3))
        center[:, :, 0] = starts + half[:, :, 0]
        center[:, :, 2] = half[:, :, 2]
        aabb = np.zeros((len(slots), k + 1, 6))
        aabb[:, :, 3:] = half
        geoms = self._geoms
        sim.set_model_field(slots, "geom_pos", geoms, center)
        sim.set_model_field(slots, "geom_size", geoms, half)
        sim.set_model_field(slots, "geom_rbound", geoms, np.sqrt(np.einsum("sij,sij->si", half, half)))
        sim.set_model_field(slots, "geom_aabb", geoms, aabb)
        sim.set_model_field(slots, "bvh_aabb", self._bvh_nodes, self._refit_bvh(center, half))

    def _refit_bvh(self, center: np.ndarray, half: np.ndarray) -> np.ndarray:
        """
        The stair body's bounding-volume trees for moved/resized geoms (same tree topology), for k slots.

        :param center: centres of the stair geoms (k, n_stairs + 1, 3)
        :param half: half-sizes of the stair geoms (k, n_stairs + 1, 3)
        :return: ``bvh_aabb`` rows (centre, half-size) of the body's nodes (k, nodes, 6)
        """
        # node-major (nodes, k, 6), so that a level's children are whole blocks of rows; each box as (lo, -hi),
        # so that one minimum unites both corners (negation is exact)
        bounds = np.empty((len(self._bvh_nodes), len(center), 6))
        leaves = (center - half)[:, self._leaf_geoms], -(center + half)[:, self._leaf_geoms]
        bounds[self._leaf_nodes] = np.concatenate(leaves, axis=-1).transpose(1, 0, 2)
        for nodes, (first, second) in self._levels:
            bounds[nodes] = np.minimum(bounds[first], bounds[second])
        lo, hi = bounds[..., :3], -bounds[..., 3:]
        return np.concatenate(((lo + hi) / 2, (hi - lo) / 2), axis=-1).transpose(1, 0, 2)

    def terrain(self, slots: Slots, qpos: np.ndarray) -> np.ndarray:
        """:func:`terrain_lookup` of some slots, (k, 27), from their positions (k, nq)."""
        return terrain_lookup(qpos, self.edges[slots], self.edge_values[slots])


class StairsTask(Task):
    """
    Stairs over a batch of slots, each with its own staircase (see :class:`StairsEnv` for the task).

    :param model: the compiled model (:meth:`StairsEnv._initialize_simulation`)
    :param n: number of slots
    :param n_stairs: number of stairs
    :param height_range: (low, high) rise of each stair (m)
    :param length_range: (low, high) tread length of each stair (m)
    :param success_stairs: success once the rear foot is past this many stair edges
    :param forward_reward_weight: weight of ``v_x``
    :param ctrl_cost_weight: weight of ``sum(a^2)``
    :param alive_bonus: constant paid every step
    :param healthy_z_range: allowed torso height above the terrain behind it (m)
    :param healthy_angle_range: allowed torso pitch (rad)
    :param reset_noise_scale: half-width of the uniform noise on the initial qpos and qvel
    :param stair_randomization: ``"trajectory"`` (one rise and one tread for every stair of an episode) or
        ``"stair"`` (a rise and a tread drawn for each stair)
    """

    readout = Readout(frame_skip=FRAME_SKIP, fields=("geom_xpos",))
    obs_size = _OBS_SIZE
    episode_attributes = ("stair_heights", "stair_lengths", "stair_starts")

    def __init__(
        self,
        model: mujoco.MjModel,
        n: int,
        n_stairs: int,
        height_range: tuple[float, float],
        length_range: tuple[float, float],
        success_stairs: int,
        forward_reward_weight: float,
        ctrl_cost_weight: float,
        alive_bonus: float,
        healthy_z_range: tuple[float, float],
        healthy_angle_range: tuple[float, float],
        reset_noise_scale: float,
        stair_randomization: str = "trajectory",
    ) -> None:
        super().__init__(model, n)
        self._n_stairs = n_stairs
        self._per_stair = check_stair_randomization(stair_randomization) == "stair"
        # rises, treads (one each per trajectory, or per stair), the qpos noise, the qvel noise
        self.start_draws = 2 * (n_stairs if self._per_stair else 1) + self.nq + self.nv
        self._height_range, self._length_range = height_range, length_range
        self._success_stairs = success_stairs
        self._forward_reward_weight = forward_reward_weight
        self._ctrl_cost_weight = ctrl_cost_weight
        self._alive_bonus = np.full(n, alive_bonus)
        self._healthy_z_range, self._healthy_angle_range = healthy_z_range, healthy_angle_range
        self._reset_noise_scale = reset_noise_scale
        self._init_qpos, self._init_qvel = model.qpos0.copy(), np.zeros(model.nv)
        self._foot_geoms = (model.geom("foot_geom").id, model.geom("foot_left_geom").id)
        self.layouts = StairLayouts(model, n, n_stairs)
        # before the first reset every slot has the compiled mid-range stairs
        shape = (n, n_stairs)
        self.layouts.install(np.arange(n), np.full(shape, np.mean(height_range)), np.full(shape, np.mean(length_range)),
                             None)
        self._x_start = np.zeros(n)
        self._x_before = np.zeros(n)  # the torso's x before the step being scored (see before_step)

    def stair_heights(self, slot: int) -> np.ndarray:
        """Rise of each stair in a slot's episode (metres, a copy)."""
        return self.layouts.heights[slot].copy()

    def stair_lengths(self, slot: int) -> np.ndarray:
        """Tread length of each stair in a slot's episode (metres, a copy)."""
        return self.layouts.lengths[slot].copy()

    def stair_starts(self, slot: int) -> np.ndarray:
        """x of each stair's front edge in a slot's episode (metres, a copy)."""
        return self.layouts.starts[slot].copy()

    def start_states_from(self, slots: np.ndarray, draws: np.ndarray, sim: Simulation) -> tuple[np.ndarray, np.ndarray]:
        """Draw and install new staircases, then apply Walker2d-v5's uniform reset noise to the robot."""
        heights, lengths, qpos, qvel = self._starts(draws)
        self.layouts.install(slots, heights, lengths, sim)
        return qpos, qvel

    def preview(self, draws: np.ndarray) -> np.ndarray:
        # the whole start observation: the walker's state and the terrain, neither of which needs the physics
        heights, lengths, qpos, qvel = self._starts(draws)
        _, _, edges, edge_values = layout_edges(heights, lengths)
        return stairs_observation(qpos, qvel, terrain_lookup(qpos, edges, edge_values))

    def _starts(self, draws: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The stairs' rises and treads (k, n_stairs) and the walker's qpos, qvel of each row of random numbers."""
        per_layout = self._n_stairs if self._per_stair else 1  # per trajectory: one rise and one tread for all
        rises, treads, noise_q, noise_v = np.split(draws, np.cumsum((per_layout, per_layout, self.nq)), axis=1)
        shape = (len(draws), self._n_stairs)
        heights = np.broadcast_to(uniform(rises, *self._height_range), shape)
        lengths = np.broadcast_to(uniform(treads, *self._length_range), shape)
        noise = self._reset_noise_scale
        qpos = self._init_qpos + uniform(noise_q, -noise, noise)
        qvel = self._init_qvel + uniform(noise_v, -noise, noise)
        return heights, lengths, qpos, qvel

    def begin(self, slots: Slots, sim: Simulation) -> None:
        self._x_start[slots] = sim.qpos[slots, 0]

    def healthy(self, slots: Slots, sim: Simulation, terrain: np.ndarray | None = None) -> np.ndarray:
        """
        :param slots: the slots
        :param sim: the simulation
        :param terrain: their terrain lookups, if already computed this step
        :return: whether each slot's walker has not fallen
        """
        qpos = sim.qpos[slots]
        terrain = self.layouts.terrain(slots, qpos) if terrain is None else terrain
        return stairs_healthy(qpos, terrain, self._healthy_z_range, self._healthy_angle_range)

    def observe(self, slots: Slots, sim: Simulation, terrain: np.ndarray | None = None) -> np.ndarray:
        """:param terrain: the slots' terrain lookups, if already computed this step"""
        qpos = sim.qpos[slots]
        terrain = self.layouts.terrain(slots, qpos) if terrain is None else terrain
        return stairs_observation(qpos, sim.qvel[slots], terrain)

    def stairs_climbed(self, slots: Slots, sim: Simulation) -> np.ndarray:
        """Number of stairs whose front edge both feet (capsule centres) have passed, per slot."""
        feet = sim.field("geom_xpos")[slots]
        rear_foot_x = np.minimum(feet[:, self._foot_geoms[0], 0], feet[:, self._foot_geoms[1], 0])
        return stairs_climbed(rear_foot_x, self.layouts.starts[slots])

    def state_info(self, slots: Slots, sim: Simulation) -> Columns:
        x = sim.qpos[slots, 0]
        climbed = self.stairs_climbed(slots, sim)
        return {
            "x_position": x.copy(),
            "forward_progress": x - self._x_start[slots],
            "stairs_climbed": climbed,
            "is_success": climbed >= self._success_stairs,
        }

    def _get_rew(self, x_velocity: np.ndarray, ctrl: np.ndarray) -> tuple[np.ndarray, Columns]:
        """
        :param x_velocity: torso x velocity over the step (n,) (m/s)
        :param ctrl: the actions clipped to the bounds (n, 6)
        :return: the rewards and their terms
        """
        reward_info = stairs_reward_terms(
            x_velocity, ctrl, self._forward_reward_weight, self._ctrl_cost_weight, self._alive_bonus
        )
        return sum(reward_info.values()), reward_info

    def before_step(self, sim: Simulation) -> None:
        """Keep the torso's x before the step, for its velocity over the step."""
        np.copyto(self._x_before, sim.qpos[:, 0])

    def score_step(
        self, sim: Simulation, records: Records, ctrl: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, Columns]:
        x_velocity = (sim.qpos[:, 0] - self._x_before) / self.dt
        reward, reward_info = self._get_rew(x_velocity, ctrl)
        terrain = self.layouts.terrain(EVERY, sim.qpos)  # one lookup serves the observation and the health check
        obs = self.observe(EVERY, sim, terrain)
        terminated = ~self.healthy(EVERY, sim, terrain)
        return obs, reward, terminated, {**self.state_info(EVERY, sim), "x_velocity": x_velocity, **reward_info}


class StairsEnv(TaskEnv, MujocoEnv, utils.EzPickle):
    """
    Stairs task: a planar biped (Walker2d, 6 torque actuators) climbs a staircase drawn anew each episode.

    Stairs only go up: ``n_stairs`` steps with a rise uniform in ``height_range`` and a tread length
    uniform in ``length_range``, drawn once for the whole staircase (``stair_randomization="trajectory"``,
    the paper's "on each trajectory") or for each stair (``"stair"``), starting at x = 0.3 m, followed by a
    50 m landing at the top.
    Reward per step: ``forward_reward_weight * v_x - ctrl_cost_weight * sum(a^2) + alive_bonus`` with
    ``v_x`` the torso's x velocity and ``a`` the action clipped to [-1, 1]. The episode ends when the
    walker falls (torso height above the terrain 0.3 m behind it outside ``healthy_z_range``, or torso
    pitch outside ``healthy_angle_range``) or the physics goes unstable.

    Observation (42 entries, float64):

    ========  ===========================================================================================
    index     content
    ========  ===========================================================================================
    0         torso height above the terrain directly below the torso (m)
    1         torso pitch (rad)
    2-7       thigh, leg, foot, thigh_left, leg_left, foot_left angles (rad)
    8-16      torso vx, vz (m/s), pitch rate, the 6 joint velocities (rad/s), each clipped to [-10, 10]
    17-41     terrain height at the torso's x + -0.5, -0.4375, ..., 1.0 m, minus the terrain under the torso
    ========  ===========================================================================================

    :param n_stairs: number of stairs (>= 1)
    :param height_range: (low, high) rise of each stair in metres, 0 <= low <= high
    :param length_range: (low, high) tread length of each stair in metres, 0 < low <= high
    :param success_stairs: ``info["is_success"]`` is True once both feet are past the front edge of this
        many stairs (1 <= success_stairs <= n_stairs)
    :param forward_reward_weight: weight of the forward velocity in the reward
    :param ctrl_cost_weight: weight of ``sum(a^2)`` in the reward (0.5 * 1e-2)
    :param alive_bonus: constant added to every step's reward (the paper's 0.01)
    :param healthy_z_range: allowed torso height above the terrain 0.3 m behind the torso (metres)
    :param healthy_angle_range: allowed torso pitch (rad)
    :param reset_noise_scale: half-width of Walker2d-v5's uniform noise on the initial qpos and qvel
    :param default_camera_config: settings of the free camera, used when ``camera_id=-1`` is passed
        (by default frames come from the model's ``track`` camera, which follows the walker)
    :param stair_randomization: ``"trajectory"``: one rise and one tread drawn per episode, shared by every
        stair; ``"stair"``: a rise and a tread drawn for each stair. In ``"trajectory"`` mode the env declares
        no ``context_grid`` (its two stairs would show the same rise), so ``partition="grid"`` is refused
    :param horizon: None (default): episodes end by the task's own rule or are truncated by the time limit
        (``max_episode_steps``), which SB3 bootstraps; an integer: the task also ends every episode after
        that many steps as a termination (``terminated=True``), which SB3 does not bootstrap (rllab's horizon)
    :param kwargs: rendering options of Gymnasium's ``MujocoEnv`` (``render_mode``, ``width``, ``height``,
        ``camera_id``, ``camera_name``, ``max_geom``, ``visual_options``); anything else raises ``ValueError``
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array", "rgbd_tuple"], "render_fps": 125}
    #: observation indices of the terrain samples that lie on the stairs at reset (defaults; the
    #: constructor recomputes both attributes for its ranges and reset noise)
    context_features: tuple[int, ...] = _DEFAULT_CONTEXT[0]
    #: manual 2x2 partition (``stair_randomization="stair"`` only, else None): top of stair 1 at the centre of
    #: the rise range, top of stair 2 at twice it
    context_grid: tuple[tuple[int, float], tuple[int, float]] | None = None

    def __init__(
        self,
        n_stairs: int = 20,
        height_range: tuple[float, float] = (0.05, 0.25),
        length_range: tuple[float, float] = (0.5, 0.6),
        success_stairs: int = 10,
        forward_reward_weight: float = 1.0,
        ctrl_cost_weight: float = 0.5e-2,
        alive_bonus: float = 0.01,
        healthy_z_range: tuple[float, float] = (0.8, 2.0),
        healthy_angle_range: tuple[float, float] = (-1.0, 1.0),
        reset_noise_scale: float = 5e-3,
        default_camera_config: dict[str, Any] | None = None,
        stair_randomization: str = "trajectory",
        horizon: int | None = None,
        **kwargs: Any,
    ) -> None:
        own_args = [name for name in inspect.signature(StairsEnv.__init__).parameters if name not in ("self", "kwargs")]
        render_options = render_kwargs(type(self).__name__, kwargs, own_args, _WALKER_V5_HINTS)
        if int(n_stairs) != n_stairs or n_stairs < 1:
            raise ValueError(f"n_stairs must be an integer >= 1 (at least one stair), got {n_stairs}.")
        if int(success_stairs) != success_stairs or not 1 <= success_stairs <= n_stairs:
            raise ValueError(f"success_stairs must be an integer in [1, n_stairs={n_stairs}], got {success_stairs}.")
        self._n_stairs = int(n_stairs)
        self._height_range = check_interval("height_range", height_range, minimum=0.0)
        self._length_range = check_interval("length_range", length_range, minimum=0.0, strict=True)
        self._success_stairs = int(success_stairs)
        self._forward_reward_weight = check_scalar("forward_reward_weight", forward_reward_weight, minimum=-np.inf)
        self._ctrl_cost_weight = check_scalar("ctrl_cost_weight", ctrl_cost_weight)
        self._alive_bonus = check_scalar("alive_bonus", alive_bonus, minimum=-np.inf)
        self._healthy_z_range = check_interval("healthy_z_range", healthy_z_range)
        self._healthy_angle_range = check_interval("healthy_angle_range", healthy_angle_range)
        self._reset_noise_scale = check_scalar("reset_noise_scale", reset_noise_scale)
        self._stair_randomization = check_stair_randomization(stair_randomization)
        self.horizon = check_horizon(horizon)
        utils.EzPickle.__init__(
            self,
            n_stairs=n_stairs,
            height_range=height_range,
            length_range=length_range,
            success_stairs=success_stairs,
            forward_reward_weight=forward_reward_weight,
            ctrl_cost_weight=ctrl_cost_weight,
            alive_bonus=alive_bonus,
            healthy_z_range=healthy_z_range,
            healthy_angle_range=healthy_angle_range,
            reset_noise_scale=reset_noise_scale,
            default_camera_config=default_camera_config,
            stair_randomization=stair_randomization,
            horizon=horizon,
            **kwargs,
        )
        camera = STAIRS_CAMERA_CONFIG if default_camera_config is None else default_camera_config
        if "camera_id" not in render_options and "camera_name" not in render_options:
            # Walker2d's side camera follows the walker's centre of mass, also up the stairs
            render_options["camera_name"] = "track"
        observation_space = Box(low=-np.inf, high=np.inf, shape=(_OBS_SIZE,), dtype=np.float64)
        MujocoEnv.__init__(
            self, WALKER_XML, FRAME_SKIP, observation_space, default_camera_config=camera, **render_options
        )
        self.context_features, grid = _context_indices(
            self._height_range, self._length_range, self._reset_noise_scale + 1e-3
        )
        # the grid's two axes are the rises of stairs 1 and 2, one and the same draw per trajectory
        self.context_grid = grid if self._stair_randomization == "stair" else None
        self._init_task()
        mujoco.mj_forward(self.model, self.data)

    def make_task(self, n: int) -> StairsTask:
        """The task with this env's arguments, for ``n`` slots."""
        return StairsTask(
            self.model, n, self._n_stairs, self._height_range, self._length_range, self._success_stairs,
            self._forward_reward_weight, self._ctrl_cost_weight, self._alive_bonus, self._healthy_z_range,
            self._healthy_angle_range, self._reset_noise_scale, self._stair_randomization,
        )

    # ----------------------------------------------------------------------------------------- model
    def _build_spec(self) -> mujoco.MjSpec:
        """
        Gymnasium's walker model plus one static body holding a box geom per stair and one for the landing.

        One body rather than one per stair: MuJoCo's per-body work in every RK4 stage made 21 extra bodies
        cost about 50 us per env step. The body gets an explicit identity inertial frame so that its
        bounding-volume tree is expressed in world coordinates (see :meth:`StairLayouts.install`). The boxes reach
        down to the floor; they collide with the walker (conaffinity=1) but not with each other or the
        floor (contype=0, and MuJoCo skips pairs within one body or between world-fixed bodies).
        """
        spec = mujoco.MjSpec.from_file(self.fullpath)
        # walker2d_v5.xml says inertiafromgeom="true", which would override the stair body's explicit
        # inertial frame; "auto" still derives the walker's inertia from its geoms (it declares none)
        spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_AUTO
        body = spec.worldbody.add_body(
            name="stairs", pos=[0, 0, 0], mass=1.0, ipos=[0, 0, 0], iquat=[1, 0, 0, 0], inertia=[1, 1, 1],
            explicitinertial=True,
        )
        mid_h, mid_l = np.mean(self._height_range), np.mean(self._length_range)
        for i in range(self._n_stairs + 1):
            name = "landing" if i == self._n_stairs else f"stair_{i}"
            top = max(mid_h * min(i + 1, self._n_stairs), 1e-3)
            shade = 0.55 + 0.15 * (i % 2)
            body.add_geom(
                name=f"{name}_geom",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                pos=[FIRST_STAIR_X + (i + 0.5) * mid_l, 0.0, top / 2],
                size=[mid_l / 2, STAIR_HALF_WIDTH, top / 2],
                contype=0,
                conaffinity=1,
                condim=3,
                friction=[0.9, 0.1, 0.1],
                rgba=[shade, shade, 0.75, 1.0],
            )
        return spec

    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """Compile the walker-plus-stairs model once (called by ``MujocoEnv.__init__``)."""
        model = self._build_spec().compile()
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)

    # ------------------------------------------------------------------------------------- properties
    @property
    def stair_heights(self) -> np.ndarray:
        """Rise of each stair in the current episode (metres, a copy)."""
        return self._task.stair_heights(0)

    @property
    def stair_lengths(self) -> np.ndarray:
        """Tread length of each stair in the current episode (metres, a copy)."""
        return self._task.stair_lengths(0)

    @property
    def stair_starts(self) -> np.ndarray:
        """x of each stair's front edge in the current episode (metres, a copy)."""
        return self._task.stair_starts(0)

    def terrain_height(self, x: np.ndarray | float) -> np.ndarray:
        """
        Height of the terrain surface (floor, stair top or landing) at world x in this episode.

        :param x: world x coordinate(s) in metres
        :return: terrain height(s) in metres
        """
        layouts = self._task.layouts
        return terrain_height(x, layouts.edges[0], layouts.edge_values[0])

    def stairs_climbed(self) -> int:
        """Number of stairs whose front edge both feet (capsule centres) have passed."""
        return int(self._task.stairs_climbed(EVERY, self._episodes.sim)[0])

    @property
    def is_healthy(self) -> bool:
        """Torso height above the terrain 0.3 m behind the torso and torso pitch within their ranges."""
        return bool(self._task.healthy(EVERY, self._episodes.sim)[0])
