"""Random-action probes of the five tasks on MuJoCo Warp against MuJoCo C: do the statistics agree?

Usage::

    python benchmarks/probe_warp.py [--episodes 200] [--device cpu] [--tasks Picking-v0 ...]

For each task both backends play the same seeded episodes in one batched VecEnv of ``--episodes`` slots
(``make_batched_vec_env(task, episodes, seed=0)``; slot ``k`` draws uniform actions in [-1, 1] from
``numpy.random.default_rng(10_000 + k)``), and each slot's first episode is recorded. Episodes start from
the same states with the same actions, but their trajectories part after a few steps (float32 against
float64, contact frames; see ``docs/environments_warp.rst``), so the figures are compared as samples:
per statistic the two means and the difference in units of its standard error (``z``, the two samples
taken as independent, which overstates the error of these paired episodes). Printed per task: mean
return, episode length, the fraction of episodes with a rewarded step, the task's progress measure
(Jaco tasks: closest hand-object distance and the fraction within 10 cm, as ``probe_jaco.py``; AntPosition:
closest distance to the goal; Stairs: largest forward progress, as ``probe_locomotion.py``) and the
success rate. The figures are in ``docs/environments_warp.rst``.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass, field

import numpy as np
from dnc_envs import TASKS, make_batched_vec_env
from dnc_envs.backends import get_backend

#: info key of each task's progress measure and how an episode reduces it (a distance: min; progress: max)
PROGRESS = {
    "Picking-v0": ("distance_to_hand", min),
    "Lobbing-v0": ("distance_to_hand", min),
    "Catching-v0": ("distance_to_hand", min),
    "AntPosition-v0": ("distance_to_goal", min),
    "Stairs-v0": ("forward_progress", max),
}
CLOSE = 0.1  # probe_jaco.py's "came within 10 cm of the object"


@dataclass
class Episodes:
    """Per-episode figures of one backend on one task."""

    returns: list[float] = field(default_factory=list)
    lengths: list[int] = field(default_factory=list)
    rewarded: list[bool] = field(default_factory=list)
    progress: list[float] = field(default_factory=list)
    success: list[bool] = field(default_factory=list)

    def statistics(self, jaco: bool) -> dict[str, np.ndarray]:
        stats = {"return": self.returns, "length": self.lengths, "any r > 0": self.rewarded, "progress": self.progress}
        if jaco:
            stats["within 10 cm"] = [p < CLOSE for p in self.progress]
        stats["success"] = self.success
        return {name: np.asarray(values, dtype=float) for name, values in stats.items()}


def play(task: str, episodes: int, backend: str, device: str | None) -> tuple[Episodes, float]:
    """Each slot's first episode of random actions; returns the figures and the seconds it took."""
    start = time.perf_counter()
    # MuJoCo C on one thread; a backend without a thread pool takes no count
    n_threads = 1 if get_backend(backend).threaded else None
    venv = make_batched_vec_env(task, episodes, seed=0, n_threads=n_threads, backend=backend, device=device)
    key, best = PROGRESS[task]
    rngs = [np.random.default_rng(10_000 + k) for k in range(episodes)]
    low, high = venv.action_space.low, venv.action_space.high
    venv.reset()
    values = [[info[key]] for info in venv.unwrapped.reset_infos]
    rewards: list[list[float]] = [[] for _ in range(episodes)]
    out, open_slots = Episodes(), set(range(episodes))
    finished: dict[int, tuple] = {}
    while open_slots:
        actions = np.array([rng.uniform(low, high) for rng in rngs])
        _, reward, dones, infos = venv.step(actions)
        for slot in list(open_slots):
            rewards[slot].append(float(reward[slot]))
            values[slot].append(infos[slot][key])
            if dones[slot]:
                finished[slot] = (rewards[slot], best(values[slot]), bool(infos[slot]["is_success"]))
                open_slots.discard(slot)
    for slot in range(episodes):
        episode_rewards, progress, success = finished[slot]
        out.returns.append(float(np.sum(episode_rewards)))
        out.lengths.append(len(episode_rewards))
        out.rewarded.append(bool(np.max(episode_rewards) > 0))
        out.progress.append(float(progress))
        out.success.append(success)
    venv.close()
    return out, time.perf_counter() - start


def compare(task: str, c: Episodes, w: Episodes) -> list[str]:
    """One line per statistic: the two means with their standard errors, and the difference's z."""
    lines = []
    jaco = task in ("Picking-v0", "Lobbing-v0", "Catching-v0")
    for (name, a), b in zip(c.statistics(jaco).items(), w.statistics(jaco).values()):
        se_a, se_b = a.std(ddof=1) / np.sqrt(len(a)), b.std(ddof=1) / np.sqrt(len(b))
        se = np.hypot(se_a, se_b)
        z = (b.mean() - a.mean()) / se if se > 0 else 0.0
        lines.append(f"  {name:<13} C {a.mean():10.4f} +- {se_a:7.4f}   Warp {b.mean():10.4f} +- {se_b:7.4f}   z {z:+6.2f}")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200, help="episodes (slots) per task and backend")
    parser.add_argument("--device", default="cpu", help="Warp device: cpu or cuda")
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    args = parser.parse_args()
    print(f"{args.episodes} seeded random-action episodes per task and backend; Warp on {args.device!r}")
    for task in args.tasks:
        c, c_time = play(task, args.episodes, "mujoco", None)
        w, w_time = play(task, args.episodes, "warp", args.device)
        print(f"{task} (MuJoCo C {c_time:.0f} s, Warp {w_time:.0f} s including its compile or cache load)")
        print("\n".join(compare(task, c, w)))


if __name__ == "__main__":
    main()
