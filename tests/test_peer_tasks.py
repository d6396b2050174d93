"""The peer tasks of the grid (issue 24): Gymnasium's Pusher-v5 and Reacher-v5, gymnasium-robotics' Fetch tasks,
PointMaze and AntMaze.

Each family: the grid's settings build DnC and TRPO at the smoke budget, the context features are the object's (and
goal's) position as the env's own state gives it, and one iteration learns. The Fetch tests fail, not skip, where
gymnasium-robotics is missing: CI installs it with the ``peers`` extra.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest
import torch as th

from sb3_dnc.benchmark.__main__ import parse_context_features
from sb3_dnc.benchmark.budgets import PEER_TASKS, REFERENCE_CONTEXTS, get_budget
from sb3_dnc.benchmark.grid import GridSpec, param_space
from sb3_dnc.benchmark.peers import (
    ROBOTICS_MODULE,
    GoalDistance,
    enum_membership_broken,
    get_joint_qpos,
    import_task_package,
    set_joint_qpos,
)
from sb3_dnc.benchmark.trial import (
    DISTILLATION_KWARGS,
    TrialSettings,
    build_model,
    check_context_features,
    evaluate,
    make_eval_env,
)
from sb3_dnc.dnc.contexts import select_features, unrestricted
from sb3_dnc.dnc.policies import MlpPolicy, MultiInputPolicy, actor_parameters
from sb3_dnc.dnc.variants import VARIANTS
from sb3_dnc.methods import LEARNERS, PARTITIONED_VARIANT, arrange_kwargs
from sb3_dnc.shipped import method_entries

FETCH_TASKS = ["FetchPushDense-v4", "FetchPickAndPlaceDense-v4"]


def settings(method: str, task: str, context_features=None) -> TrialSettings:
    cell = {"method": method, "penalty": 0.1, "n_contexts": 4, "partition": None, "evaluate": "central",
            "partition_name": "kmeans4"}
    config = {"cell": cell, "task": task, "seed": 0, "budget": "smoke"}
    if context_features is not None:
        config["context_features"] = {task: context_features}
    return TrialSettings.from_config(config)


def require_robotics() -> None:
    """Import and register gymnasium-robotics; where it is missing the test fails (not skips), naming the extra."""
    try:
        import_task_package(ROBOTICS_MODULE)
    except ImportError as error:
        pytest.fail(f"Fetch tasks: {error}")


def one_iteration_learns(model, trial: TrialSettings) -> None:
    """One iteration of the grid's schedule: its samples are counted and the evaluated policy moved."""
    before = [param.detach().clone() for param in actor_parameters(model.policy)]
    model.learn(trial.schedule.samples_per_iteration, reset_num_timesteps=False)
    assert model.num_timesteps == REFERENCE_CONTEXTS * 64  # the smoke budget's 4 x 64 samples
    assert any(not th.equal(a, b) for a, b in zip(before, actor_parameters(model.policy)))


def initial_states(env_id: str, seeds: range) -> Iterator[tuple[Any, Any]]:
    """Each seed's initial observation and the unwrapped env in that state."""
    env = gym.make(env_id)
    try:
        for seed in seeds:
            observation, _ = env.reset(seed=seed)
            yield observation, env.unwrapped
    finally:
        env.close()


# ------------------------------------------------------------------------------------------------ Pusher-v5


def test_pusher_contexts_are_the_objects_position():
    trial = settings("dnc", "Pusher-v5")
    assert trial.features == (17, 18)
    space = gym.make("Pusher-v5").observation_space
    objects, goals = [], []
    for observation, env in initial_states("Pusher-v5", range(20)):
        selected = select_features(observation[None], space, list(trial.features))[0]
        np.testing.assert_allclose(selected, env.get_body_com("object")[:2])
        objects.append(selected)
        goals.append(env.get_body_com("goal").copy())
    # the object's start varies over x and y (Pusher-v5: x offset in U(-0.3, 0), y offset in U(-0.2, 0.2))
    assert np.ptp(np.array(objects), axis=0).min() > 0.1
    # the goal is the same in every episode (so it is no context feature)
    np.testing.assert_allclose(np.array(goals), np.array(goals[:1]).repeat(len(goals), axis=0))


