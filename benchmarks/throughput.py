"""Samples per second of DnC (4 contexts) against sb3-contrib TRPO with the same batch, n_envs and network.

Runs are alternated in one process session (TRPO, DnC, TRPO, DnC, ...) so that machine load affects both
alike. Every figure is given per wall-clock second and per second of this process's CPU time: on a machine
shared with other jobs the CPU-time figures measure the cost per sample, the wall-clock ones also the load.
Each run times ``learn`` over a fixed number of iterations after construction (DnC's one-off partition
sampling is reported on its own line). The DnC run distils once per ``--distillation-period``
iterations with the default distillation settings, so set the period to the number of iterations to
include one full distillation per run; with the authors' schedule (the shipped configuration's) the central
policy also takes one distillation epoch every other iteration. The distillation's share of DnC's time is
printed on its own line; the last line is the requirement's figure.

    python benchmarks/throughput.py --env Ant-v5 --n-envs 8 --n-steps 512 --iterations 10 --rounds 3

``--compare-batched`` instead measures DnC on one of the project's tasks (default AntPosition-v0) three
ways, each run in a fresh process, alternated per round: the ``--baseline`` revision's code (the project
before the batched env and the learner-side speed-ups, extracted with ``git archive``) on a DummyVecEnv,
today's code on a DummyVecEnv, and today's code on the batched VecEnv (``dnc_envs.make_batched_vec_env``,
``--threads`` threads). It prints where each run's time goes (environment steps, the rollout policy
forward, the rest of the rollouts, the local TRPO updates, the critics fitted together, the distillation);
the last line is that requirement's figure, batched against the baseline's DummyVecEnv path.

    python benchmarks/throughput.py --compare-batched --rounds 3

``--physics-ratio`` measures what the speed issue asks (docs/benchmarks/throughput.rst): in one process, alternated
per round, DnC's samples/s with TRPO, PPO and A2C learners (the shipped hyperparameters of the task, with
``--n-steps`` per slot and PPO's 10 epochs of minibatches of 256) against the steps/s of its own batched VecEnv under
random actions, and SB3's PPO at the same settings as the anchor; each DnC run's steady-state iterations (after a
warm-up iteration) and where their time goes, and the ratio the rollouts alone would give (the bound of any
learner-side speed-up).

    python benchmarks/throughput.py --physics-ratio --env AntPosition-v0 --n-envs 8 --n-steps 512 --threads 2
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
import warnings
from collections.abc import Callable
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import torch as th
from sb3_contrib import TRPO
from stable_baselines3.common.env_util import make_vec_env

from sb3_dnc import DnC

NET = dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]))
#: the project before the batched env and the learner-side speed-ups (the parent of their first commit)
BASELINE = "f51cceb"
#: the batched env's required speed-up of DnC over the baseline's DummyVecEnv path (target 1.6)
BATCHED_BOUND = 1.35
#: the parts of a DnC run timed by --compare-batched, in print order
PARTS = ("env steps", "policy forward", "rollouts, the rest", "TRPO updates", "critics together", "distillation",
         "other")


class Seconds:
    """Wall-clock and CPU (process) seconds, measured together."""

    def __init__(self) -> None:
        self.wall = 0.0
        self.cpu = 0.0

    def add(self, function: Callable[..., Any], *args: Any, **kwargs: Any) -> Any:
        """Call ``function`` and add its seconds."""
        wall, cpu = time.perf_counter(), time.process_time()
        try:
            return function(*args, **kwargs)
        finally:
            self.wall += time.perf_counter() - wall
            self.cpu += time.process_time() - cpu


class Stopwatch(Seconds):
    """Wraps a callable and adds up the seconds spent in it."""

    def __init__(self, function: Callable[..., Any]) -> None:
        super().__init__()
        self.function = function

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.add(self.function, *args, **kwargs)


def trpo_run(args, seed: int) -> tuple[float, float]:
    """Samples per wall-clock and per CPU second of sb3-contrib TRPO."""
    env = make_vec_env(args.env, n_envs=args.n_envs, seed=seed)
    model = TRPO("MlpPolicy", env, n_steps=args.n_steps, policy_kwargs=NET, seed=seed)
    samples = args.iterations * args.n_steps * args.n_envs
    learning = Seconds()
    learning.add(model.learn, samples)
    env.close()
    return samples / learning.wall, samples / learning.cpu


def dnc_run(args, seed: int) -> tuple[float, float, float, float]:
    """Samples per wall-clock and per CPU second of DnC, the share of its CPU time spent distilling, and its
    set-up seconds."""
    env = make_vec_env(args.env, n_envs=args.n_envs, seed=seed)
    start = time.perf_counter()
    model = DnC(
        "MlpPolicy",
        env,
        n_contexts=4,
        n_steps=args.n_steps,
        penalty=args.penalty,
        distillation_period=args.distillation_period,
        distillation_kwargs=dict(between_distillations=args.distillation_schedule),
        policy_kwargs=NET,
        seed=seed,
    )
    setup = time.perf_counter() - start
    distillation = Stopwatch(model.distiller.distill)  # every distillation, full or one epoch, goes through it
    model.distiller.distill = distillation
    samples = args.iterations * args.n_steps * args.n_envs
    learning = Seconds()
    learning.add(model.learn, samples)
    assert model.n_distillations == args.iterations // args.distillation_period
    env.close()
    return samples / learning.wall, samples / learning.cpu, distillation.cpu / learning.cpu, setup


def timed_dnc_run(args, seed: int, batched: bool) -> dict[str, Any]:
    """
    One DnC run on the task with the env stepped by a DummyVecEnv or the batched VecEnv, with each part timed.

    Works with older revisions of the code too: parts they lack (the critics fitted together) count 0.

    :return: samples per wall-clock and per CPU second, and the wall-clock and CPU seconds of each part
    """
    import dnc_envs

    env = (dnc_envs.make_batched_vec_env(args.env, args.n_envs, seed=seed, n_threads=args.threads) if batched
           else make_vec_env(args.env, n_envs=args.n_envs, seed=seed))
    schedule = ({"distillation_kwargs": {"between_distillations": args.distillation_schedule}}
                if "distillation_kwargs" in inspect.signature(DnC).parameters  # today's layout, or the flat one's
                else {"distillation_schedule": args.distillation_schedule})
    model = DnC("MlpPolicy", env, n_contexts=4, n_steps=args.n_steps, penalty=args.penalty,
                distillation_period=args.distillation_period, policy_kwargs=NET, seed=seed, **schedule)
    watches = {part: Seconds() for part in PARTS}
    model.env.step = partial(watches["env steps"].add, model.env.step)
    time_rollout_forward(model, watches["policy forward"])
    for learner in model.learners:
        learner.train = partial(watches["TRPO updates"].add, learner.train)
    if hasattr(model, "critic_fit"):  # today's: the critics fitted together
        model.critic_fit.fit = partial(watches["critics together"].add, model.critic_fit.fit)
    elif hasattr(model, "_finish_critic_fit"):  # the wall the critics add after the policy updates
        model._finish_critic_fit = partial(watches["critics together"].add, model._finish_critic_fit)
    model.distiller.distill = partial(watches["distillation"].add, model.distiller.distill)
    rollouts = Seconds()
    model.collect_rollouts = partial(rollouts.add, model.collect_rollouts)
    samples = args.iterations * args.n_steps * args.n_envs
    learning = Seconds()
    learning.add(model.learn, samples)
    env.close()
    for clock in ("wall", "cpu"):
        inside = sum(getattr(watches[part], clock) for part in ("env steps", "policy forward"))
        setattr(watches["rollouts, the rest"], clock, getattr(rollouts, clock) - inside)
        timed = getattr(rollouts, clock) + sum(getattr(watches[p], clock) for p in PARTS[3:6])
        setattr(watches["other"], clock, getattr(learning, clock) - timed)
    return {"wall": samples / learning.wall, "cpu": samples / learning.cpu,
            "parts": {part: (watch.wall, watch.cpu) for part, watch in watches.items()}}


def time_rollout_forward(model: DnC, watch: Seconds) -> None:
    """Time the batched forward of DnC's rollouts: a module function today, a method in older revisions."""
    if hasattr(model, "_rollout_policy"):
        make_policy = model._rollout_policy
        model._rollout_policy = lambda: partial(watch.add, make_policy())
        return
    import sb3_dnc.dnc.dnc as dnc_module

    make_policy = dnc_module.rollout_policy
    dnc_module.rollout_policy = lambda *args: partial(watch.add, make_policy(*args))


