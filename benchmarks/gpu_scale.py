"""GPU scaling of the five tasks on MuJoCo Warp, and of DnC on them at the paper's batch per iteration.

Usage::

    python benchmarks/gpu_scale.py                          # one GPU: 1,024, 4,096, 16,384 worlds, five tasks
    python benchmarks/gpu_scale.py --device cpu --tasks AntPosition-v0 --worlds 8 16 --dnc-worlds 8 \\
        --batch-per-context 16 --partition-samples 64 --iterations 1 --env-steps 5   # Warp's CPU device, tiny

For each task it prints:

* **env steps/s** at every ``--worlds``: worlds x VecEnv steps / wall seconds of
  ``dnc_envs.make_batched_vec_env(task, worlds, backend="warp", device=...)`` under random actions drawn
  beforehand (autoresets included, after two untimed steps that compile and load Warp's kernels);
* **DnC samples/s** at the paper's batch (Appendix A: 4 contexts x B, B = 30,000 for the Jaco tasks and 50,000
  for AntPosition and Stairs; ``--batch-per-context`` replaces B): the paper-budget grid trial's model
  (``sb3_dnc.benchmark.trial.build_model``: TRPO learners, the pairwise penalty, the authors' distillation
  schedule, VecNormalize) on ``--dnc-worlds`` slots of the Warp env, ``--iterations`` timed iterations after
  ``--warmup-iterations`` untimed ones; and the share of the env's steps/s at those worlds that DnC keeps;
* **the parts of an iteration**, as shares of its wall time, each timed exclusively (a part's time excludes the
  parts inside it): Warp's physics kernels (``mujoco_warp`` step and forward, their launches included, the
  device synchronised after each), the host<->device copies of the state arrays (qpos, qvel, the readout fields,
  the substep records, the overflow flags, read back after every step; the control upload, n x nu floats, stays
  with the env's host code), resets (start states and the context restriction's rejection sampling, with their
  own kernels and copies), the env's host
  code (task observations and rewards, the VecEnv and its wrappers), policy forwards (every context's rollout
  forward), the local policy updates (penalty and TRPO steps), the critic fit, the distillation, and the rest
  (rollout buffers, GAE, observation tensors, logging);
* **the projected wall time of a paper-budget trial** (one torch thread, as a grid trial): Appendix A's samples
  of the task (4 x B x iterations) divided by the measured DnC samples/s.

``--json PATH`` also writes the figures as JSON. The speed requirements of issue 23 are printed beside the
figures they concern (AntPosition-v0 at 4,096 worlds >= 200,000 env steps/s; DnC >= 50% of its env's steps/s).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch as th

import sb3_dnc.dnc.dnc as dnc_module
from sb3_dnc.benchmark.budgets import PAPER, PAPER_TASKS
from sb3_dnc.benchmark.trial import TrialSettings, build_model, check_worlds, samples_per_iteration
from sb3_dnc.dnc.contexts import find_restriction, unrestricted

DEFAULT_WORLDS = (1024, 4096, 16384)
DEFAULT_DNC_WORLDS = 4000  # divides 4 x 30,000 and 4 x 50,000: 30 or 50 steps per slot, 1,000 slots per context
ANT_STEPS_REQUIRED = 200_000  # AntPosition-v0 at 4,096 worlds, env steps/s
DNC_SHARE_REQUIRED = 0.5  # DnC samples/s over its env's steps/s
PARTS = ("physics", "state copies", "resets", "env host code", "policy forwards", "local updates",
         "critic fit", "distillation")


class Profiler:
    """
    Exclusive wall time of nested, named regions: a region's time excludes that of the regions inside it.

    A region opened with ``absorb=True`` keeps the time of everything inside it (nested regions are not
    counted apart), e.g. a reset's own physics and copies count as the reset.

    :param synchronize: called at the end of every region, so that asynchronous device work lands in it
    """

    def __init__(self, synchronize: Callable[[], None]) -> None:
        self.synchronize = synchronize
        self.seconds: dict[str, float] = {}
        self._stack: list[list] = []  # [name, start, time of the regions inside, absorbing]
        self.enabled = False

    @contextmanager
    def region(self, name: str, absorb: bool = False) -> Iterator[None]:
        if not self.enabled or (self._stack and self._stack[-1][3]):
            yield
            return
        self._stack.append([name, time.perf_counter(), 0.0, absorb])
        try:
            yield
        finally:
            self.synchronize()
            _, start, inner, _ = self._stack.pop()
            elapsed = time.perf_counter() - start
            self.seconds[name] = self.seconds.get(name, 0.0) + elapsed - inner
            if self._stack:
                self._stack[-1][2] += elapsed

    def wrap(self, owner: Any, attribute: str, name: str, absorb: bool = False) -> None:
        """Time every call of ``owner.attribute`` (set on the instance, so only this object is affected)."""
        setattr(owner, attribute, _timed(getattr(owner, attribute), self, name, absorb))


class TimedModule:
    """A module whose named functions run as a profiler region; everything else is the module's."""

    def __init__(self, module: Any, profiler: Profiler, names: tuple[str, ...], region: str) -> None:
        self._module = module
        for function in names:
            setattr(self, function, _timed(getattr(module, function), profiler, region))

    def __getattr__(self, name: str) -> Any:
        return getattr(self._module, name)