def test_reacher_contexts_are_the_targets_position():
    trial = settings("dnc", "Reacher-v5")
    assert trial.features == (4, 5)
    space = gym.make("Reacher-v5").observation_space
    targets = []
    for observation, env in initial_states("Reacher-v5", range(40)):
        selected = select_features(observation[None], space, list(trial.features))[0]
        np.testing.assert_allclose(selected, env.get_body_com("target")[:2])
        targets.append(selected)
    # Reacher-v5 draws the target in the disc of radius 0.2 around the arm's base, all round it
    radii, angles = np.linalg.norm(targets, axis=1), np.arctan2(*np.array(targets).T[::-1])
    assert radii.max() < 0.2 and radii.max() > 0.15
    assert np.histogram(angles, bins=4, range=(-np.pi, np.pi))[0].min() > 0  # targets in every quadrant


def test_pusher_builds_dnc_and_trpo_at_the_smoke_budget_and_one_iteration_learns():
    dnc_trial, trpo_trial = settings("dnc", "Pusher-v5"), settings("trpo", "Pusher-v5")
    dnc = build_model(dnc_trial, None)
    assert isinstance(dnc.policy, MlpPolicy) and not isinstance(dnc.policy, MultiInputPolicy)
    assert dnc.partition.features == [17, 18]
    # the context of an initial state follows from the object's position read from the env's own state
    raw = unrestricted(dnc.get_env())
    observations = np.stack([obs for obs, _ in raw.env_method("reset")])
    objects = np.stack(raw.env_method("get_body_com", "object"))[:, :2]
    np.testing.assert_array_equal(dnc.partition(observations), dnc.partition.assign_features(objects))
    one_iteration_learns(dnc, dnc_trial)
    trpo = build_model(trpo_trial, None)
    assert isinstance(trpo.policy, MlpPolicy)
    one_iteration_learns(trpo, trpo_trial)


def test_pusher_reports_the_objects_distance_to_the_goal_and_no_success():
    trial = settings("trpo", "Pusher-v5")
    model = build_model(trial, None)
    metrics = evaluate(model, make_eval_env(trial), trial)
    assert np.isnan(metrics["eval_success_rate"])  # Pusher-v5 has no success flag
    # minus a distance within Pusher's table: the object starts 0.17 m or more from the goal, and 2 x 50 steps of
    # an untrained arm barely move it
    assert -1.0 < metrics["eval_metric"] < -0.17 * 0.5


# ------------------------------------------------------------------------------------------------- Fetch


@pytest.mark.parametrize("task", FETCH_TASKS)
def test_fetch_contexts_are_the_blocks_start_and_the_goal(task):
    require_robotics()
    trial = settings("dnc", task)
    assert trial.features == ("achieved_goal", "desired_goal")
    space = gym.make(task).observation_space
    for observation, env in initial_states(task, range(10)):
        batch = {key: value[None] for key, value in observation.items()}
        selected = select_features(batch, space, list(trial.features))[0]
        block = env.data.body("object0").xpos  # the block's body, read from MuJoCo's data
        np.testing.assert_allclose(selected[:3], block, atol=1e-9)
        np.testing.assert_allclose(selected[3:], env.goal)
        np.testing.assert_allclose(observation["observation"][3:6], block, atol=1e-9)  # the same in observation


