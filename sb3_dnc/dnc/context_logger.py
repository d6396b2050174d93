"""A logger for a local learner that writes into the DnC logger under the learner's context prefix."""

from __future__ import annotations

from typing import Any

from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.logger import Logger
from stable_baselines3.common.utils import safe_mean


class ContextLogger(Logger):
    """
    Forwards ``record("train/kl_divergence_loss", v)`` to the parent as ``context_<i>/kl_divergence_loss``.

    Several learners recording the same key would otherwise overwrite each other in the shared logger.
    Dumping is left to the parent.

    :param parent: the algorithm's logger
    :param prefix: key prefix, e.g. ``context_0``
    """

    def __init__(self, parent: Logger, prefix: str) -> None:
        super().__init__(folder=None, output_formats=[])
        self.parent = parent
        self.prefix = prefix

    def _key(self, key: str) -> str:
        return f"{self.prefix}/{key.rsplit('/', 1)[-1]}"

    def record(self, key: str, value: Any, exclude: str | tuple[str, ...] | None = None) -> None:
        self.parent.record(self._key(key), value, exclude)

    def record_mean(self, key: str, value: float | None, exclude: str | tuple[str, ...] | None = None) -> None:
        self.parent.record_mean(self._key(key), value, exclude)

    def dump(self, step: int = 0) -> None:
        pass


def record_episodes(logger: Logger, prefix: str, learner: BaseAlgorithm) -> None:
    """Log a learner's episode statistics (return, length, success rate) under ``prefix``."""
    if learner.ep_info_buffer:
        logger.record(f"{prefix}/ep_rew_mean", safe_mean([info["r"] for info in learner.ep_info_buffer]))
        logger.record(f"{prefix}/ep_len_mean", safe_mean([info["l"] for info in learner.ep_info_buffer]))
    if learner.ep_success_buffer:
        logger.record(f"{prefix}/success_rate", safe_mean(learner.ep_success_buffer))
