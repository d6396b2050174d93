"""Input and physics checks shared by the task environments.

Two small helpers keep bad numbers out of the simulator and turn a numerical blow-up into an ordinary
episode end:

* :func:`validate_action` checks an action's shape and finiteness (``ValueError`` otherwise) and returns
  a float64 copy clipped to the action bounds, so NaN or inf can never reach ``data.ctrl``.
* :class:`InstabilityMonitor` tells whether the last ``mj_step`` calls went unstable: non-finite
  ``qpos``/``qvel`` or one of MuJoCo's bad-state warnings, which MuJoCo raises when it silently resets
  the state after a divergence (so checking ``qpos`` alone would miss it).
"""

from __future__ import annotations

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

    :param action: the action given to ``env.step``
    :param action_space: the environment's (bounded) action space
    :param clip: clip the action into the space's bounds (the actuators clamp anyway; clipping here
        makes the control cost see the torque actually applied)
    :return: a new float64 array of the space's shape
    :raises ValueError: if the shape differs from ``action_space.shape`` or any entry is NaN or inf
    """
    arr = np.asarray(action, dtype=np.float64)
    if arr.shape != action_space.shape:
        raise ValueError(f"Expected an action of shape {action_space.shape}, got shape {arr.shape}.")
    if not np.isfinite(arr).all():
        raise ValueError(f"Action entries must be finite numbers (no NaN or inf), got {arr}.")
    if clip:
        return np.clip(arr, action_space.low, action_space.high)
    return arr.copy()


class InstabilityMonitor:
    """
    Detect a physics blow-up between two calls of :meth:`check`.

    :param data: the simulation data to watch
    """

    def __init__(self, data: mujoco.MjData) -> None:
        self._data = data
        self._last_count = self._warning_count()

    def _warning_count(self) -> int:
        return int(sum(self._data.warning[w].number for w in _BAD_STATE_WARNINGS))

    def reset(self) -> None:
        """Forget warnings raised so far (call after each episode reset)."""
        self._last_count = self._warning_count()

    def check(self) -> bool:
        """
        :return: True if the state is non-finite now or MuJoCo reported a bad state since the last call
        """
        count = self._warning_count()
        warned = count != self._last_count
        self._last_count = count
        finite = np.isfinite(self._data.qpos).all() and np.isfinite(self._data.qvel).all()
        return warned or not finite
