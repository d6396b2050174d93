"""Cost of a reset of the five DnC tasks at 32 slots, context-restricted and plain: a baseline revision and the
current tree side by side, in one run.

Usage::

    python benchmarks/reset_speed.py [--baseline 72d34c4] [--slots 32] [--contexts 4] [--resets 10]
        [--blocks 5] [--rounds 2] [--partition-samples 10000] [--threads N] [--tasks Picking-v0 ...]

Each revision runs in its own Python process, importing ``dnc_envs`` and ``sb3_dnc`` from that revision's files
through ``PYTHONPATH`` (a temporary directory of two links; the baseline's files are a temporary
``git worktree``, removed at the end), so both run this same script and the same installed libraries. Per task,
a process makes ``dnc_envs.make_batched_vec_env(task, slots, seed=0)``, times plain ``reset()`` of every slot,
then builds the partition as DnC does (``build_partition(None, ...)``: k-means on the task's declared context
features, ``--partition-samples`` sampled initial states, seed 0), restricts the slots to the contexts in
consecutive blocks (``restrict_to_contexts``, slot ``i`` in context ``i // (slots / contexts)``) and times the
restricted ``reset()``, whose rejection sampling redraws every slot that started outside its context. It counts
the redraws (candidate starts after the first: slot resets, and the candidates the VecEnv's screening rejected
before simulating them, where it screens) and the ``env_method`` calls they took.

A figure is milliseconds per slot reset: one timed block of ``--resets`` whole-VecEnv resets, divided by
``resets x slots``. The two revisions run in alternating processes, ``--rounds`` times each, so that load from
other processes hits both alike; a revision's figure is its best block (the least disturbed), its median block
next to it. Both revisions draw the same episodes from the same seeds, which the run checks (a digest of the
restricted start observations).

Requirement checked: the restricted reset at least 5x faster per reset than the baseline, at 32 slots.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

TASKS = ("Picking-v0", "Lobbing-v0", "Catching-v0", "AntPosition-v0", "Stairs-v0")
REPOSITORY = Path(__file__).resolve().parent.parent
#: the revision before the vectorised resets (a per-slot start state and per-slot rejection sampling)
BASELINE = "72d34c4"
REQUIRED_SPEEDUP = 5.0


# --------------------------------------------------------------------------------------------- the worker
class RedrawCounter:
    """
    Counts the slot resets and the ``env_method("reset")`` calls made on a VecEnv (the rejection sampling's), and
    times each call while :attr:`clock` is set; where the VecEnv screens starts (``condition_starts``), also the
    candidates the restriction's condition rejected there, before any was simulated.

    :param venv: the VecEnv below the restriction (before it is restricted); its ``env_method`` and
        ``condition_starts`` are wrapped on the instance
    """

    def __init__(self, venv: Any) -> None:
        self.slots = 0
        self.calls = 0
        self.screened = 0
        self.clock: Any = None
        #: (slots, seconds) of each timed call
        self.timed: list[tuple[int, float]] = []
        method = venv.env_method

        def counted(name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
            start = self.clock() if self.clock is not None else 0.0
            results = method(name, *args, indices=indices, **kwargs)
            if name == "reset":
                if self.clock is not None:
                    self.timed.append((len(results), self.clock() - start))
                self.slots += len(results)
                self.calls += 1
            return results

        venv.env_method = counted
        condition_starts = getattr(venv, "condition_starts", None)
        if condition_starts is not None:

            def counted_condition(condition: Any, max_draws: int = 1) -> None:
                def judged(slots: Any, previews: Any) -> Any:
                    accepted = condition(slots, previews)
                    self.screened += int((~accepted).sum())
                    return accepted

                condition_starts(None if condition is None else judged, max_draws)

            venv.condition_starts = counted_condition

    def call_cost(self) -> tuple[float, float]:
        """
        A call's cost in microseconds as fixed + per slot (least squares; fixed only if every call had one size;
        NaN if there was no call).
        """
        import numpy as np

        if not self.timed:
            return float("nan"), float("nan")
        sizes, seconds = np.array(self.timed, dtype=float).T
        if np.ptp(sizes) == 0:
            return float(seconds.mean() * 1e6), float("nan")
        per_slot, fixed = np.polyfit(sizes, seconds * 1e6, 1)
        return float(fixed), float(per_slot)


CLOCKS = {"cpu": time.process_time, "wall": time.perf_counter}


def time_blocks(venv: Any, args: argparse.Namespace) -> list[float]:
    """
    Milliseconds per slot reset of each of ``args.blocks`` blocks of ``args.resets`` timed ``venv.reset()`` calls.

    Each reset follows an untimed step of every slot (zero actions), as the resets of training follow steps.
    """
    import numpy as np

    clock = CLOCKS[args.clock]
    actions = np.zeros((venv.num_envs, *venv.action_space.shape), dtype=venv.action_space.dtype)
    figures = []
    for _ in range(args.blocks):
        elapsed = 0.0
        for _ in range(args.resets):
            venv.step(actions)
            start = clock()
            venv.reset()
            elapsed += clock() - start
        figures.append(elapsed * 1e3 / (args.resets * args.slots))
    return figures


def measure_task(task: str, args: argparse.Namespace) -> dict[str, Any]:
    """One task's figures in this process (the revision ``PYTHONPATH`` points at)."""
    import numpy as np
    from dnc_envs import make_batched_vec_env

    from sb3_dnc.dnc.contexts import build_partition, restrict_to_contexts, unrestricted

    venv = make_batched_vec_env(task, args.slots, seed=0, n_threads=args.threads)
    venv.reset()  # the first reset creates the slots' generators
    plain = time_blocks(venv, args)
    partition = build_partition(None, venv, args.contexts, n_samples=args.partition_samples, seed=0)
    contexts = np.arange(args.slots) // (args.slots // args.contexts)
    counter = RedrawCounter(unrestricted(venv))
    venv = restrict_to_contexts(venv, partition, contexts)
    first = venv.reset()
    assert (partition(first) == contexts).all()
    counter.slots = counter.calls = counter.screened = 0
    restricted = time_blocks(venv, args)
    n_resets = args.resets * args.blocks
    redraws = (counter.slots + counter.screened) / (n_resets * args.slots)
    screened, calls = counter.screened / (n_resets * args.slots), counter.calls / n_resets
    counter.clock = CLOCKS[args.clock]  # the calls' costs, in resets apart from the timed blocks
    time_blocks(venv, argparse.Namespace(**{**vars(args), "blocks": 1}))
    fixed, per_slot = counter.call_cost()
    venv.close()
    return {
        "plain_ms": plain,
        "restricted_ms": restricted,
        "redraws_per_reset": redraws,
        "screened_per_reset": screened,
        "calls_per_reset": calls,
        "call_fixed_us": fixed,
        "call_per_slot_us": per_slot,
        "starts_digest": hashlib.sha256(np.ascontiguousarray(first).tobytes()).hexdigest()[:16],
    }


