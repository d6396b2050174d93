"""Run a trained agent: rl-zoo3's ``enjoy`` with the project's methods and tasks registered.

Usage::

    python enjoy.py --algo dnc --env Picking-v0 --no-render -n 1000
    MUJOCO_GL=egl python enjoy.py --record-video --algo dnc --env Picking-v0 -n 500 -o videos

Models are looked up in ``logs/`` (where ``train.py`` writes) unless ``-f/--folder`` says otherwise.
``--record-video`` runs rl-zoo3's ``record_video`` instead: an mp4 of the central policy on the unrestricted
task (rendering off-screen, so ``MUJOCO_GL=egl`` works on a headless machine).
"""

from __future__ import annotations

import runpy
import sys
from collections.abc import Sequence

from rl_zoo3.enjoy import enjoy as zoo_enjoy

from sb3_dnc.zoo import command_line, register

DEFAULT_FOLDER = "logs"  # train.py's (rl-zoo3's) default log folder
RECORD_FLAG = "--record-video"


def with_default_folder(argv: Sequence[str]) -> list[str]:
    """
    The command line with ``-f logs`` added when no log folder was given.

    rl-zoo3 defaults to ``rl-trained-agents`` and then tries the Hugging Face hub, where no DnC model is.

    :param argv: command-line arguments without the program name
    :return: the arguments to hand to rl-zoo3
    """
    argv = list(argv)
    if not any(arg in ("-f", "--folder") or arg.startswith("--folder=") for arg in argv):
        argv += ["-f", DEFAULT_FOLDER]
    return argv


def enjoy(argv: Sequence[str] | None = None) -> None:
    """
    Run rl-zoo3's ``enjoy`` with the project's methods registered.

    :param argv: command-line arguments without the program name (default: ``sys.argv[1:]``)
    """
    register()
    with command_line("enjoy.py", with_default_folder(sys.argv[1:] if argv is None else argv)):
        zoo_enjoy()


def record_video(argv: Sequence[str] | None = None) -> None:
    """
    Run rl-zoo3's ``record_video`` script with the project's methods registered.

    It renders off-screen (``rgb_array``), so ``MUJOCO_GL=egl`` works on a headless machine; the central
    policy acts on the unrestricted task.

    :param argv: command-line arguments without the program name and ``--record-video``
    """
    register()
    with command_line("record_video.py", with_default_folder(sys.argv[1:] if argv is None else argv)):
        runpy.run_module("rl_zoo3.record_video", run_name="__main__")


def main() -> None:
    """Console-script entry point (``sb3-dnc-enjoy``): ``--record-video`` records instead of playing."""
    argv = sys.argv[1:]
    if RECORD_FLAG in argv:
        argv.remove(RECORD_FLAG)
        record_video(argv)
    else:
        enjoy(argv)


if __name__ == "__main__":
    main()
