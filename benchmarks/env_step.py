"""Step speed of the five DnC tasks: single Gymnasium envs, and VecEnvs of many slots.

Usage::

    python benchmarks/env_step.py [--part single|vec|all] [--steps 3000] [--rounds 5] [--warmup 500]
        [--vec-steps 4000] [--slots 8 32] [--threads 1 2]

**single**: microseconds per ``env.step`` of each task next to Gymnasium's Ant-v5 and Walker2d-v5.
Each environment is built with ``gymnasium.make(...).unwrapped`` (the wrappers cost the same for every
id) and driven by uniformly random actions drawn beforehand. Only ``step`` calls are timed: resets,
after termination or after the id's ``max_episode_steps``, happen outside the timer. The environments
are measured in interleaved rounds so that load from other processes hits all of them alike; the figure
reported is the best round's mean (the least disturbed), with the median round next to it. By default
the clock is the thread's CPU time, so time spent waiting for a core on a shared machine is not counted
(``--clock wall`` uses ``perf_counter``).

Requirements checked: AntPosition within 1.5x of Ant-v5, Stairs within 1.5x of Walker2d-v5, and each
Jaco task (Picking, Lobbing, Catching) below 1 ms per step. Ids whose module does not import yet are
skipped with a note.

**vec**: env steps per second (slots x VecEnv steps / wall-clock seconds) of, side by side for every
task and slot count: ``make_vec_env`` (SB3's DummyVecEnv of the Gymnasium env),
``dnc_envs.make_batched_vec_env`` with each thread count, and the physics-only limit, ``mujoco.rollout``
with the same thread counts stepping the same number of slots from full-physics states with the same
random actions (no observation, reward, reset or Python per slot). All of them step ``--vec-steps`` env
steps per round, in interleaved rounds; the best round is reported. Requirement checked: the batched env
with 2 threads at least 1.6x DummyVecEnv at 8 slots for AntPosition and Stairs.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable

import dnc_envs
import gymnasium as gym
import mujoco
import mujoco.rollout
import numpy as np
from stable_baselines3.common.env_util import make_vec_env

BASELINES = ("Ant-v5", "Walker2d-v5")
RATIOS = (("AntPosition-v0", "Ant-v5"), ("Stairs-v0", "Walker2d-v5"))
RATIO_BOUND = 1.5
JACO_IDS = ("Picking-v0", "Lobbing-v0", "Catching-v0")
JACO_BOUND_US = 1000.0
#: the batched env's required speed-up over DummyVecEnv (2 threads, 8 slots) for these tasks
VEC_REQUIREMENT = (("AntPosition-v0", "Stairs-v0"), 8, 2, 1.6)


class StepTimer:
    """
    Times ``env.step`` of one environment over repeated rounds.

    :param env_id: registered Gymnasium id
    :param steps: timed steps per round
    :param seed: seed of the environment and of the random actions
    """

    def __init__(self, env_id: str, steps: int, seed: int) -> None:
        wrapped = gym.make(env_id)
        self.env = wrapped.unwrapped
        spec_limit = wrapped.spec.max_episode_steps if wrapped.spec is not None else None
        self.episode_limit = spec_limit or 1000
        self.env.reset(seed=seed)
        space = self.env.action_space
        rng = np.random.default_rng(seed)
        self.actions = rng.uniform(space.low, space.high, size=(steps, *space.shape)).astype(space.dtype)
        self.episode_steps = 0
        self.rounds_us: list[float] = []

    def run(self, n: int | None = None, record: bool = True, clock: Callable[[], float] = time.thread_time) -> None:
        """
        Step ``n`` times (all prepared actions by default); record the mean step time if ``record``.

        The clock runs over each stretch of steps between two resets (not per step, to keep its own
        cost out of the figures) and is stopped around every reset.
        """
        actions = self.actions if n is None else self.actions[:n]
        total = 0.0
        step = self.env.step
        start = clock()
        for action in actions:
            _, _, terminated, truncated, _ = step(action)
            self.episode_steps += 1
            if terminated or truncated or self.episode_steps >= self.episode_limit:
                total += clock() - start
                self.env.reset()
                self.episode_steps = 0
                start = clock()
        total += clock() - start
        if record:
            self.rounds_us.append(total / len(actions) * 1e6)

    @property
    def best_us(self) -> float:
        return min(self.rounds_us)

    @property
    def median_us(self) -> float:
        return statistics.median(self.rounds_us)


def build_timers(steps: int, seed: int) -> dict[str, StepTimer]:
    """Make one timer per id; ids whose module cannot be imported yet are skipped with a note."""
    timers = {}
    for env_id in (*dnc_envs.TASKS, *BASELINES):
        try:
            timers[env_id] = StepTimer(env_id, steps, seed)
        except (ImportError, AttributeError, gym.error.Error) as err:
            print(f"note: skipping {env_id}: {type(err).__name__}: {err}")
    return timers


def report_single(timers: dict[str, StepTimer]) -> None:
    print(f"\n{'env id':<16} {'best us/step':>13} {'median':>9}")
    for env_id, timer in timers.items():
        print(f"{env_id:<16} {timer.best_us:13.1f} {timer.median_us:9.1f}")
    print()
    for task, base in RATIOS:
        if task in timers and base in timers:
            ratio = timers[task].best_us / timers[base].best_us
            verdict = "OK" if ratio <= RATIO_BOUND else "TOO SLOW"
            print(f"ratio {task} / {base}: {ratio:.2f} (bound {RATIO_BOUND}) {verdict}")
        else:
            print(f"ratio {task} / {base}: not measured")
    jaco = []
    for env_id in JACO_IDS:
        if env_id in timers:
            us = timers[env_id].best_us
            jaco.append(f"{env_id} {us:.0f} us {'OK' if us < JACO_BOUND_US else 'TOO SLOW'}")
        else:
            jaco.append(f"{env_id} skipped")
    print(f"Jaco bound {JACO_BOUND_US:.0f} us per step: " + "; ".join(jaco))


class RolloutPhysics:
    """
    The physics-only limit: ``mujoco.rollout`` steps ``n`` copies of a task's model, ``frame_skip`` physics steps
    per call, each slot continuing from its last full-physics state; no observation, reward or reset.

    :param env_id: the task id
    :param n: number of slots
    :param n_threads: threads of the rollout pool
    :param seed: seed of the start state
    """

    def __init__(self, env_id: str, n: int, n_threads: int, seed: int) -> None:
        env = gym.make(env_id).unwrapped
        env.reset(seed=seed)
        self.model, self.frame_skip = env.model, env.frame_skip
        spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        state = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, env.data, state, spec)
        self.state = np.tile(state, (n, 1))
        self.models = [self.model] * n
        self.datas = [mujoco.MjData(self.model) for _ in range(n_threads)]
        self.pool = mujoco.rollout.Rollout(nthread=n_threads)
        self.control = np.zeros((n, self.frame_skip, self.model.nu))
        self.out_state = np.empty((n, self.frame_skip, len(state)))
        self.out_sensors = np.empty((n, self.frame_skip, self.model.nsensordata))

    def step(self, actions: np.ndarray) -> None:
        self.control[:] = actions[:, None, :]
        self.pool.rollout(
            self.models, self.datas, self.state, self.control, nstep=self.frame_skip, skip_checks=True,
            state=self.out_state, sensordata=self.out_sensors,
        )
        self.state[:] = self.out_state[:, -1]


class VecTimer:
    """
    Env steps per second of one way of stepping ``n`` slots, over repeated rounds.

    :param step: steps all slots once, given their actions (n, action_dim)
    :param actions: the actions of one round, (vec_steps, n, action_dim)
    """

    def __init__(self, step: Callable[[np.ndarray], object], actions: np.ndarray) -> None:
        self.step = step
        self.actions = actions
        self.rounds: list[float] = []

    def run(self, record: bool = True) -> None:
        step = self.step
        start = time.perf_counter()
        for action in self.actions:
            step(action)
        if record:
            self.rounds.append(self.actions.shape[0] * self.actions.shape[1] / (time.perf_counter() - start))

    @property
    def best(self) -> float:
        return max(self.rounds)


def build_vec_timers(
    env_id: str, n: int, threads: list[int], env_steps: int, seed: int
) -> dict[str, VecTimer]:
    """The timers of one task and slot count: DummyVecEnv, the batched env and the rollout limit per thread count."""
    probe = gym.make(env_id)
    space = probe.action_space
    actions = np.random.default_rng(seed).uniform(space.low, space.high, size=(max(1, env_steps // n), n, *space.shape))
    dummy = make_vec_env(env_id, n_envs=n, seed=seed)
    dummy.reset()
    timers = {"DummyVecEnv": VecTimer(dummy.step, actions)}
    for k in threads:
        try:
            batched = dnc_envs.make_batched_vec_env(env_id, n, seed=seed, n_threads=k)
        except ValueError as err:
            print(f"note: no batched {env_id}: {err}")
            break
        batched.reset()
        timers[f"batched {k}t"] = VecTimer(batched.step, actions)
    for k in threads:
        timers[f"rollout {k}t"] = VecTimer(RolloutPhysics(env_id, n, k, seed).step, actions)
    return timers


def report_vec(results: dict[tuple[str, int], dict[str, VecTimer]], threads: list[int]) -> None:
    """Env steps/s per task and slot count, with the batched env's ratios to DummyVecEnv and to the limit."""
    names = ["DummyVecEnv", *(f"batched {k}t" for k in threads), *(f"rollout {k}t" for k in threads)]
    print(f"\nenv steps per second (wall clock, best of the rounds)\n{'task':<16} {'slots':>5} "
          + " ".join(f"{name:>12}" for name in names) + "   batched/Dummy   batched/rollout")
    for (env_id, n), timers in results.items():
        cells = " ".join(f"{timers[name].best:12,.0f}" if name in timers else f"{'-':>12}" for name in names)
        measured = [k for k in threads if f"batched {k}t" in timers]
        ratios = [f"{k}t {timers[f'batched {k}t'].best / timers['DummyVecEnv'].best:.2f}x" for k in measured]
        limits = [f"{k}t {timers[f'batched {k}t'].best / timers[f'rollout {k}t'].best:.2f}" for k in measured]
        print(f"{env_id:<16} {n:>5} {cells}   {' '.join(ratios):<15} {' '.join(limits)}")
    ids, n, k, bound = VEC_REQUIREMENT
    for env_id in ids:
        timers = results.get((env_id, n), {})
        if f"batched {k}t" in timers:
            ratio = timers[f"batched {k}t"].best / timers["DummyVecEnv"].best
            print(f"requirement {env_id}, {n} slots, {k} threads: {ratio:.2f}x DummyVecEnv (bound {bound}) "
                  + ("OK" if ratio >= bound else "TOO SLOW"))
        else:
            print(f"requirement {env_id}, {n} slots, {k} threads: not measured")


