"""Batches of observations, arrays or tensors, or dicts of them for Dict observation spaces."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th

# an array or tensor, or a dict of arrays or tensors (Dict observation spaces)
ObservationBatch = Any


def index_observations(observations: ObservationBatch, rows: Any) -> ObservationBatch:
    """
    Rows of a batch of observations.

    :param observations: a batch (array or tensor, or a dict of them)
    :param rows: anything that indexes the first axis: a slice, integer indices, a boolean mask, or None to
        add a batch axis to a single observation
    :return: the selected rows, with the batch's structure
    """
    if isinstance(observations, dict):
        return {key: value[rows] for key, value in observations.items()}
    return observations[rows]


def n_observations(observations: ObservationBatch) -> int:
    """The number of observations in a batch."""
    return len(next(iter(observations.values())) if isinstance(observations, dict) else observations)


def observations_device(observations: ObservationBatch) -> th.device:
    """The device of a batch of tensors (of its first entry, for a dict of tensors)."""
    return (next(iter(observations.values())) if isinstance(observations, dict) else observations).device


def concat_observations(parts: Sequence[ObservationBatch]) -> ObservationBatch:
    """Concatenate batches of tensors (or dicts of tensors) along the batch axis."""
    if isinstance(parts[0], dict):
        return {key: th.cat([part[key] for part in parts]) for key in parts[0]}
    return th.cat(list(parts))


def stack_observations(observations: Sequence[Any]) -> ObservationBatch:
    """Stack single observations (arrays, or dicts of arrays) into a batch."""
    if isinstance(observations[0], dict):
        return {key: np.stack([obs[key] for obs in observations]) for key in observations[0]}
    return np.stack(observations)


def all_finite(observations: ObservationBatch) -> np.ndarray:
    """Per row, whether every entry of the observation is finite (no NaN or infinity); shape (n,)."""
    parts = observations.values() if isinstance(observations, dict) else [observations]
    rows = [np.isfinite(np.asarray(part)).reshape(n_observations(observations), -1).all(axis=1) for part in parts]
    return np.logical_and.reduce(rows)