def worker(args: argparse.Namespace) -> None:
    import dnc_envs

    import sb3_dnc

    modules = {"dnc_envs": dnc_envs.__file__, "sb3_dnc": sb3_dnc.__file__}
    figures = {task: measure_task(task, args) for task in args.tasks}
    print(json.dumps({"modules": modules, "tasks": figures}))


# ----------------------------------------------------------------------------------------------- the driver
def git(*arguments: str) -> str:
    return subprocess.run(["git", "-C", str(REPOSITORY), *arguments], check=True, capture_output=True,
                          text=True).stdout.strip()


def package_path(tree: Path, directory: Path) -> Path:
    """A directory whose ``dnc_envs`` and ``sb3_dnc`` are the packages of a source tree (links)."""
    directory.mkdir(parents=True)
    (directory / "dnc_envs").symlink_to(tree / "envs")
    (directory / "sb3_dnc").symlink_to(tree / "sb3_dnc")
    return directory


def run_worker(path: Path, args: argparse.Namespace) -> dict[str, Any]:
    """This script as a worker process importing the packages under ``path``."""
    command = [sys.executable, str(Path(__file__).resolve()), "--worker", "--slots", str(args.slots),
               "--contexts", str(args.contexts), "--resets", str(args.resets), "--blocks", str(args.blocks),
               "--partition-samples", str(args.partition_samples), "--clock", args.clock, "--tasks", *args.tasks]
    if args.threads is not None:
        command += ["--threads", str(args.threads)]
    env = {**os.environ, "PYTHONPATH": str(path)}
    out = subprocess.run(command, check=True, capture_output=True, text=True, env=env, cwd=path).stdout
    result = json.loads(out.strip().splitlines()[-1])
    for name, file in result["modules"].items():
        if not Path(file).resolve().is_relative_to((path / name).resolve()):
            raise RuntimeError(f"The worker imported {name} from {file}, not from {path / name}")
    return result


