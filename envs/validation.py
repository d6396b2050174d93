"""Input and physics checks shared by the task environments.

Small helpers keep bad numbers out of the simulator and turn a numerical blow-up into an ordinary
episode end:

* :class:`ActionChecker` checks an action's (or a VecEnv's batch of actions') shape and finiteness
  (``ValueError`` otherwise) and returns a float64 copy clipped to the action bounds, so NaN or inf can
  never reach ``data.ctrl``. (A physics blow-up is told by :meth:`dnc_envs.simulation.Simulation.unstable`.)
* :func:`check_scalar`, :func:`check_interval`, :func:`check_point`, :func:`check_horizon`,
  :func:`check_render_mode`, :func:`check_image_size` and :func:`render_kwargs` check constructor arguments,
  so that every argument a task accepts either acts or raises a ``ValueError`` naming it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

#: keyword arguments of Gymnasium's ``MujocoEnv`` that only configure rendering; tasks pass them on unchanged
RENDER_KWARGS: tuple[str, ...] = ("render_mode", "width", "height", "camera_id", "camera_name", "max_geom", "visual_options")


class ActionChecker:
    """
    Checks actions and returns them clipped to the bounds as float64 arrays ready for ``data.ctrl``, for one
    action or a batch. The actuators clamp anyway; clipping here makes a control cost see the torque applied.

    :param action_space: the environment's (bounded) action space
    :param n_slots: None to check one action; else a batch of ``n_slots`` actions, one per VecEnv slot
    """

    def __init__(self, action_space: spaces.Box, n_slots: int | None = None) -> None:
        self.shape = action_space.shape if n_slots is None else (n_slots, *action_space.shape)
        self.low = np.asarray(action_space.low, dtype=np.float64)
        self.high = np.asarray(action_space.high, dtype=np.float64)
        self._expected = (
            f"an action of shape {action_space.shape}"
            if n_slots is None
            else f"actions of shape {self.shape} (an action of shape {action_space.shape} for each of the {n_slots} slots)"
        )

    def __call__(self, action: np.ndarray) -> np.ndarray:
        """
        :param action: the action given to ``env.step`` (or the batch given to ``VecEnv.step``)
        :return: a new float64 array, clipped to the bounds
        :raises ValueError: on non-numeric entries, a wrong shape or a NaN/inf entry
        """
        try:
            arr = np.array(action, dtype=np.float64)  # a copy: the caller's array is never modified
        except (TypeError, ValueError) as err:
            raise ValueError(f"Expected {self._expected} of numbers, got {action!r}.") from err
        if arr.shape != self.shape:
            raise ValueError(f"Expected {self._expected}, got shape {arr.shape}.")
        # one cheap sum catches NaN/inf; the exact test only runs if the sum itself is not finite
        if not math.isfinite(arr.sum()) and not np.isfinite(arr).all():
            where = "" if arr.ndim == 1 else f" in slot(s) {np.flatnonzero(~np.isfinite(arr).all(axis=1)).tolist()}"
            raise ValueError(f"Action entries must be finite numbers (no NaN or inf){where}, got {arr}.")
        np.maximum(arr, self.low, out=arr)
        np.minimum(arr, self.high, out=arr)
        return arr


def check_scalar(name: str, value: float, minimum: float = 0.0, strict: bool = False, unit: str = "") -> float:
    """
    Check a constructor argument that must be a finite number at or above a bound.

    :param name: the argument's name, quoted in the error
    :param value: the value given
    :param minimum: smallest allowed value
    :param strict: require ``value > minimum`` instead of ``>=``
    :param unit: unit quoted in the error (e.g. ``"m"``)
    :return: the value as a float
    :raises ValueError: if the value is not a finite number or breaks the bound
    """
    relation = ">" if strict else ">="
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not math.isfinite(number) or number < minimum or (strict and number == minimum):
        raise ValueError(f"{name} must be a finite number {relation} {minimum}{' ' + unit if unit else ''}, got {value!r}.")
    return number


def check_interval(name: str, value: Iterable[float], minimum: float = -math.inf, strict: bool = False) -> tuple[float, float]:
    """
    Check a constructor argument that must be an ordered pair ``(low, high)`` of finite numbers.

    :param name: the argument's name, quoted in the error
    :param value: the pair given
    :param minimum: smallest allowed ``low``
    :param strict: require ``low > minimum`` instead of ``>=``
    :return: ``(low, high)`` as floats
    :raises ValueError: if the value is not two finite numbers, ``low > high`` or ``low`` breaks the bound
    """
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a pair (low, high) of finite numbers, got {value!r}.") from None
    if not (math.isfinite(low) and math.isfinite(high)):
        raise ValueError(f"{name} must be a pair (low, high) of finite numbers, got {value!r}.")
    if low > high:
        raise ValueError(f"{name} must be ordered (low <= high), got {value!r}.")
    if low < minimum or (strict and low == minimum):
        raise ValueError(f"{name} must have low {'>' if strict else '>='} {minimum}, got {value!r}.")
    return low, high


def check_point(name: str, value: Any, size: int = 2) -> np.ndarray:
    """
    Check a constructor argument that must be a point: ``size`` finite numbers (e.g. a centre (x, y)).

    :param name: the argument's name, quoted in the error
    :param value: the value given
    :param size: number of coordinates
    :return: the value as a float64 array (``np.asarray``: a float64 array given is returned as it is)
    :raises ValueError: if the value is not ``size`` finite numbers
    """
    try:
        point = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        point = np.full(0, np.nan)
    if point.shape != (size,) or not np.all(np.isfinite(point)):
        raise ValueError(f"{name} must be {size} finite numbers, got {value!r}.")
    return point


def check_render_mode(value: str | None, modes: Sequence[str]) -> str | None:
    """
    Check a ``render_mode`` argument against an env's ``metadata["render_modes"]``.

    :param value: None or the mode given
    :param modes: the modes the env renders
    :return: the value, unchanged
    :raises ValueError: for any other value
    """
    if value is not None and value not in modes:
        raise ValueError(f"render_mode must be None or one of {modes}, got {value!r}.")
    return value


def check_image_size(name: str, value: int) -> int:
    """
    Check an image size argument (``width``, ``height``) in pixels.

    :param name: the argument's name, quoted in the error
    :param value: the value given
    :return: the value, unchanged
    :raises ValueError: unless the value is a positive integer (Python's or numpy's)
    """
    if not (isinstance(value, int | np.integer) and value > 0):
        raise ValueError(f"{name} must be a positive integer (pixels), got {value!r}.")
    return value


def check_horizon(value: int | None) -> int | None:
    """
    Check a task's ``horizon`` argument: the number of steps after which the task ends an episode itself.

    :param value: None (no horizon of the task's own: the time limit truncates) or an integer >= 1
    :return: the value as an int, or None
    :raises ValueError: for anything else (a bool, a float, zero or a negative number)
    """
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(
            f"horizon must be None (the time limit truncates the episode, as Gymnasium's TimeLimit does) or an "
            f"integer >= 1 (the task terminates the episode after that many steps, as rllab's horizon), got {value!r}."
        )
    return int(value)


def render_kwargs(
    owner: str, kwargs: Mapping[str, Any], accepted: Iterable[str], hints: Mapping[str, str] | None = None
) -> dict[str, Any]:
    """
    Return the rendering options among an environment's extra keyword arguments; any other name is an error.

    A task built on ``MujocoEnv`` passes only these on, so an argument it does not use (e.g. one of
    Gymnasium's ``Ant-v5`` reward weights) is refused instead of being silently ignored.

    :param owner: the environment's class name, quoted in the error
    :param kwargs: the extra keyword arguments given to the constructor
    :param accepted: the constructor's own argument names, listed in the error
    :param hints: optional explanation per refused name (e.g. which argument to use instead)
    :return: the rendering options, a new dict
    :raises ValueError: naming every keyword argument that is not a rendering option
    """
    unknown = [name for name in kwargs if name not in RENDER_KWARGS]
    if unknown:
        hints = hints or {}
        reasons = "; ".join(f"{name}: {hints.get(name, 'not an argument of this task')}" for name in unknown)
        raise ValueError(
            f"{owner} got unsupported keyword argument(s) {', '.join(unknown)} ({reasons}). "
            f"It accepts {', '.join(accepted)} and the rendering options {', '.join(RENDER_KWARGS)}."
        )
    return dict(kwargs)
