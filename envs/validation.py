"""Input and physics checks shared by the task environments.

Small helpers keep bad numbers out of the simulator and turn a numerical blow-up into an ordinary
episode end:

* :func:`validate_action` (or the bounds-caching :class:`ActionChecker`) checks an action's shape and
  finiteness (``ValueError`` otherwise) and returns a float64 copy clipped to the action bounds, so
  NaN or inf can never reach ``data.ctrl``.
* :class:`InstabilityMonitor` tells whether the last ``mj_step`` calls went unstable: non-finite
  ``qpos``/``qvel`` or one of MuJoCo's bad-state warnings, which MuJoCo raises when it silently resets
  the state after a divergence (so checking ``qpos`` alone would miss it).
* :func:`check_scalar`, :func:`check_interval` and :func:`render_kwargs` check constructor arguments, so
  that every argument a task accepts either acts or raises a ``ValueError`` naming it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import mujoco
import numpy as np
from gymnasium import spaces

# MuJoCo resets mjData itself when it meets these, so their counters are the reliable signal.
_BAD_STATE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)

#: keyword arguments of Gymnasium's ``MujocoEnv`` that only configure rendering; tasks pass them on unchanged
RENDER_KWARGS: tuple[str, ...] = ("render_mode", "width", "height", "camera_id", "camera_name", "max_geom", "visual_options")


def validate_action(action: np.ndarray, action_space: spaces.Box, clip: bool = True) -> np.ndarray:
    """
    Check an action and return it as a float64 array ready for ``data.ctrl``.

    For per-step use prefer an :class:`ActionChecker`, which caches the bounds.

    :param action: the action given to ``env.step``
    :param action_space: the environment's (bounded) action space
    :param clip: clip the action into the space's bounds (the actuators clamp anyway; clipping here
        makes a control cost see the torque actually applied)
    :return: a new float64 array of the space's shape
    :raises ValueError: if the shape differs from ``action_space.shape`` or any entry is NaN or inf
    """
    return ActionChecker(action_space, clip=clip)(action)


class ActionChecker:
    """
    Callable form of :func:`validate_action` with the bounds converted once, for one action or a batch.

    :param action_space: the environment's (bounded) action space
    :param clip: clip actions into the space's bounds
    :param n_slots: None to check one action; else a batch of ``n_slots`` actions, one per VecEnv slot
    """

    def __init__(self, action_space: spaces.Box, clip: bool = True, n_slots: int | None = None) -> None:
        self.shape = action_space.shape if n_slots is None else (n_slots, *action_space.shape)
        self.low = np.asarray(action_space.low, dtype=np.float64)
        self.high = np.asarray(action_space.high, dtype=np.float64)
        self.clip = clip
        self._expected = (
            f"an action of shape {action_space.shape}"
            if n_slots is None
            else f"actions of shape {self.shape} (an action of shape {action_space.shape} for each of the {n_slots} slots)"
        )

    def __call__(self, action: np.ndarray) -> np.ndarray:
        """
        :param action: the action given to ``env.step`` (or the batch given to ``VecEnv.step``)
        :return: a new float64 array, clipped if ``clip``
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
        if self.clip:
            np.maximum(arr, self.low, out=arr)
            np.minimum(arr, self.high, out=arr)
        return arr


class InstabilityMonitor:
    """
    Detect a physics blow-up between two calls of :meth:`check`.

    :param data: the simulation data to watch
    """

    def __init__(self, data: mujoco.MjData) -> None:
        self._data = data
        # a view into data's memory, taken once: reading it costs a fifth of data.warning.number
        self._warning_numbers = data.warning.number
        self._warning_ids = [int(w) for w in _BAD_STATE_WARNINGS]
        self._last_count = self._warning_count()

    def _warning_count(self) -> int:
        numbers = self._warning_numbers
        return sum(int(numbers[i]) for i in self._warning_ids)

    def reset(self) -> None:
        """Forget warnings raised so far (call after each episode reset)."""
        self._last_count = self._warning_count()

    def check(self) -> bool:
        """
        :return: True if ``qpos``/``qvel`` hold a non-finite (or overflowing) value now, or MuJoCo reported
            a bad state since the last call
        """
        count = self._warning_count()
        warned = count != self._last_count
        self._last_count = count
        qpos, qvel = self._data.qpos, self._data.qvel
        # a sum of squares is NaN/inf iff an entry is, or is so large (> 1e154) that the state is garbage
        return warned or not math.isfinite(float(np.dot(qpos, qpos)) + float(np.dot(qvel, qvel)))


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