class TimedArray:
    """A Warp array whose reads to numpy run as a profiler region (indexing and the rest are the array's)."""

    def __init__(self, array: Any, profiler: Profiler, region: str) -> None:
        self._array = array
        self.numpy = _timed(array.numpy, profiler, region)

    def __getitem__(self, index: Any) -> Any:
        return self._array[index]

    def __getattr__(self, name: str) -> Any:
        return getattr(self._array, name)


def _timed(function: Callable, profiler: Profiler, region: str, absorb: bool = False) -> Callable:
    """``function`` run as a region of ``profiler``."""

    def timed(*args, **kwargs):
        with profiler.region(region, absorb):
            return function(*args, **kwargs)

    return timed


def synchronizer(device: str) -> Callable[[], None]:
    """Wait for the device's queued work (Warp's kernels and torch's), a no-op on the CPU."""
    if not device.startswith("cuda"):
        return lambda: None
    import warp

    def synchronize() -> None:
        warp.synchronize_device(device)
        th.cuda.synchronize()

    return synchronize


def device_name(device: str) -> str:
    """The card's name, or the CPU's model and core count."""
    if device.startswith("cuda"):
        return th.cuda.get_device_name(th.device(device))
    model = platform.processor() or platform.machine()
    if os.path.exists("/proc/cpuinfo"):
        with open("/proc/cpuinfo") as handle:
            names = [line.split(":", 1)[1].strip() for line in handle if line.startswith("model name")]
        model = names[0] if names else model
    return f"CPU ({model}, {os.cpu_count()} cores)"


# ---------------------------------------------------------------------------------------------- env steps/s

def env_steps_per_second(task: str, worlds: int, device: str, steps: int, seed: int = 0) -> float:
    """Worlds x steps / wall seconds of the task's Warp VecEnv under random actions (after two untimed steps)."""
    from dnc_envs import make_batched_vec_env

    venv = make_batched_vec_env(task, worlds, seed=seed, backend="warp", device=device)
    try:
        space = venv.action_space
        rng = np.random.default_rng(seed)
        actions = rng.uniform(space.low, space.high, (steps + 2, worlds, *space.shape)).astype(np.float32)
        for action in actions[:2]:
            venv.step(action)
        start = time.perf_counter()
        for action in actions[2:]:
            venv.step(action)
        return worlds * steps / (time.perf_counter() - start)
    finally:
        venv.close()


# ------------------------------------------------------------------------------------------- DnC samples/s

def dnc_settings(task: str, worlds: int, device: str, batch_per_context: int | None,
                 partition_samples: int | None) -> TrialSettings:
    """The paper-budget grid trial of DnC on the Warp env (the batch and k-means samples replaced if given)."""
    overrides = {key: value for key, value in (("steps_per_context", batch_per_context),
                                               ("n_partition_samples", partition_samples)) if value is not None}
    settings = TrialSettings(task=task, method="dnc", penalty=0.1, n_contexts=4, partition=None, evaluate="central",
                             seed=0, budget="paper", overrides=tuple(sorted(overrides.items())), backend="warp",
                             device=device, worlds=worlds)
    check_worlds(settings)
    return settings