@pytest.mark.parametrize("task", FETCH_TASKS)
def test_fetch_builds_dnc_and_trpo_at_the_smoke_budget_and_one_iteration_learns(task):
    require_robotics()
    dnc_trial, trpo_trial = settings("dnc", task), settings("trpo", task)
    dnc = build_model(dnc_trial, None)
    assert isinstance(dnc.policy, MultiInputPolicy)
    assert dnc.partition.features == ["achieved_goal", "desired_goal"]
    raw = unrestricted(dnc.get_env())
    observations = [obs for obs, _ in raw.env_method("reset")]
    batch = {key: np.stack([obs[key] for obs in observations]) for key in observations[0]}
    blocks = np.stack([env.data.body("object0").xpos.copy() for env in raw.get_attr("unwrapped")])
    goals = np.stack([env.goal.copy() for env in raw.get_attr("unwrapped")])
    np.testing.assert_array_equal(dnc.partition(batch), dnc.partition.assign_features(np.hstack([blocks, goals])))
    one_iteration_learns(dnc, dnc_trial)
    trpo = build_model(trpo_trial, None)
    assert isinstance(trpo.policy, MultiInputPolicy)
    one_iteration_learns(trpo, trpo_trial)
    metrics = evaluate(trpo, make_eval_env(trpo_trial), trpo_trial)
    assert metrics["eval_success_rate"] in (0.0, 0.5, 1.0)  # info["is_success"] of the 2 smoke episodes


def test_joint_accessors_read_the_free_joint_of_the_block():
    require_robotics()
    env = gym.make("FetchPushDense-v4").unwrapped
    env.reset(seed=0)
    qpos = get_joint_qpos(env.model, env.data, "object0:joint")
    np.testing.assert_allclose(qpos[:3], env.data.body("object0").xpos)  # a free joint's position is its body's
    set_joint_qpos(env.model, env.data, "object0:joint", np.r_[1.3, 0.7, 0.5, 1.0, 0.0, 0.0, 0.0])
    mujoco.mj_forward(env.model, env.data)
    np.testing.assert_allclose(env.data.body("object0").xpos, [1.3, 0.7, 0.5])
    with pytest.raises(ValueError, match="shape"):
        set_joint_qpos(env.model, env.data, "object0:joint", [1.0, 2.0])
    with pytest.raises(ValueError, match="not part of the model"):
        get_joint_qpos(env.model, env.data, "no_such_joint")
    hinge = mujoco.mjtJoint.mjJNT_HINGE
    assert enum_membership_broken() == (np.int32(int(hinge)) not in (hinge,))


# ------------------------------------------------------------------------------------------------ PointMaze

MAZE = "PointMaze_UMazeDense-v3"
#: the free cells (row, column) of gymnasium-robotics' U_MAZE
MAZE_FREE_CELLS = [(1, 1), (1, 2), (1, 3), (2, 3), (3, 1), (3, 2), (3, 3)]


def maze_cell(env, xy: np.ndarray) -> tuple[int, int]:
    """The maze cell (row, column) of a point, from the maze's own map geometry."""
    maze = env.maze
    column = int(np.floor((xy[0] + maze.x_map_center) / maze.maze_size_scaling))
    row = int(np.floor((maze.y_map_center - xy[1]) / maze.maze_size_scaling))
    return row, column


def test_point_maze_contexts_are_the_points_start_and_the_goal():
    require_robotics()
    trial = settings("dnc", MAZE)
    assert trial.features == ("achieved_goal", "desired_goal")
    space = gym.make(MAZE).observation_space
    pairs = set()
    for observation, env in initial_states(MAZE, range(60)):
        batch = {key: value[None] for key, value in observation.items()}
        selected = select_features(batch, space, list(trial.features))[0]
        np.testing.assert_allclose(selected[:2], env.point_env.data.qpos[:2])  # the point's slide joints
        np.testing.assert_allclose(selected[2:], env.goal)
        start, goal = maze_cell(env, selected[:2]), maze_cell(env, selected[2:])
        assert start in MAZE_FREE_CELLS and goal in MAZE_FREE_CELLS and start != goal
        pairs.add((start, goal))
    assert len(pairs) > 20  # of the 42 ordered pairs of distinct free cells, most appear in 60 episodes


def goal_task_metrics(method: str, task: str) -> dict[str, float]:
    """A gymnasium-robotics goal task's DnC trial at the smoke budget: it builds the Dict policy, learns an iteration,
    and its evaluation's metrics."""
    require_robotics()
    trial = settings(method, task)
    model = build_model(trial, None)
    assert isinstance(model.policy, MultiInputPolicy)
    one_iteration_learns(model, trial)
    return evaluate(model, make_eval_env(trial), trial)


