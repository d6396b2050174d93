"""Microseconds per ``env.step`` of the five DnC tasks next to Gymnasium's Ant-v5 and Walker2d-v5.

Usage::

    python benchmarks/env_step.py [--steps 5000] [--rounds 3] [--warmup 500]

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
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import dnc_envs
import gymnasium as gym
import numpy as np

BASELINES = ("Ant-v5", "Walker2d-v5")
RATIOS = (("AntPosition-v0", "Ant-v5"), ("Stairs-v0", "Walker2d-v5"))
RATIO_BOUND = 1.5
JACO_IDS = ("Picking-v0", "Lobbing-v0", "Catching-v0")
JACO_BOUND_US = 1000.0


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


def report(timers: dict[str, StepTimer]) -> None:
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=3000, help="timed steps per environment and round")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved measuring rounds")
    parser.add_argument("--warmup", type=int, default=500, help="untimed steps per environment first")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--clock",
        choices=("cpu", "wall"),
        default="cpu",
        help="cpu: this thread's CPU time (robust to other processes on the machine); wall: perf_counter",
    )
    args = parser.parse_args()
    clock = time.thread_time if args.clock == "cpu" else time.perf_counter

    timers = build_timers(args.steps, args.seed)
    for timer in timers.values():
        timer.run(min(args.warmup, args.steps), record=False)
    for _ in range(args.rounds):
        for timer in timers.values():
            timer.run(clock=clock)
    print(f"clock: {args.clock}, {args.steps} steps x {args.rounds} rounds per environment")
    report(timers)


if __name__ == "__main__":
    main()
