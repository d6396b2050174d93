"""Training budgets of the benchmark grid, and the tasks it knows by name.

A budget fixes, per task, the samples one local policy collects per iteration (``steps_per_context``, the paper's
B, defined for the reference partition of :data:`REFERENCE_CONTEXTS` contexts), the number of iterations, the
distillation period R and the TRPO step size (Appendix A), and how often and how long the central policy is
evaluated. Sample complexity is held constant across methods and context counts: every trial simulates
``REFERENCE_CONTEXTS * steps_per_context`` samples per iteration, split evenly over its contexts (TRPO gets
all of them in one batch, Appendix A's ``B * N``).

* ``paper``: Appendix A's table (steps per local iteration, iterations, distillation period, learning rate).
* ``cpu``: sized so that 5 methods x 1 task x 3 seeds (15 trials, one core each) finish within 2 hours on
  2 cores; the arithmetic and the measured throughput of every task are in ``docs/benchmarks/grid.rst``.
* ``smoke``: seconds per trial, for tests; episodes are cut to 50 steps.

Besides the paper's tasks and their named variants the grid knows the peer tasks of :mod:`sb3_dnc.benchmark.peers`
by name (:data:`PEER_TASKS`), each with what k-means clusters its initial states on and a cpu budget.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from sb3_dnc.benchmark.peers import PUSHER_OBJECT_XY, REACHER_TARGET_XY, ROBOTICS_MODULE, START_AND_GOAL

#: how a gymnasium-robotics goal env is made: registered by its package, contexts on its start and goal, its
#: distance to the goal reported
GOAL_ENV = dict(context_features=START_AND_GOAL, package=ROBOTICS_MODULE, goal_distance=True)

REFERENCE_CONTEXTS = 4  # the paper's partition (Section 5); budgets are per local policy of this partition


@dataclass(frozen=True)
class Budget:
    """
    The training and evaluation schedule of one trial.

    :param steps_per_context: B, samples per local policy per iteration with ``REFERENCE_CONTEXTS`` contexts
    :param iterations: policy iterations
    :param distillation_period: R, iterations between distillations
    :param target_kl: the TRPO step size D_KL ("learning rate" in Appendix A): the KL of the full action
        distribution, summed over the action dimensions (rllab's convention), averaged over states
    :param eval_every: iterations between evaluations of the central policy (or ensemble)
    :param n_eval_episodes: episodes per evaluation, on the full task distribution
    :param n_partition_samples: initial states sampled to fit the k-means partition
    :param max_episode_steps: cap on the episode length (None: the task's own time limit)
    :param learner_settings: per learner name, what the budget gives every method of that learner (its DnC methods in
        ``local_kwargs`` where the setting is the learner's own, its baseline as arguments), over the learner's grid
        settings (:class:`sb3_dnc.methods.LearnerEntry`)
    """

    steps_per_context: int
    iterations: int
    distillation_period: int
    target_kl: float
    eval_every: int
    n_eval_episodes: int
    n_partition_samples: int = 10_000
    max_episode_steps: int | None = None
    learner_settings: dict[str, dict[str, Any]] = field(default_factory=dict, hash=False)

    @property
    def samples_per_iteration(self) -> int:
        """Samples every trial simulates per iteration, whatever its number of contexts."""
        return REFERENCE_CONTEXTS * self.steps_per_context

    @property
    def total_samples(self) -> int:
        """Samples of a whole trial."""
        return self.samples_per_iteration * self.iterations


@dataclass(frozen=True)
class TaskSpec:
    """
    A task of the grid: a Gymnasium id and the arguments to make it with.

    :param env_id: the registered Gymnasium id
    :param env_kwargs: keyword arguments of the environment's constructor
    :param max_episode_steps: episode length (None: the registered one)
    :param base: the paper task whose budget and metric apply (None: ``env_id``)
    :param context_features: what DnC's k-means clusters the initial states on: observation indices (Box
        observations) or Dict keys (Dict observations); None: ``"auto"`` (the env's declared
        ``context_features``, else the whole observation)
    :param package: the module to import before making the env, which registers its id (None: none; see
        :data:`sb3_dnc.benchmark.peers.TASK_PACKAGES`)
    :param goal_distance: wrap the env in :class:`~sb3_dnc.benchmark.peers.GoalDistance`, which reports a goal env's
        ``info["distance_to_goal"]``
    """

    env_id: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    max_episode_steps: int | None = None
    base: str | None = None
    context_features: tuple[int, ...] | tuple[str, ...] | None = None
    package: str | None = None
    goal_distance: bool = False

    @property
    def budget_key(self) -> str:
        return self.base or self.env_id


PAPER_TASKS = ["Picking-v0", "Lobbing-v0", "Catching-v0", "AntPosition-v0", "Stairs-v0"]

# Variants of the paper's tasks under names of their own (stated precisely in docs/benchmarks/grid.rst).
NAMED_TASKS: dict[str, TaskSpec] = {
    # Stairs with a rise and a tread drawn for every stair (the default draws one of each per staircase).
    "StairsPerStair-v0": TaskSpec("Stairs-v0", env_kwargs={"stair_randomization": "stair"}, base="Stairs-v0"),
}

# Standard tasks with wide goal and object distributions that no one here wrote (issue 24; sb3_dnc.benchmark.peers,
# docs/benchmarks/peer_tasks.rst): what their contexts are drawn on, and the package that registers their ids.
PEER_TASKS: dict[str, TaskSpec] = {
    # the object's x and y; the goal of Pusher-v5 is the same in every episode
    "Pusher-v5": TaskSpec("Pusher-v5", context_features=PUSHER_OBJECT_XY),
    # the target's x and y, anywhere in a disc around the arm: the direction to reach in is the context's
    "Reacher-v5": TaskSpec("Reacher-v5", context_features=REACHER_TARGET_XY),
    # the block's start (achieved_goal at reset) and the goal
    "FetchPushDense-v4": TaskSpec("FetchPushDense-v4", **GOAL_ENV),
    "FetchPickAndPlaceDense-v4": TaskSpec("FetchPickAndPlaceDense-v4", **GOAL_ENV),
    # the point's start and the goal, in two different cells of the U: which way round the wall is the context's
    "PointMaze_UMazeDense-v3": TaskSpec("PointMaze_UMazeDense-v3", **GOAL_ENV),
    # AntPosition's structure written elsewhere: the ant's start and the goal anywhere in an open arena
    "AntMaze_Open_Diverse_GRDense-v5": TaskSpec("AntMaze_Open_Diverse_GRDense-v5", **GOAL_ENV),
}

# The task metric that Section 5 discusses besides the return, as the env reports it in the last step's info.
TASK_METRICS: dict[str, str] = {
    "Lobbing-v0": "distance_to_target",
    "AntPosition-v0": "distance_to_goal",
    "Stairs-v0": "forward_progress",
    # Pusher-v5 has no success flag: its last step's reward_dist, minus the object's distance to the goal in metres
    # (reward_dist_weight 1); Reacher-v5's, minus the fingertip's distance to the target; the Fetch tasks report
    # info["is_success"] (the success rate) and no metric
    "Pusher-v5": "reward_dist",
    "Reacher-v5": "reward_dist",
    # PointMaze's info["success"]: within 0.45 m of the goal at the last step (it must reach the goal and stay)
    "PointMaze_UMazeDense-v3": "success",
    # AntMaze's success rate is its info["success"] (the torso within 0.45 m of the goal at the last step), its
    # metric the distance to the goal there, as AntPosition's
    "AntMaze_Open_Diverse_GRDense-v5": "distance_to_goal",
}

PAPER: dict[str, Budget] = {
    # Appendix A: steps per local iteration, iterations, distillation period, learning rate (D_KL).
    "Picking-v0": Budget(30_000, 1000, 100, 0.01, eval_every=25, n_eval_episodes=50),
    "Lobbing-v0": Budget(30_000, 1000, 100, 0.02, eval_every=25, n_eval_episodes=50),
    "Catching-v0": Budget(30_000, 750, 100, 0.02, eval_every=25, n_eval_episodes=50),
    "AntPosition-v0": Budget(50_000, 750, 50, 0.01, eval_every=25, n_eval_episodes=50),
    "Stairs-v0": Budget(50_000, 1000, 100, 0.02, eval_every=25, n_eval_episodes=50),
}

# Set before the grid from a calibration run at the worst contention (TRPO 340, Distral 120, unconstrained 240,
# centralized DnC and DnC 200-220 samples/s): 5 methods x 3 seeds = 15 trials, 2 at a time, take
# 3 * S * (1/340 + 1/120 + 1/240 + 1/220 + 1/200) / 2 s = 76 min for S = 120,000 samples per trial, within 2 hours.
# Measured afterwards: the grid took 53 min wall on the shared machine; at its CPU-time rates (grid.rst)
# 3 * 120,000 * (1/781 + 1/458 + 1/635 + 1/636 + 1/611) / 2 s = 25 min on an idle one.
# The other tasks get the same samples (learning dominates: ~1.3-2.2 ms of CPU per sample against 0.14-0.22 ms per
# env step), AntPosition two thirds (its TRPO ran 532 instead of 802 samples/s in a calibration).
CPU: dict[str, Budget] = {
    "Picking-v0": Budget(1250, 24, 4, 0.01, eval_every=2, n_eval_episodes=20, n_partition_samples=2000),
    "Lobbing-v0": Budget(1250, 24, 4, 0.02, eval_every=2, n_eval_episodes=20, n_partition_samples=2000),
    # Catching's return counts steps with the ball within reach of the hand: per-episode sd ~20, so 60 episodes.
    "Catching-v0": Budget(1250, 24, 4, 0.02, eval_every=2, n_eval_episodes=60, n_partition_samples=2000),
    # Goals all round the circle: per-episode sd ~15-25 of the return, so 20 episodes per evaluation.
    "AntPosition-v0": Budget(1250, 16, 4, 0.01, eval_every=2, n_eval_episodes=20, n_partition_samples=2000),
    "Stairs-v0": Budget(1250, 24, 4, 0.02, eval_every=4, n_eval_episodes=5, n_partition_samples=2000),
    # The peer tasks: 4 x 1,600 = 6,400 samples per iteration (16 Pusher episodes of 100 steps or 32 Fetch episodes of
    # 50 steps per context; 1,600 and 6,400 are multiples of PPO's minibatch of 64), 48 iterations = 307,200 samples
    # per trial, R = 8: 6 distillations (after iterations 8, 16, ..., 48; DnC warns below 3). Evaluation every 4
    # iterations (13 with iteration 0); Fetch's success is one flag per episode, so 40 episodes (sd of a success rate
    # <= 0.5 / sqrt(40) = 0.08), Pusher's return 20. Measured rates, grid durations: docs/benchmarks/peer_tasks.rst.
    "Pusher-v5": Budget(1600, 48, 8, 0.02, eval_every=4, n_eval_episodes=20, n_partition_samples=2000),
    # 32 Reacher episodes of 50 steps per context; targets all round the disc, so 40 evaluation episodes
    "Reacher-v5": Budget(1600, 48, 8, 0.02, eval_every=4, n_eval_episodes=40, n_partition_samples=2000),
    "FetchPushDense-v4": Budget(1600, 48, 8, 0.02, eval_every=4, n_eval_episodes=40, n_partition_samples=2000),
    "FetchPickAndPlaceDense-v4": Budget(1600, 48, 8, 0.02, eval_every=4, n_eval_episodes=40, n_partition_samples=2000),
    # 300-step episodes (an iteration holds 5 1/3 per context: the time limit's truncations are bootstrapped);
    # 42 start and goal cell pairs, so 40 evaluation episodes
    "PointMaze_UMazeDense-v3": Budget(1600, 48, 8, 0.02, eval_every=4, n_eval_episodes=40, n_partition_samples=2000),
    # 700-step episodes; starts and goals anywhere in the arena, so 40 evaluation episodes
    "AntMaze_Open_Diverse_GRDense-v5": Budget(1600, 48, 8, 0.02, eval_every=4, n_eval_episodes=40,
                                              n_partition_samples=2000),
}

SMOKE_DEFAULT = Budget(64, 4, 2, 0.02, eval_every=2, n_eval_episodes=2, n_partition_samples=200, max_episode_steps=50)

# The long runs (issue "agents that reach their goals"): PPO-family learners need far fewer samples than TRPO on
# locomotion, so a few million per trial is where ants may start reaching goals. AntPosition-v0: 8 slots x 512 steps
# (B = 1,024 per context, 4,096 per iteration), 1,250 iterations = 5,120,000 samples, R = 30 (41 distillations),
# an evaluation every 60 iterations (4.7% of the budget; 22 with iteration 0), 20 episodes each. PPO and DnC-PPO
# both take SB3's PPO defaults but the minibatch: 10 epochs of minibatches of 256, GAE lambda 0.95, learning rate 3e-4.
LONG_PPO = dict(learning_rate=3e-4, n_epochs=10, batch_size=256, gae_lambda=0.95)
LONG: dict[str, Budget] = {
    "AntPosition-v0": Budget(1024, 1250, 30, 0.01, eval_every=60, n_eval_episodes=20, n_partition_samples=2000,
                             learner_settings={"ppo": LONG_PPO}),
    # the peer with AntPosition's structure: 500 iterations of the same batch = 2,048,000 samples, R = 20 (25
    # distillations), an evaluation every 25 iterations (5%) of 40 episodes of 700 steps
    "AntMaze_Open_Diverse_GRDense-v5": Budget(1024, 500, 20, 0.02, eval_every=25, n_eval_episodes=40,
                                              n_partition_samples=2000, learner_settings={"ppo": LONG_PPO}),
}

BUDGETS: dict[str, dict[str, Budget]] = {"paper": PAPER, "cpu": CPU, "long": LONG, "smoke": {}}

# Budgets for tasks outside the paper (any Gymnasium id): the Lobbing schedule scaled like the named budget.
DEFAULT_BUDGETS: dict[str, Budget] = {
    "paper": PAPER["Lobbing-v0"],
    "cpu": Budget(1000, 20, 5, 0.02, eval_every=2, n_eval_episodes=10, n_partition_samples=2000),
}


def resolve_task(name: str) -> TaskSpec:
    """
    The task a ``--tasks`` entry names: a peer task of :data:`PEER_TASKS`, a variant of :data:`NAMED_TASKS`,
    or any Gymnasium id.

    :param name: the name on the command line
    :return: its specification
    """
    if name in PEER_TASKS:
        return PEER_TASKS[name]
    return NAMED_TASKS.get(name, TaskSpec(name))


def get_budget(budget: str, task: str) -> Budget:
    """
    The budget of a task.

    :param budget: "paper", "cpu" or "smoke"
    :param task: a task name (a paper task, a variant or any Gymnasium id)
    :return: the budget
    """
    if budget not in BUDGETS:
        raise ValueError(f"Unknown budget {budget!r}; expected one of {sorted(BUDGETS)}")
    if budget == "smoke":
        return SMOKE_DEFAULT
    spec = resolve_task(task)
    table = BUDGETS[budget]
    if task in table:
        return table[task]
    if spec.budget_key in table:
        return table[spec.budget_key]
    if budget not in DEFAULT_BUDGETS:
        raise ValueError(f"The {budget} budget is stated for {', '.join(table)} only, not {task}")
    return DEFAULT_BUDGETS[budget]


def with_overrides(budget: Budget, **overrides: Any) -> Budget:
    """
    A copy of ``budget`` with the given fields replaced (None values are ignored); ``learner_settings`` are merged
    into the budget's, learner by learner and setting by setting.
    """
    overrides = {key: value for key, value in overrides.items() if value is not None}
    if "learner_settings" in overrides:
        merged = {name: dict(settings) for name, settings in budget.learner_settings.items()}
        for name, settings in overrides["learner_settings"].items():
            merged[name] = {**merged.get(name, {}), **settings}
        overrides["learner_settings"] = merged
    return replace(budget, **overrides)


def feature_spec(values: Sequence[int | str]) -> tuple[int, ...] | tuple[str, ...]:
    """
    Context features from their written form: all observation indices (ints, or strings of ints, for Box
    observations) or all Dict keys (for Dict observations).

    :param values: the indices or keys, e.g. ``["17", "18"]`` or ``["achieved_goal", "desired_goal"]``
    :return: a tuple of ints or a tuple of keys
    """
    values = list(values)
    if not values:
        raise ValueError("Context features need at least one observation index or Dict key, got none")
    if any(isinstance(value, bool) or not isinstance(value, int | str) or value == "" for value in values):
        raise ValueError(f"Context features must be observation indices or Dict keys, got {values!r}")
    as_ints = [_as_index(value) for value in values]
    if all(index is not None for index in as_ints):
        return tuple(as_ints)
    if any(index is not None for index in as_ints):
        raise ValueError(f"Context features mix observation indices and Dict keys: {values!r}; expected only indices "
                         "(Box observations) or only keys (Dict observations)")
    return tuple(str(value) for value in values)


def _as_index(value: int | str) -> int | None:
    if isinstance(value, int):
        return value
    try:
        return int(value)
    except ValueError:
        return None
