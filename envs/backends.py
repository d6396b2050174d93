"""The physics backends of the batched VecEnv, in one registry that the VecEnv, the benchmark grid and the zoo read.

A backend is a :class:`Backend`: its name, how it builds the slots' :class:`~dnc_envs.simulation.Simulation`,
whether it takes a thread count, which devices it takes and how it checks that one is usable here, and what a
benchmark trial on that device asks Ray Tune for. Two are registered:

* ``"mujoco"`` (the default): MuJoCo C's batch (:class:`~dnc_envs.simulation.BatchSimulation`) on a pool of
  CPU threads;
* ``"warp"``: MuJoCo Warp (:class:`~dnc_envs.warp_simulation.WarpSimulation`) on a CUDA GPU or Warp's CPU
  device, the ``gpu`` extra.

Adding a backend is one :func:`register_backend` call. Nothing here imports Warp: a backend imports its library
when it checks a device or builds a simulation.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Protocol

import mujoco

from .simulation import BatchSimulation, Readout, Simulation
from .warp_simulation import DEVICE_PATTERN, GPU_EXTRA  # names only: the module imports Warp when it is used


class SimulationFactory(Protocol):
    """Builds the slots' simulation of a backend, from the checked thread count and device."""

    def __call__(
        self, model: mujoco.MjModel, n: int, readout: Readout, *, n_threads: int | None, device: str | None
    ) -> Simulation:
        """
        :param model: the task's compiled model
        :param n: number of slots
        :param readout: how a control step runs and what is read
        :param n_threads: the thread count (1 to ``n``) where the backend is ``threaded``, else None
        :param device: the checked device where the backend takes devices, else None
        :return: the simulation
        """


def gpu_for_cuda(device: str | None) -> dict[str, float]:
    """One GPU for a CUDA device (``"cuda"``, ``"cuda:N"``), nothing for any other device or none."""
    return {"gpu": 1} if device is not None and device.startswith("cuda") else {}


@dataclass(frozen=True)
class Backend:
    """
    A physics backend of the batched VecEnv.

    :param name: the name ``backend=`` (and the grid's ``--backend``) takes
    :param label: its name in messages, e.g. ``"MuJoCo C"``
    :param description: what it is, for help texts (one line)
    :param make_simulation: builds the slots' simulation (see :class:`SimulationFactory`)
    :param threaded: it runs on a CPU thread pool whose size ``n_threads`` sets; otherwise ``n_threads`` must be
        None
    :param devices: the device names it takes (a full match), or None: it runs on the CPU and takes no device
        (None or ``"cpu"`` only)
    :param device_names: the names of ``devices`` for messages, e.g. ``"'cpu' or 'cuda' (or 'cuda:N')"``
    :param default_device: the device where none is given (with ``devices``)
    :param check_device: checks a device name that ``devices`` matches before anything is built: its library
        installed (ImportError naming the install command otherwise), the device present (ValueError
        otherwise); returns the name. None: no check beyond the name
    :param resources: the Ray Tune resources a benchmark trial needs for the backend on a device (None where it
        takes none), besides the trial's CPU core
    """

    name: str
    label: str
    description: str
    make_simulation: SimulationFactory
    threaded: bool = False
    devices: re.Pattern[str] | None = None
    device_names: str = "'cpu'"
    default_device: str | None = None
    check_device: Callable[[str], str] | None = None
    resources: Callable[[str | None], Mapping[str, float]] = gpu_for_cuda

    def takes(self, device: str) -> bool:
        """Whether ``device`` is one of the device names this backend takes."""
        return self.devices is not None and isinstance(device, str) and self.devices.fullmatch(device) is not None

    def device_for(self, device: str) -> str | None:
        """
        The device this backend runs on beside work (a torch model) on ``device``: that device where the backend
        takes devices, else None (it runs where it always does).
        """
        return device if self.devices is not None else None


def _mujoco_simulation(
    model: mujoco.MjModel, n: int, readout: Readout, *, n_threads: int | None, device: str | None
) -> Simulation:
    return BatchSimulation(model, n, readout, n_threads)