def test_point_maze_builds_dnc_and_reports_its_success_flag():
    metrics = goal_task_metrics("dnc", MAZE)
    # the metric is info["success"] at the last step: 2 smoke episodes of at most 50 steps, from a start in
    # another cell than the goal's, so a rate of 0, 0.5 or 1
    assert metrics["eval_metric"] in (0.0, 0.5, 1.0)
    # no is_success: the success rate is that flag too
    assert metrics["eval_success_rate"] == metrics["eval_metric"]


# -------------------------------------------------------------------------------------- budget and options


@pytest.mark.parametrize("task", list(PEER_TASKS))
def test_the_cpu_budget_simulates_300k_samples_and_distils_6_times(task):
    budget = get_budget("cpu", task)
    assert (budget.steps_per_context, budget.iterations, budget.distillation_period) == (1600, 48, 8)
    assert budget.total_samples == 4 * 1600 * 48 == 307_200 >= 300_000
    assert budget.iterations // budget.distillation_period == 6  # after iterations 8, 16, ..., 48: DnC's rule wants 3
    assert budget.steps_per_context % 64 == 0  # whole PPO minibatches of 64, per context and for the baseline


def test_context_features_from_the_command_line():
    tasks = ["Pusher-v5", "FetchPushDense-v4"]
    assert parse_context_features(["17", "18"], ["Pusher-v5"]) == {"Pusher-v5": [17, 18]}
    assert parse_context_features(["Pusher-v5=17,18,19", "FetchPushDense-v4=desired_goal"], tasks) == {
        "Pusher-v5": [17, 18, 19], "FetchPushDense-v4": ["desired_goal"]}
    assert parse_context_features([], tasks) == {}
    with pytest.raises(ValueError, match="not both"):
        parse_context_features(["17", "Pusher-v5=18"], tasks)
    with pytest.raises(ValueError, match="mix observation indices and Dict keys"):
        parse_context_features(["17", "desired_goal"], tasks)
    with pytest.raises(ValueError, match="twice"):
        parse_context_features(["Pusher-v5=17", "Pusher-v5=18"], tasks)
    # the grid hands a task's override to its trials
    spec = GridSpec(tasks=["Pusher-v5"], methods=["dnc"], seeds=[0], budget="smoke",
                    context_features={"Pusher-v5": [17, 18, 20]})
    spec.validate()
    assert param_space(spec, "store", 60)["context_features"] == {"Pusher-v5": [17, 18, 20]}
    assert settings("dnc", "Pusher-v5", [17, 18, 20]).features == (17, 18, 20)


def test_context_features_a_task_does_not_have_are_refused():
    require_robotics()
    with pytest.raises(ValueError, match="out of range for observations of size 23"):
        check_context_features("Pusher-v5", (17, 23))
    with pytest.raises(ValueError, match="need a Dict observation space"):
        check_context_features("Pusher-v5", ("desired_goal",))
    with pytest.raises(ValueError, match="expected Dict keys"):
        check_context_features("FetchPushDense-v4", (3, 4))
    with pytest.raises(ValueError, match="Unknown observation keys"):
        check_context_features("FetchPushDense-v4", ("goal",))
    with pytest.raises(ValueError, match="does not run"):
        GridSpec(tasks=["Pusher-v5"], methods=["dnc"], seeds=[0], context_features={"Swimmer-v5": [0]}).validate()


