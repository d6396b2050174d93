"""Input and physics checks shared by the task environments.

Two small helpers keep bad numbers out of the simulator and turn a numerical blow-up into an ordinary
episode end:

* :func:`validate_action` (or the bounds-caching :class:`ActionChecker`) checks an action's shape and
  finiteness (``ValueError`` otherwise) and returns a float64 copy clipped to the action bounds, so
  NaN or inf can never reach ``data.ctrl``.
* :class:`InstabilityMonitor` tells whether the last ``mj_step`` calls went unstable: non-finite
  ``qpos``/``qvel`` or one of MuJoCo's bad-state warnings, which MuJoCo raises when it silently resets
  the state after a divergence (so checking ``qpos`` alone would miss it).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from gymnasium import spaces

# MuJoCo resets mjData itself when it meets these, so their counters are the reliable signal.
_BAD_STATE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)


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
    Callable form of :func:`validate_action` with the bounds converted once.

    :param action_space: the environment's (bounded) action space
    :param clip: clip actions into the space's bounds
    """

    def __init__(self, action_space: spaces.Box, clip: bool = True) -> None:
        self.shape = action_space.shape
        self.low = np.asarray(action_space.low, dtype=np.float64)
        self.high = np.asarray(action_space.high, dtype=np.float64)
        self.clip = clip

    def __call__(self, action: np.ndarray) -> np.ndarray:
        """
        :param action: the action given to ``env.step``
        :return: a new float64 array, clipped if ``clip``
        :raises ValueError: on a wrong shape or a NaN/inf entry
        """
        arr = np.array(action, dtype=np.float64)  # a copy: the caller's array is never modified
        if arr.shape != self.shape:
            raise ValueError(f"Expected an action of shape {self.shape}, got shape {arr.shape}.")
        # one cheap sum catches NaN/inf; the exact test only runs if the sum itself is not finite
        if not math.isfinite(arr.sum()) and not np.isfinite(arr).all():
            raise ValueError(f"Action entries must be finite numbers (no NaN or inf), got {arr}.")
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
        self._warning_ids = np.array([int(w) for w in _BAD_STATE_WARNINGS])
        self._last_count = self._warning_count()

    def _warning_count(self) -> int:
        return int(self._data.warning.number[self._warning_ids].sum())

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