#: DnC's builder of its rollouts' batched forward, before instrument() times it
ROLLOUT_POLICY = dnc_module.rollout_policy


def instrument(model: Any, profiler: Profiler) -> None:
    """Put the profiler's regions around the parts of a DnC iteration (on this model's objects only)."""
    env = model.get_env()
    batched = unrestricted(env)
    sim = batched._sim
    sim._mjw = TimedModule(sim._mjw, profiler, ("step", "forward", "reset_data"), "physics")
    profiler.wrap(sim, "_pull", "state copies")
    profiler.wrap(sim, "_device_array", "state copies")
    sim._device_records = {name: TimedArray(array, profiler, "state copies")
                           for name, array in sim._device_records.items()}
    profiler.wrap(batched._episodes, "reset", "resets", absorb=True)
    restriction = find_restriction(env)
    if restriction is not None and hasattr(restriction, "_restrict"):  # the rejection sampling of started slots
        profiler.wrap(restriction, "_restrict", "resets", absorb=True)
    profiler.wrap(env, "step", "env host code")
    def timed_rollout_policy(*args):
        return _timed(ROLLOUT_POLICY(*args), profiler, "policy forwards")

    dnc_module.rollout_policy = timed_rollout_policy  # DnC's rollouts build their batched forward with it
    for learner in model.learners:
        profiler.wrap(learner, "train", "local updates")
    profiler.wrap(model.critic_fit, "fit", "critic fit")  # a trial fits on its one core, after the updates
    profiler.wrap(model.distiller, "distill", "distillation")


def measure_dnc(settings: TrialSettings, iterations: int, warmup: int) -> dict[str, Any]:
    """DnC's samples/s over ``iterations`` timed iterations and the exclusive seconds of each part."""
    model = build_model(settings, None)
    per_iteration = samples_per_iteration(settings)
    try:
        if warmup:
            model.learn(warmup * per_iteration, reset_num_timesteps=False)
        profiler = Profiler(synchronizer(settings.device))
        instrument(model, profiler)
        profiler.enabled = True
        with profiler.region("rest"):
            start = time.perf_counter()
            model.learn(iterations * per_iteration, reset_num_timesteps=False)
            wall = time.perf_counter() - start
        profiler.enabled = False
    finally:
        model.get_env().close()
    samples = iterations * per_iteration
    parts = {name: profiler.seconds.get(name, 0.0) for name in (*PARTS, "rest")}
    return {"worlds": settings.worlds, "steps_per_slot": per_iteration // settings.worlds,
            "samples_per_iteration": per_iteration, "iterations": iterations, "samples": samples, "wall_s": wall,
            "samples_per_s": samples / wall, "part_seconds": parts,
            "shares_percent": {name: 100 * seconds / wall for name, seconds in parts.items()}}


# -------------------------------------------------------------------------------------------------- report

def measure_task(task: str, args: argparse.Namespace) -> dict[str, Any]:
    """Every figure of one task."""
    # the speed requirements are a GPU's: on Warp's CPU device the script shows its output, no verdict
    result: dict[str, Any] = {"task": task, "judged": args.device.startswith("cuda")}
    result["env_steps_per_s"] = {str(n): env_steps_per_second(task, n, args.device, args.env_steps)
                                 for n in args.worlds}
    settings = dnc_settings(task, args.dnc_worlds, args.device, args.batch_per_context, args.partition_samples)
    dnc = measure_dnc(settings, args.iterations, args.warmup_iterations)
    env_rate = result["env_steps_per_s"].get(str(args.dnc_worlds))
    if env_rate is None:
        env_rate = env_steps_per_second(task, args.dnc_worlds, args.device, args.env_steps)
        result["env_steps_per_s"][str(args.dnc_worlds)] = env_rate
    dnc["share_of_env"] = dnc["samples_per_s"] / env_rate
    result["dnc"] = dnc
    paper_samples = PAPER[task].total_samples
    result["paper_samples"] = paper_samples
    result["projected_hours"] = paper_samples / dnc["samples_per_s"] / 3600
    return result


def verdict(met: bool, result: dict[str, Any]) -> str:
    """A requirement's verdict: "met" or "NOT met" on a GPU, none on Warp's CPU device."""
    if not result["judged"]:
        return "not judged on the CPU device"
    return "met" if met else "NOT met"