def merge(results: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """One revision's rounds merged per task: every block's figures together, the counts of the last round."""
    merged: dict[str, dict[str, Any]] = {}
    for result in results:
        for task, figures in result["tasks"].items():
            into = merged.setdefault(task, {"plain_ms": [], "restricted_ms": []})
            into["plain_ms"] += figures["plain_ms"]
            into["restricted_ms"] += figures["restricted_ms"]
            into.update({key: figures[key] for key in ("redraws_per_reset", "calls_per_reset", "call_fixed_us",
                                                       "call_per_slot_us", "starts_digest")})
            into["screened_per_reset"] = figures.get("screened_per_reset", 0.0)  # a baseline may not screen
    return merged


def report(before: dict[str, dict[str, Any]], after: dict[str, dict[str, Any]], args: argparse.Namespace) -> bool:
    """Print the table; return whether every task meets the requirement."""
    print(f"\nms per slot reset at {args.slots} slots, {args.contexts} contexts (k-means), best block "
          f"(median block); baseline {args.baseline} vs the current tree\n")
    header = (f"{'task':<16}{'restricted before':>20}{'restricted after':>20}{'ratio':>8}"
              f"{'plain before':>17}{'plain after':>16}{'ratio':>8}{'redraws':>9}{'screened':>10}{'calls b/a':>11}"
              "  same starts")
    print(header)
    print("-" * len(header))
    ok = True
    for task in args.tasks:
        b, a = before[task], after[task]
        rb, ra = min(b["restricted_ms"]), min(a["restricted_ms"])
        pb, pa = min(b["plain_ms"]), min(a["plain_ms"])
        ok &= rb / ra >= REQUIRED_SPEEDUP
        cell = lambda best, blocks: f"{best:.3f} ({statistics.median(blocks):.3f})"  # noqa: E731
        print(f"{task:<16}{cell(rb, b['restricted_ms']):>20}{cell(ra, a['restricted_ms']):>20}{rb / ra:>7.1f}x"
              f"{cell(pb, b['plain_ms']):>17}{cell(pa, a['plain_ms']):>16}{pb / pa:>7.1f}x"
              f"{a['redraws_per_reset']:>9.2f}{a['screened_per_reset']:>10.2f}"
              f"{b['calls_per_reset']:>6.0f}/{a['calls_per_reset']:<4.0f}"
              f"  {'yes' if a['starts_digest'] == b['starts_digest'] else 'NO'}")
    print(f"\ncost of one redraw call (us), as fixed + per slot of the call (least squares over the calls of "
          f"{args.resets} more resets):")
    for task in args.tasks:
        b, a = before[task], after[task]
        after_cost = ("no calls" if math.isnan(a["call_fixed_us"])  # no redraw call to time
                      else f"{a['call_fixed_us']:.0f} + {a['call_per_slot_us']:.1f} per slot")
        print(f"  {task:<16} before {b['call_fixed_us']:.0f} (one slot a call)   after {after_cost}")
    print("\nredraws: candidate starts after the first, per slot reset; screened: those of them the screening "
          "rejected\nbefore simulating them (condition_starts); calls b/a: env_method('reset') calls per VecEnv "
          "reset before/after")
    print(f"requirement (restricted reset >= {REQUIRED_SPEEDUP:g}x faster for every task): "
          f"{'met' if ok else 'NOT met'}")
    return ok


def drive(args: argparse.Namespace) -> int:
    dirty = " (with uncommitted changes)" if git("status", "--porcelain", "--", "envs", "sb3_dnc") else ""
    print(f"baseline {git('rev-parse', '--short', args.baseline)}, current tree at "
          f"{git('rev-parse', '--short', 'HEAD')}{dirty}; {os.cpu_count()} CPUs")
    with tempfile.TemporaryDirectory(prefix="reset_speed_") as temp:
        temp_dir = Path(temp)
        worktree = temp_dir / "baseline"
        git("worktree", "add", "--detach", str(worktree), args.baseline)
        try:
            paths = {"before": package_path(worktree, temp_dir / "before"),
                     "after": package_path(REPOSITORY, temp_dir / "after")}
            results: dict[str, list[dict[str, Any]]] = {"before": [], "after": []}
            for round_ in range(args.rounds):
                for name, path in paths.items():
                    print(f"round {round_ + 1}/{args.rounds}: {name} ...", flush=True)
                    results[name].append(run_worker(path, args))
        finally:
            git("worktree", "remove", "--force", str(worktree))
    return 0 if report(merge(results["before"]), merge(results["after"]), args) else 1


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", default=BASELINE, help="the revision to compare with (default %(default)s)")
    parser.add_argument("--slots", type=int, default=32)
    parser.add_argument("--contexts", type=int, default=4)
    parser.add_argument("--resets", type=int, default=10, help="whole-VecEnv resets per timed block")
    parser.add_argument("--blocks", type=int, default=5, help="timed blocks per process")
    parser.add_argument("--rounds", type=int, default=2, help="processes per revision, alternating")
    parser.add_argument("--partition-samples", type=int, default=10_000)
    parser.add_argument("--threads", type=int, default=None, help="MuJoCo's threads (default: one per core)")
    parser.add_argument("--clock", choices=tuple(CLOCKS), default="cpu",
                        help="cpu: the process's CPU time, all its threads (default); wall: perf_counter")
    parser.add_argument("--tasks", nargs="+", default=list(TASKS))
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.slots % args.contexts:
        parser.error("--slots must be a multiple of --contexts")
    if args.worker:
        worker(args)
        return 0
    return drive(args)


if __name__ == "__main__":
    sys.exit(main())
