"""sb3-dnc: Divide-and-Conquer Reinforcement Learning as a Stable-Baselines3 plugin."""

import dnc_envs  # noqa: F401  (registers the paper's tasks, so DnC("Picking-v0") works)

from sb3_dnc.dnc import (
    VARIANTS,
    ContextPartition,
    DnC,
    FunctionPartition,
    GridPartition,
    KMeansPartition,
    LocalEnsemble,
    PenalizedTRPO,
)

__version__ = "0.1.0"

__all__ = [
    "VARIANTS",
    "ContextPartition",
    "DnC",
    "FunctionPartition",
    "GridPartition",
    "KMeansPartition",
    "LocalEnsemble",
    "PenalizedTRPO",
    "__version__",
]