@pytest.mark.parametrize("learner", [name for name, learner in LEARNERS.items() if learner.hyperparameters])
def test_the_shipped_default_entry_is_the_cell_measured_on_the_peer_tasks(learner):
    # the default entry of every learner's file (any other env) is what the peer grids ran with that learner
    method = LEARNERS[learner].method(VARIANTS[PARTITIONED_VARIANT])
    entry = method_entries(method)["default"]
    for task in PEER_TASKS:
        budget = get_budget("cpu", task)
        assert entry["n_contexts"] == REFERENCE_CONTEXTS
        assert entry["n_steps"] * (entry["n_envs"] // entry["n_contexts"]) == budget.steps_per_context
        assert entry["distillation_period"] == budget.distillation_period
        assert entry["n_partition_samples"] == budget.n_partition_samples
        assert entry["distillation_kwargs"] == DISTILLATION_KWARGS and entry["penalty"] == 0.1
        # TRPO's step size D_KL; PPO's, A2C's learning rate and minibatch (the learner's own in local_kwargs)
        for name, value in arrange_kwargs(method, LEARNERS[learner].grid_settings(budget.target_kl)).items():
            if name == "local_kwargs":
                for key, setting in value.items():
                    assert entry["local_kwargs"][key] == setting, key
            else:
                assert entry[name] == value, name
        # a user's million samples distil 19 times, far from DnC's warning
        assert entry["n_timesteps"] // (REFERENCE_CONTEXTS * budget.steps_per_context) // budget.distillation_period >= 3


# ---------------------------------------------------------------------------------------------------- AntMaze

ANT_MAZE = "AntMaze_Open_Diverse_GRDense-v5"


def test_ant_maze_contexts_are_the_ants_start_and_the_goal():
    require_robotics()
    trial = settings("dnc_ppo", ANT_MAZE)
    assert trial.features == ("achieved_goal", "desired_goal")
    space = gym.make(ANT_MAZE).observation_space
    starts, goals = [], []
    for observation, env in initial_states(ANT_MAZE, range(20)):
        batch = {key: value[None] for key, value in observation.items()}
        selected = select_features(batch, space, list(trial.features))[0]
        np.testing.assert_allclose(selected[:2], env.ant_env.data.qpos[:2])  # the torso's x and y
        np.testing.assert_allclose(selected[2:], env.goal)
        starts.append(selected[:2])
        goals.append(selected[2:])
    # both random over the arena (metres apart from episode to episode)
    assert np.std(starts, axis=0).min() > 1.0 and np.std(goals, axis=0).min() > 1.0


def test_ant_maze_reports_the_torsos_distance_to_the_goal():
    require_robotics()
    env = GoalDistance(gym.make(ANT_MAZE))
    maze = env.unwrapped
    _, info = env.reset(seed=3)
    distances = [info["distance_to_goal"]]
    rng = np.random.default_rng(0)
    for _ in range(30):
        _, _, _, _, info = env.step(rng.uniform(-1, 1, 8))
        # from the physics: the torso's x and y (the free joint's first qpos entries) against the goal
        expected = np.hypot(*(maze.ant_env.data.qpos[:2] - maze.goal))
        assert info["distance_to_goal"] == pytest.approx(expected, rel=1e-6)
        assert info["success"] == (expected <= 0.45)  # the flag that the distance explains
        distances.append(info["distance_to_goal"])
    assert distances[0] > 0.45 and np.ptp(distances) > 0  # the ant starts away from the goal and moves
    env.close()


def test_goal_distance_refuses_an_env_without_goals():
    with pytest.raises(ValueError, match="achieved_goal, desired_goal.*Pendulum-v1"):
        GoalDistance(gym.make("Pendulum-v1"))


def test_ant_maze_builds_dnc_ppo_and_its_long_budget_is_the_issues():
    metrics = goal_task_metrics("dnc_ppo", ANT_MAZE)
    assert metrics["eval_success_rate"] in (0.0, 0.5, 1.0)  # info["success"] at the last step of 2 smoke episodes
    # the metric is the distance at the last step: metres in an arena of 5 x 7 cells of 4 m (walls included)
    assert 0 < metrics["eval_metric"] < np.hypot(5 * 4, 7 * 4)
    long = get_budget("long", ANT_MAZE)
    assert long.total_samples >= 2_000_000 and long.iterations // long.distillation_period >= 10
    assert long.eval_every <= 0.05 * long.iterations