def _warp_simulation(
    model: mujoco.MjModel, n: int, readout: Readout, *, n_threads: int | None, device: str | None
) -> Simulation:
    from .warp_simulation import WarpSimulation  # its module imports Warp only when a simulation is built

    return WarpSimulation(model, n, readout, device=device)


def _check_warp_device(device: str) -> str:
    from .warp_simulation import check_device

    return check_device(device)


#: the registered backends, by name (in registration order: help texts list them so)
BACKENDS: dict[str, Backend] = {}
#: the backend of the batched VecEnv unless another is asked for; the only one the grid runs other ids with (the
#: backend of their own Gymnasium envs, stepped on the CPU)
DEFAULT_BACKEND = "mujoco"


def register_backend(backend: Backend) -> None:
    """
    Add a backend to the registry.

    :param backend: the backend
    :raises ValueError: if its name is taken
    """
    if backend.name in BACKENDS:
        raise ValueError(f"A backend named {backend.name!r} is registered already")
    BACKENDS[backend.name] = backend


def unregister_backend(name: str) -> Backend:
    """
    Remove a backend from the registry (the default one stays).

    :param name: its name
    :return: the backend removed
    :raises ValueError: for an unknown name or the default backend
    """
    if name == DEFAULT_BACKEND:
        raise ValueError(f"The default backend {name!r} cannot be unregistered")
    return BACKENDS.pop(get_backend(name).name)


def get_backend(name: str) -> Backend:
    """
    A registered backend.

    :param name: its name
    :raises ValueError: naming the registered backends, for any other name
    """
    backend = BACKENDS.get(name) if isinstance(name, str) else None
    if backend is None:
        raise ValueError(f"backend must be one of {', '.join(map(repr, BACKENDS))}, got {name!r}")
    return backend


def check_backend(backend: str, device: str | None, n_threads: int | None) -> str | None:
    """
    Check a physics backend and its options before anything is built or compiled.

    :param backend: a registered backend's name (:data:`BACKENDS`)
    :param device: a device the backend takes (None for its default device); for a backend that takes none
        (MuJoCo C) None or ``"cpu"``
    :param n_threads: the thread count of a ``threaded`` backend (None: its default); must be None otherwise
    :return: the device the simulation runs on: the checked device where the backend takes devices, else None
    :raises ValueError: for an unknown backend or device, a device this machine lacks, or an option the backend
        does not have
    :raises ImportError: naming the install command if the backend's library is missing
    """
    physics = get_backend(backend)
    if n_threads is not None and not physics.threaded:
        pools = " or ".join(f"{b.label}'s thread pool (backend={b.name!r})" for b in BACKENDS.values() if b.threaded)
        raise ValueError(f"n_threads={n_threads!r} sets {pools}; backend={backend!r} takes no thread count: leave "
                         "n_threads None")
    if physics.devices is None:
        if device not in (None, "cpu"):
            others = " or ".join(f"backend={b.name!r}" for b in BACKENDS.values() if b.takes(device))
            choice = f"a choice of {others}" if others else "the device of no backend"
            raise ValueError(f"device={device!r} is {choice}; backend={backend!r} runs on the CPU")
        return None
    device = physics.default_device if device is None else device
    if not physics.takes(device):
        raise ValueError(f"device must be {physics.device_names} for backend={backend!r}, got {device!r}")
    return device if physics.check_device is None else physics.check_device(device)


register_backend(Backend(
    name="mujoco", label="MuJoCo C", description="MuJoCo C's batch on a pool of CPU threads",
    make_simulation=_mujoco_simulation, threaded=True,
))
register_backend(Backend(
    name="warp", label="MuJoCo Warp", description=f"MuJoCo Warp on a CUDA GPU or Warp's CPU device ({GPU_EXTRA})",
    make_simulation=_warp_simulation, devices=DEVICE_PATTERN, device_names="'cpu' or 'cuda' (or 'cuda:N')",
    default_device="cuda", check_device=_check_warp_device,
))
