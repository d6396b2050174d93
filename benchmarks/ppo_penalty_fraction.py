"""Cost against variance of the PPO learner's subsampled penalty (``penalty_fraction``), at the grid's settings.

A PPO learner adds the Eq. 5 penalty to its loss at every minibatch step. Evaluated on all of every context's
states, the penalty costs n_contexts whole batches of forward and backward passes per minibatch step; evaluated
on a random fraction f of them, it is an unbiased estimate whose gradient is noisier. This script trains DnC
with PPO learners on a task for a few iterations (the benchmark grid's trial, so its settings), builds the
penalty of context 0 from the last iteration, and prints, for fractions around the minibatch's own share
m = batch_size / (n_steps * n_envs) (the default):

* the relative error of the penalty gradient, E ||g_f - g|| / ||g|| over draws (g: the gradient on all states),
  beside that of PPO's own surrogate gradient on one minibatch against the whole batch;
* the CPU milliseconds of one penalty evaluation with its backward pass, beside those of a whole PPO update of
  the context without a penalty, and of one with the penalty at that fraction (ratio to the update without).

    python benchmarks/ppo_penalty_fraction.py --task AntPosition-v0 --iterations 3 --draws 30
"""

from __future__ import annotations

import argparse
import copy
import time
from collections.abc import Callable

import numpy as np
import torch as th

from sb3_dnc.benchmark.trial import TrialSettings, build_model
from sb3_dnc.dnc.penalty import Iteration, PairwiseKLPenalty
from sb3_dnc.dnc.policies import actor_parameters


def cpu_ms(run: Callable[[], object], repeats: int = 1) -> float:
    """CPU milliseconds of this process per call of ``run``."""
    start = time.process_time()
    for _ in range(repeats):
        run()
    return 1000 * (time.process_time() - start) / repeats


def gradient(policy, loss: th.Tensor) -> th.Tensor:
    """The gradient of ``loss`` with respect to the actor's parameters, as one vector."""
    grads = th.autograd.grad(loss, actor_parameters(policy), allow_unused=True)
    return th.cat([g.reshape(-1) if g is not None else th.zeros(p.numel()) for g, p in
                   zip(grads, actor_parameters(policy))])


def relative_error(estimates: list[th.Tensor], exact: th.Tensor) -> float:
    return float(np.mean([((estimate - exact).norm() / exact.norm()).item() for estimate in estimates]))


def surrogate_gradient(learner, rollout, rows: th.Tensor | None) -> th.Tensor:
    """The gradient of PPO's surrogate at the old policy (ratio 1) on some rows of the batch, as PPO forms it."""
    observations = rollout.observations if rows is None else rollout.observations[rows]
    actions = rollout.actions if rows is None else rollout.actions[rows]
    advantages = rollout.advantages if rows is None else rollout.advantages[rows]
    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)
    _, log_prob, _ = learner.policy.evaluate_actions(observations, actions)
    old = log_prob.detach()
    return gradient(learner.policy, -(advantages * th.exp(log_prob - old)).mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="AntPosition-v0")
    parser.add_argument("--budget", default="cpu")
    parser.add_argument("--iterations", type=int, default=3, help="iterations trained before measuring")
    parser.add_argument("--draws", type=int, default=30, help="subsampled penalties per fraction")
    parser.add_argument("--penalty", type=float, default=0.1)
    args = parser.parse_args()
    th.set_num_threads(1)
    th.manual_seed(0)

    cell = {"method": "dnc_ppo", "penalty": args.penalty, "n_contexts": 4, "partition": None, "evaluate": "central",
            "partition_name": "kmeans4"}
    settings = TrialSettings.from_config({"cell": cell, "task": args.task, "seed": 0, "budget": args.budget,
                                          "overrides": {"distillation_period": 1000}})  # no reset: locals differ
    model = build_model(settings, None)
    model.learn(args.iterations * settings.schedule.samples_per_iteration)
    rollouts = [next(learner.rollout_buffer.get(batch_size=None)) for learner in model.learners]
    iteration = Iteration(model.local_policies, model.policy, [r.observations for r in rollouts],
                          model.partition.weights)
    learner, rollout = model.learners[0], rollouts[0]
    penalty = PairwiseKLPenalty.for_context(0, iteration, args.penalty)
    n = len(rollout.observations)
    m = learner.minibatch_fraction
    steps = learner.n_epochs * int(np.ceil(n / learner.batch_size))
    print(f"{args.task}, {args.budget} budget after {args.iterations} iterations: {model.n_contexts} contexts of "
          f"{n} states, minibatch {learner.batch_size} (m = {m:.4f}), {learner.n_epochs} epochs = {steps} steps")

    exact = gradient(learner.policy, penalty(learner.policy))
    surrogate = surrogate_gradient(learner, rollout, None)
    minibatches = [surrogate_gradient(learner, rollout, th.randperm(n)[: learner.batch_size])
                   for _ in range(args.draws)]
    print(f"PPO's own surrogate gradient on one minibatch: relative error {relative_error(minibatches, surrogate):.3f}")

    def update(fraction: float | None) -> float:
        """CPU ms of one update of context 0 from where it is (restored afterwards)."""
        saved = copy.deepcopy((learner.policy.state_dict(), learner.policy.optimizer.state_dict()))
        learner.penalty_fraction = fraction
        spent = cpu_ms(lambda: learner.train(rollout, penalty=None if fraction is None else penalty))
        learner.policy.load_state_dict(saved[0])
        learner.policy.optimizer.load_state_dict(saved[1])
        return spent

    without = update(None)
    print(f"a PPO update of context 0 without penalty: {without:.0f} ms CPU")
    print("fraction   states/context   gradient error   ms per evaluation   update ms   update / without")
    for fraction in (m / 4, m / 2, m, 2 * m, 4 * m, 16 * m, 1.0):
        fraction = min(fraction, 1.0)
        draws = [gradient(learner.policy, penalty.subsample(fraction)(learner.policy)) for _ in range(args.draws)]
        error = relative_error(draws, exact)
        per_call = cpu_ms(lambda f=fraction: penalty.subsample(f)(learner.policy).backward(), repeats=args.draws)
        learner.policy.zero_grad()
        total = update(fraction)
        print(f"{fraction:8.4f}   {max(1, round(fraction * n)):14d}   {error:14.3f}   {per_call:17.2f}   "
              f"{total:9.0f}   {total / without:16.2f}")
    model.get_env().close()


if __name__ == "__main__":
    main()
