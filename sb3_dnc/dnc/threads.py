"""How DnC uses the CPUs: the rollouts leave them to the simulator's threads, the updates give them to torch."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import joblib
import torch as th


def usable_cpus() -> int:
    """The CPUs this process may use (``joblib.cpu_count``: CPU affinity and cgroup quotas, not the machine's)."""
    return joblib.cpu_count()


@contextmanager
def torch_threads(n_threads: int | None) -> Iterator[None]:
    """
    Torch's intra-op threads set to ``n_threads`` for the duration (None: unchanged), then restored: the updates can
    use every core while the env is idle, and the rollouts keep the threads the user gave torch beside MuJoCo's.

    :param n_threads: torch's threads inside the context
    """
    previous = th.get_num_threads()
    if n_threads is None or n_threads == previous:
        yield
        return
    th.set_num_threads(n_threads)
    try:
        yield
    finally:
        th.set_num_threads(previous)