def report_lines(result: dict[str, Any]) -> list[str]:
    """The printed lines of one task's figures."""
    task, dnc = result["task"], result["dnc"]
    rates = "   ".join(f"{int(n):,} worlds: {rate:,.0f}" for n, rate in result["env_steps_per_s"].items())
    lines = [task, f"  env steps/s        {rates}"]
    if task == "AntPosition-v0" and "4096" in result["env_steps_per_s"]:
        met = result["env_steps_per_s"]["4096"] >= ANT_STEPS_REQUIRED
        lines.append(f"  requirement: >= {ANT_STEPS_REQUIRED:,} env steps/s at 4,096 worlds: {verdict(met, result)}")
    share = dnc["share_of_env"]
    lines.append(f"  DnC samples/s      {dnc['samples_per_s']:,.0f}  ({dnc['samples_per_iteration']:,} samples per "
                 f"iteration on {dnc['worlds']:,} worlds, {dnc['steps_per_slot']} steps per slot; {dnc['iterations']} "
                 f"iteration(s) in {dnc['wall_s']:.2f} s)")
    lines.append(f"  DnC / env steps/s  {100 * share:.1f}% of {result['env_steps_per_s'][str(dnc['worlds'])]:,.0f} at "
                 f"{dnc['worlds']:,} worlds (requirement >= {100 * DNC_SHARE_REQUIRED:.0f}%: "
                 f"{verdict(share >= DNC_SHARE_REQUIRED, result)})")
    shares = ", ".join(f"{name} {share:.1f}%" for name, share in dnc["shares_percent"].items())
    lines.append(f"  iteration parts    {shares}")
    lines.append(f"  paper-budget trial {result['paper_samples']:,} samples / {dnc['samples_per_s']:,.0f} samples/s = "
                 f"{result['projected_hours']:.2f} h")
    return lines


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--device", default="cuda", help="Warp's and torch's device: cuda, cuda:N or cpu")
    parser.add_argument("--tasks", nargs="+", default=list(PAPER_TASKS), choices=list(PAPER_TASKS))
    parser.add_argument("--worlds", nargs="+", type=int, default=list(DEFAULT_WORLDS),
                        help="world counts of the env steps/s figures")
    parser.add_argument("--dnc-worlds", type=int, default=DEFAULT_DNC_WORLDS,
                        help="slots of DnC's env (must divide 4 x B and be a multiple of 4)")
    parser.add_argument("--iterations", type=int, default=2, help="timed DnC iterations per task")
    parser.add_argument("--warmup-iterations", type=int, default=1, help="untimed DnC iterations before them")
    parser.add_argument("--env-steps", type=int, default=50, help="timed VecEnv steps per world count")
    parser.add_argument("--batch-per-context", type=int, default=None, help="replace Appendix A's B (tiny runs)")
    parser.add_argument("--partition-samples", type=int, default=None,
                        help="replace the 10,000 initial states k-means is fitted on (tiny runs)")
    parser.add_argument("--torch-threads", type=int, default=1,
                        help="torch's CPU threads (a grid trial runs with one; more thrash on a loaded machine)")
    parser.add_argument("--json", default=None, help="also write the figures to this JSON file")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> None:
    args = parse_args(argv)
    from dnc_envs.batched import check_backend

    check_backend("warp", args.device, None)  # before anything is built or compiled
    if args.device.startswith("cuda") and not th.cuda.is_available():
        raise SystemExit(f"--device {args.device}: torch finds no CUDA GPU; use --device cpu")
    th.set_num_threads(args.torch_threads)
    name = device_name(args.device)
    print(f"device: {name} (--device {args.device}; Warp and torch; {args.torch_threads} torch thread(s))", flush=True)
    started = time.perf_counter()
    results = []
    for task in args.tasks:
        results.append(measure_task(task, args))
        print("\n".join(report_lines(results[-1])), flush=True)
    total = time.perf_counter() - started
    print(f"total: {total:.0f} s", flush=True)
    if args.json:
        with open(args.json, "w") as handle:
            json.dump({"device": name, "device_option": args.device, "total_s": total, "tasks": results}, handle, indent=2)


if __name__ == "__main__":
    main()