def run_vec(args: argparse.Namespace) -> None:
    results = {}
    for env_id in dnc_envs.TASKS:
        for n in args.slots:
            timers = build_vec_timers(env_id, n, [k for k in args.threads if k <= n], args.vec_steps, args.seed)
            for timer in timers.values():
                timer.run(record=False)  # warm-up: thread pools, caches
            results[env_id, n] = timers
    for _ in range(args.rounds):
        for timers in results.values():
            for timer in timers.values():
                timer.run()
    print(f"vec: {args.vec_steps} env steps x {args.rounds} rounds per entry, random actions")
    report_vec(results, args.threads)


def run_single(args: argparse.Namespace) -> None:
    clock = time.thread_time if args.clock == "cpu" else time.perf_counter
    timers = build_timers(args.steps, args.seed)
    for timer in timers.values():
        timer.run(min(args.warmup, args.steps), record=False)
    for _ in range(args.rounds):
        for timer in timers.values():
            timer.run(clock=clock)
    print(f"single: clock {args.clock}, {args.steps} steps x {args.rounds} rounds per environment")
    report_single(timers)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--part", choices=("single", "vec", "all"), default="all")
    parser.add_argument("--steps", type=int, default=3000, help="single: timed steps per environment and round")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved measuring rounds")
    parser.add_argument("--warmup", type=int, default=500, help="single: untimed steps per environment first")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--clock",
        choices=("cpu", "wall"),
        default="cpu",
        help="single: cpu is this thread's CPU time (robust to other processes on the machine); wall: perf_counter",
    )
    parser.add_argument("--vec-steps", type=int, default=4000, help="vec: env steps (slots x VecEnv steps) per round")
    parser.add_argument("--slots", type=int, nargs="+", default=[8, 32], help="vec: slot counts")
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="vec: thread counts")
    args = parser.parse_args()
    print(f"load average before: {' '.join(f'{x:.2f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    if args.part in ("single", "all"):
        run_single(args)
    if args.part in ("vec", "all"):
        run_vec(args)
    print(f"load average after: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")


if __name__ == "__main__":
    main()