def baseline_tree(revision: str, folder: str) -> str:
    """Extract the packages of a revision of this repository into ``folder``; return the path to put first."""
    repository = Path(__file__).resolve().parents[1]
    archive = subprocess.run(["git", "-C", str(repository), "archive", revision, "sb3_dnc", "envs"],
                             check=True, capture_output=True).stdout
    archive_path = Path(folder) / "code.tar"
    archive_path.write_bytes(archive)
    with tarfile.open(archive_path) as tar:
        tar.extractall(folder, filter="data")
    os.symlink("envs", Path(folder) / "dnc_envs")  # setup.cfg maps the package dnc_envs to the folder envs
    return folder


def run_worker(args, kind: str, seed: int, pythonpath: str | None = None) -> dict[str, Any]:
    """A :func:`timed_dnc_run` in a fresh process (with an older revision's packages first on the path)."""
    command = [sys.executable, __file__, "--worker", kind, "--seed", str(seed), "--env", args.env, "--n-envs",
               str(args.n_envs), "--n-steps", str(args.n_steps), "--iterations", str(args.iterations),
               "--distillation-period", str(args.distillation_period), "--distillation-schedule",
               args.distillation_schedule, "--penalty", str(args.penalty), "--threads", str(args.threads)]
    environment = dict(os.environ)
    if pythonpath is not None:
        environment["PYTHONPATH"] = os.pathsep.join([pythonpath, environment.get("PYTHONPATH", "")])
    output = subprocess.run(command, check=True, capture_output=True, text=True, env=environment).stdout
    return json.loads(output.strip().splitlines()[-1])


