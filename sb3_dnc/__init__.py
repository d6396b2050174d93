"""sb3-dnc: Divide-and-Conquer Reinforcement Learning as a Stable-Baselines3 plugin."""

import dnc_envs  # noqa: F401  (registers the paper's tasks, so DnC("Picking-v0") works)

from sb3_dnc import dnc
from sb3_dnc.dnc import *  # noqa: F403  (the public API is the algorithm package's)

__version__ = "0.1.0"

__all__ = [*dnc.__all__, "__version__"]
