"""Whether a DnC-PPO minibatch step is bound by arithmetic or by per-call overhead, measured side by side in one run.

One MLP policy network (the paper's 150-100-50, tanh, AntPosition-v0's 148 observations and 8 actions) takes a
forward and backward pass on 256 rows (PPO's minibatch) and on 1,280 rows (the minibatch and the penalty's 256 states
of each of 4 contexts); then 4 such networks stacked in one batched matrix product per layer (``torch.bmm``, what
stacked simultaneous updates of the contexts would run) against 4 passes one after another. Linear time in the rows
means the arithmetic binds; a stacked pass much cheaper than 4 single ones would mean the overhead does.

    python benchmarks/update_flops.py --threads 2 --rounds 3
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import torch as th

LAYERS = (148, 150, 100, 50, 8)


def weights(stacked: int | None) -> list[th.Tensor]:
    """The layers' weight matrices, of one network or of ``stacked`` networks."""
    shape = (lambda i, o: (i, o)) if stacked is None else (lambda i, o: (stacked, i, o))
    return [(0.05 * th.randn(*shape(i, o))).requires_grad_() for i, o in zip(LAYERS[:-1], LAYERS[1:])]


def forward(layers: list[th.Tensor], x: th.Tensor) -> th.Tensor:
    for depth, weight in enumerate(layers):
        x = x @ weight if x.dim() == 2 else th.bmm(x, weight)
        if depth < len(layers) - 1:
            x = th.tanh(x)
    return x


def milliseconds(step: Callable[[], None], repeats: int) -> float:
    """Milliseconds per call of ``step`` after a warm-up."""
    for _ in range(5):
        step()
    start = time.perf_counter()
    for _ in range(repeats):
        step()
    return 1e3 * (time.perf_counter() - start) / repeats


def flops(rows: int) -> float:
    """Multiply-adds of one forward and backward pass (3 x the forward's), as floating-point operations."""
    return 3 * 2 * rows * sum(i * o for i, o in zip(LAYERS[:-1], LAYERS[1:]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, default=2, help="torch threads")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=50, help="passes timed per figure")
    args = parser.parse_args()
    th.set_num_threads(args.threads)
    single, stacked = weights(None), weights(4)
    for round_ in range(args.rounds):
        times = {}
        for rows in (256, 1280):
            x = th.randn(rows, LAYERS[0])
            times[rows] = milliseconds(lambda x=x: forward(single, x).square().sum().backward(), args.repeats)
        x4 = th.randn(4, 1280, LAYERS[0])
        together = milliseconds(lambda x4=x4: forward(stacked, x4).square().sum().backward(), args.repeats)
        print(f"round {round_}: one network 256 rows {times[256]:.2f} ms ({flops(256) / times[256] / 1e6:.1f} GFLOP/s), "
              f"1,280 rows {times[1280]:.2f} ms ({flops(1280) / times[1280] / 1e6:.1f} GFLOP/s), ratio "
              f"{times[1280] / times[256]:.2f} for 5x the rows; 4 stacked x 1,280 rows {together:.2f} ms against "
              f"4 x {times[1280]:.2f} = {4 * times[1280]:.2f} ms one after another ({together / (4 * times[1280]):.2f})",
              flush=True)


if __name__ == "__main__":
    main()