def compare_batched(args) -> None:
    """Baseline DummyVecEnv, today's DummyVecEnv and today's batched env, alternated; print speeds and parts."""
    kinds = {f"baseline {args.baseline}, DummyVecEnv": "dummy", "DnC now, DummyVecEnv": "dummy",
             f"DnC now, batched ({args.threads} threads)": "batched"}
    print(f"DnC on {args.env}: {args.n_envs} slots, batch {args.n_steps * args.n_envs} per iteration, {args.iterations} "
          f"iterations per run, distillation every {args.distillation_period} ({args.distillation_schedule} schedule); "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    results: dict[str, list[dict[str, Any]]] = {name: [] for name in kinds}
    with tempfile.TemporaryDirectory() as folder:
        old = baseline_tree(args.baseline, folder)
        for round_ in range(args.rounds):
            for name, kind in kinds.items():
                results[name].append(run_worker(args, kind, round_, old if name.startswith("baseline") else None))
            print(f"round {round_}: " + ", ".join(f"{name} {runs[-1]['wall']:.0f} samples/s ({runs[-1]['cpu']:.0f} per "
                                                   f"CPU s)" for name, runs in results.items()), flush=True)
    medians = {name: (np.median([r["wall"] for r in runs]), np.median([r["cpu"] for r in runs]))
               for name, runs in results.items()}
    print(f"\nmedians of {args.rounds} rounds, samples per second (per CPU second):")
    for name, (wall, cpu) in medians.items():
        print(f"  {name:<40} {wall:7.0f} ({cpu:.0f})")
    print("\nwhere the time goes, median seconds per run, wall-clock (CPU):")
    print(f"  {'':<20}" + "".join(f"{name[:28]:>32}" for name in kinds))
    for part in PARTS:
        cells = [f"{np.median([r['parts'][part][0] for r in runs]):.1f} ({np.median([r['parts'][part][1] for r in runs]):.1f})"
                 for runs in results.values()]
        print(f"  {part:<20}" + "".join(f"{cell:>32}" for cell in cells))
    names = list(kinds)
    now_dummy = medians[names[2]][0] / medians[names[1]][0]
    print(f"\nbatched env / DummyVecEnv, today's code: {now_dummy:.2f}x")
    ratio = medians[names[2]][0] / medians[names[0]][0]
    verdict = "OK" if ratio >= BATCHED_BOUND else "TOO SLOW"
    print(f"requirement: DnC batched / baseline DummyVecEnv samples_per_s: {ratio:.2f}x (bound {BATCHED_BOUND}, "
          f"target 1.6) {verdict}")


#: the shipped hyperparameter file of each learner's DnC method
SHIPPED_METHOD = {"trpo": "dnc", "ppo": "dnc_ppo", "a2c": "dnc_a2c"}
#: the parts of a DnC iteration --physics-ratio times, in print order
ITERATION_PARTS = ("env step", "policy forward", "rollout, the rest", "local updates", "critic fit", "distillation",
                   "other")


def shipped_dnc(args, learner: str, seed: int, fisher_sub_sampling_factor: int = 1) -> DnC:
    """DnC on the task with the learner's shipped hyperparameters, ``--n-steps`` per slot and the batched VecEnv."""
    import dnc_envs
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_dnc import shipped
    from sb3_dnc.dnc.local_learner import constructor_parameters

    entry = shipped.method_entries(SHIPPED_METHOD[learner])[args.env]
    kwargs = {key: value for key, value in entry.items()
              if key in constructor_parameters(DnC) and key not in ("policy", "policy_kwargs")}
    kwargs["local_kwargs"] = dict(kwargs.get("local_kwargs", {}))
    if learner == "ppo":
        kwargs["local_kwargs"].update(n_epochs=10, batch_size=256)  # the DnC-PPO set-up
    if fisher_sub_sampling_factor != 1:
        kwargs["local_kwargs"]["fisher_sub_sampling_factor"] = fisher_sub_sampling_factor
    env = dnc_envs.make_batched_vec_env(args.env, args.n_envs, seed=seed, n_threads=args.threads)
    if entry.get("normalize"):
        env = VecNormalize(env)
    kwargs.update(local_learner=learner, n_steps=args.n_steps, policy_kwargs=dict(NET, log_std_init=0.0), seed=seed)
    return DnC("MlpPolicy", env, **kwargs)


def timed_iterations(model: DnC, iterations: int) -> tuple[float, dict[str, float]]:
    """Samples per second of ``iterations`` more iterations, and the seconds of each part (wall-clock)."""
    watches = {part: Seconds() for part in ITERATION_PARTS}
    model.env.step = partial(watches["env step"].add, model.env.step)
    time_rollout_forward(model, watches["policy forward"])
    for learner in model.learners:
        learner.train = partial(watches["local updates"].add, learner.train)
    model.critic_fit.fit = partial(watches["critic fit"].add, model.critic_fit.fit)
    model.distiller.distill = partial(watches["distillation"].add, model.distiller.distill)
    rollouts = Seconds()
    model.collect_rollouts = partial(rollouts.add, model.collect_rollouts)
    samples = iterations * model.samples_per_iteration
    learning = Seconds()
    learning.add(model.learn, samples, reset_num_timesteps=False)
    parts = {part: watch.wall for part, watch in watches.items()}
    parts["rollout, the rest"] = rollouts.wall - parts["env step"] - parts["policy forward"]
    # a critic fit on a second thread overlaps the local updates: its seconds are not the iteration's
    serial = ("local updates", "distillation") + (() if model.critic_fit.runs_concurrently else ("critic fit",))
    parts["other"] = learning.wall - rollouts.wall - sum(parts[p] for p in serial)
    return samples / learning.wall, parts


def random_action_rate(args, seed: int, steps: int) -> float:
    """Steps per second of the task's batched VecEnv (same slots and threads) under uniform random actions."""
    import dnc_envs

    env = dnc_envs.make_batched_vec_env(args.env, args.n_envs, seed=seed, n_threads=args.threads)
    env.reset()
    rng = np.random.default_rng(seed)
    low, high = env.action_space.low, env.action_space.high
    actions = [rng.uniform(low, high, size=(args.n_envs, *low.shape)).astype(np.float32) for _ in range(64)]
    start = time.perf_counter()
    for step in range(steps // args.n_envs):
        env.step(actions[step % len(actions)])
    rate = (steps // args.n_envs) * args.n_envs / (time.perf_counter() - start)
    env.close()
    return rate


def sb3_ppo_rate(args, seed: int, iterations: int) -> float:
    """Samples per second of SB3's PPO at the anchor's settings (10 epochs, minibatch 256, the same network)."""
    import dnc_envs
    from stable_baselines3 import PPO

    env = dnc_envs.make_batched_vec_env(args.env, args.n_envs, seed=seed, n_threads=args.threads)
    model = PPO("MlpPolicy", env, n_steps=args.n_steps, batch_size=256, n_epochs=10, policy_kwargs=NET, seed=seed)
    model.learn(args.n_steps * args.n_envs)  # warm-up
    samples = iterations * args.n_steps * args.n_envs
    start = time.perf_counter()
    model.learn(samples, reset_num_timesteps=False)
    rate = samples / (time.perf_counter() - start)
    env.close()
    return rate


def physics_ratio(args) -> None:
    """DnC (TRPO, PPO, A2C learners) and SB3's PPO against the env's random-action rate, alternated per round."""
    learners = [(learner, threads, factor, steps) for learner in args.learners for threads in args.update_threads
                for factor in (args.fisher_factors if learner == "trpo" else [1]) for steps in args.optimizer_steps]
    names = {case: case[0] + (f"/{case[1] or 'all'}" if len(args.update_threads) > 1 else "")
             + (f"/F{case[2]}" if case[0] == "trpo" and len(args.fisher_factors) > 1 else "")
             + (f"/{case[3]}" if len(args.optimizer_steps) > 1 else "") for case in learners}
    print(f"{args.env}: {args.n_envs} slots, {args.threads} MuJoCo threads, {args.n_steps} steps per slot per iteration "
          f"({args.n_steps * args.n_envs} samples), {args.iterations} timed iterations per run after 1 warm-up, "
          f"{args.rounds} rounds, torch threads in the updates {args.update_threads} (0: every usable CPU); "
          f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    ratios: dict[str, list[float]] = {name: [] for name in (*names.values(), "SB3 PPO")}
    # the ratio the rollouts alone would give (the updates, the critic fit and the distillation costing nothing)
    bounds: dict[str, list[float]] = {name: [] for name in names.values()}
    parts: dict[str, list[dict[str, float]]] = {name: [] for name in names.values()}
    overlapped: dict[str, bool] = {}  # critics fitted on a second thread: their seconds overlap the local updates
    for round_ in range(args.rounds):
        line = []
        for case in (*learners, "SB3 PPO"):
            name = names.get(case, case)
            steps = args.iterations * args.n_steps * args.n_envs
            before = random_action_rate(args, round_, steps // 2)
            if case == "SB3 PPO":
                rate = sb3_ppo_rate(args, round_, args.iterations)
            else:
                model = shipped_dnc(args, case[0], round_, fisher_sub_sampling_factor=case[2])
                model.update_threads = case[1] or None
                if case[3] == "loop":  # torch's CPU default: one step per tensor (the same arithmetic)
                    for optimizer in (*(local.optimizer for local in model.local_policies), model.distiller.optimizer):
                        for group in optimizer.param_groups:
                            if "foreach" in group:
                                group["foreach"] = False
                with warnings.catch_warnings():  # the shipped R does not distil in a benchmark's few iterations
                    warnings.simplefilter("ignore", UserWarning)
                    model.learn(model.samples_per_iteration)  # warm-up: the first iteration, and the partition
                    rate, seconds = timed_iterations(model, args.iterations)
                overlapped[name] = model.critic_fit.runs_concurrently and model.critic_fit.deferred
                parts[name].append({part: value / args.iterations for part, value in seconds.items()})
                rollout_seconds = sum(seconds[part] for part in ("env step", "policy forward", "rollout, the rest"))
                model.get_env().close()
            env_rate = 0.5 * (before + random_action_rate(args, round_, steps // 2))  # the env's, around the run
            if name in bounds:
                bounds[name].append(steps / rollout_seconds / env_rate)
            ratios[name].append(rate / env_rate)
            line.append(f"{name} {rate:.0f}/{env_rate:.0f} = {rate / env_rate:.2f}")
        print(f"round {round_}: " + ", ".join(line), flush=True)
    print("\nwhere a DnC iteration's time goes, median seconds (share; a critic fit on a second thread overlaps the "
          "local updates and is no share):")
    print(f"  {'':<20}" + "".join(f"{'DnC-' + name.upper():>18}" for name in parts))
    for part in ITERATION_PARTS:
        cells = []
        for name in parts:
            value = np.median([p[part] for p in parts[name]])
            total = np.median([sum(v for k, v in p.items() if k != "critic fit" or not overlapped[name])
                               for p in parts[name]])
            cells.append(f"{value:.3f} ({100 * value / total:.0f}%)")
        print(f"  {part:<20}" + "".join(f"{cell:>18}" for cell in cells))
    print("\nDnC's (or SB3 PPO's) samples/s over its env's random-action steps/s, median of rounds "
          "(requirement: TRPO >= 0.5, PPO >= 0.3):")
    for name, values in ratios.items():
        print(f"  {name:<10} {np.median(values):.3f}  (rounds: {', '.join(f'{v:.3f}' for v in values)})")
    print("\nthe bound of the rollouts alone: DnC's samples/s over the env's if the updates, the critic fit and the "
          "distillation cost nothing (env step with DnC's wrappers, the stacked forward, the buffers), median of rounds:")
    for name, values in bounds.items():
        print(f"  {name:<10} {np.median(values):.3f}  (rounds: {', '.join(f'{v:.3f}' for v in values)})")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", default="Ant-v5")
    parser.add_argument("--n-envs", type=int, default=8, help="slots, a multiple of 4 (2 per context by default)")
    parser.add_argument("--n-steps", type=int, default=512, help="steps per slot per iteration")
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--distillation-period", type=int, default=10)
    parser.add_argument("--distillation-schedule", default="authors", choices=["authors", "paper"])
    parser.add_argument("--penalty", type=float, default=0.1)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--compare-batched", action="store_true",
                        help="DnC: the baseline revision's DummyVecEnv path against today's batched env")
    parser.add_argument("--baseline", default=BASELINE, help="--compare-batched: the revision to compare with")
    parser.add_argument("--threads", type=int, default=2, help="--compare-batched: threads of the batched env")
    parser.add_argument("--learners", nargs="+", default=["trpo", "ppo", "a2c"], choices=list(SHIPPED_METHOD),
                        help="--physics-ratio: DnC's learners to measure")
    parser.add_argument("--update-threads", nargs="+", type=int, default=[0],
                        help="--physics-ratio: torch threads of DnC's updates, each measured (0: every usable CPU)")
    parser.add_argument("--fisher-factors", nargs="+", type=int, default=[1],
                        help="--physics-ratio: the TRPO learners' fisher_sub_sampling_factor, each measured")
    parser.add_argument("--optimizer-steps", nargs="+", choices=["foreach", "loop"], default=["foreach"],
                        help="--physics-ratio: the optimizers' steps, each measured: every tensor in one call (DnC's "
                             "default) or torch's CPU default of one call per tensor")
    parser.add_argument("--physics-ratio", action="store_true",
                        help="DnC with each learner (and SB3's PPO) against its batched env's random-action rate")
    parser.add_argument("--worker", choices=["dummy", "batched"], help=argparse.SUPPRESS)
    parser.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    th.set_num_threads(1)
    import dnc_envs  # noqa: F401  (the project's task ids)

    if args.worker is not None:
        print(json.dumps(timed_dnc_run(args, args.seed, batched=args.worker == "batched")))
        return
    if args.physics_ratio:
        if args.env == "Ant-v5":
            args.env = "AntPosition-v0"  # the requirement's task
        physics_ratio(args)
        return
    if args.compare_batched:
        if args.env == "Ant-v5":
            args.env = "AntPosition-v0"  # the requirement's task
        compare_batched(args)
        return

    batch = args.n_steps * args.n_envs
    print(f"env {args.env}, n_envs {args.n_envs}, batch {batch} per iteration (DnC: {batch // 4} per context), "
          f"{args.iterations} iterations per run, DnC distils every {args.distillation_period} "
          f"({args.distillation_schedule} schedule)")
    trpo, dnc, trpo_cpu, dnc_cpu, shares, setups = [], [], [], [], [], []
    for round_ in range(args.rounds):
        wall, cpu = trpo_run(args, seed=round_)
        trpo.append(wall)
        trpo_cpu.append(cpu)
        wall, cpu, share, setup = dnc_run(args, seed=round_)
        dnc.append(wall)
        dnc_cpu.append(cpu)
        shares.append(share)
        setups.append(setup)
        print(f"round {round_}: TRPO {trpo[-1]:.0f} samples/s ({trpo_cpu[-1]:.0f} per CPU s), DnC {dnc[-1]:.0f} "
              f"samples/s ({dnc_cpu[-1]:.0f} per CPU s), ratio {dnc[-1] / trpo[-1]:.3f} "
              f"(CPU {dnc_cpu[-1] / trpo_cpu[-1]:.3f}), distillation {100 * share:.1f}% of DnC's CPU time")
    print(f"TRPO samples_per_s: {np.median(trpo):.0f}, per CPU second {np.median(trpo_cpu):.0f} (medians of {args.rounds})")
    print(f"DnC samples_per_s: {np.median(dnc):.0f}, per CPU second {np.median(dnc_cpu):.0f} (medians of {args.rounds})")
    print(f"DnC one-off set-up (partition from 10,000 initial states): {np.median(setups):.1f} s")
    print(f"DnC distillation share of learn time (CPU): {100 * np.median(shares):.1f}% (median of {args.rounds})")
    print(f"ratio DnC/TRPO samples per CPU second: {np.median(dnc_cpu) / np.median(trpo_cpu):.3f}")
    print(f"ratio DnC/TRPO samples_per_s: {np.median(dnc) / np.median(trpo):.3f}")

if __name__ == "__main__":
    main()
