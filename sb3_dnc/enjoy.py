"""Run a trained agent: rl-zoo3's ``enjoy`` with the project's methods and tasks registered.

Usage::

    python enjoy.py --algo dnc --env Picking-v0 -n 1000
    MUJOCO_GL=egl python enjoy.py --record-video --algo dnc --env Picking-v0 -n 500 -o videos

Models are looked up in ``logs/`` (where ``train.py`` writes) unless ``-f/--folder`` says otherwise. On a
machine without a display (Linux with neither ``DISPLAY`` nor ``WAYLAND_DISPLAY`` set) no window can open,
so the agent runs as with ``--no-render``. ``--record-video`` runs rl-zoo3's ``record_video`` instead: an mp4
of the central policy on the unrestricted task, rendered off-screen (``MUJOCO_GL=egl`` works headless).
"""

from __future__ import annotations

import argparse
import os
import runpy
import sys
import tempfile
from collections.abc import Mapping, Sequence

import gymnasium as gym
from rl_zoo3.enjoy import enjoy as zoo_enjoy
from stable_baselines3.common.monitor import LoadMonitorResultsError, load_results

from sb3_dnc.zoo import command_line, register

DEFAULT_FOLDER = "logs"  # train.py's (rl-zoo3's) default log folder
RECORD_FLAG = "--record-video"
NO_RENDER_FLAG = "--no-render"


def wrapper_parser() -> argparse.ArgumentParser:
    """The options this wrapper reads itself; every other option is rl-zoo3's."""
    parser = argparse.ArgumentParser(
        prog="enjoy.py", add_help=False, usage="enjoy.py [--record-video] [-f FOLDER] [rl-zoo3's options below]",
        description="Run a trained agent with rl-zoo3's enjoy, the project's methods and tasks registered.\n"
                    f"Models are looked up in -f {DEFAULT_FOLDER} (where train.py writes) unless -f/--folder is "
                    "given.\nWithout a display the agent runs as with --no-render (no window can open).",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    group = parser.add_argument_group("options of sb3-dnc (the other options below are rl-zoo3's)")
    group.add_argument(RECORD_FLAG, action="store_true",
                       help="record an mp4 with rl-zoo3's record_video instead of playing (options -o/--output-folder, "
                            "-n frames; see enjoy.py --record-video --help); it renders off-screen, so "
                            "MUJOCO_GL=egl works on a headless machine")
    group.add_argument("-f", "--folder", default=DEFAULT_FOLDER,
                       help=f"log folder of train.py (default: {DEFAULT_FOLDER}; rl-zoo3's own default "
                            "rl-trained-agents holds no model of this project)")
    return parser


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


def has_display(environ: Mapping[str, str] | None = None, platform: str | None = None) -> bool:
    """
    Whether a window can open: always on macOS and Windows; on Linux and other X11 systems only with
    ``DISPLAY`` (X11) or ``WAYLAND_DISPLAY`` set.

    :param environ: the environment variables (default: ``os.environ``)
    :param platform: the platform as ``sys.platform`` names it (default: this one)
    :return: True if a window can open
    """
    environ = os.environ if environ is None else environ
    platform = sys.platform if platform is None else platform
    if platform.startswith(("darwin", "win32", "cygwin")):
        return True
    return bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


def without_window(argv: Sequence[str]) -> list[str]:
    """
    The command line with ``--no-render`` added when it would open a window on a machine without a display.

    Opening one aborts the process there (GLFW's ``glfwGetVideoMode: Assertion 'monitor != NULL'``), so say why
    in one line and run without a window instead.

    :param argv: command-line arguments without the program name
    :return: the arguments to hand to rl-zoo3
    """
    argv = list(argv)
    if NO_RENDER_FLAG in argv or has_display():
        return argv
    backend = os.environ.get("MUJOCO_GL", "unset")
    print(f"enjoy.py: no display (DISPLAY unset, MUJOCO_GL={backend}), so no window: running as {NO_RENDER_FLAG}; "
          f"use {RECORD_FLAG} for an mp4 (MUJOCO_GL=egl renders off-screen)", flush=True)
    return [*argv, NO_RENDER_FLAG]


def _zoo_args(argv: Sequence[str]) -> argparse.Namespace:
    """The few rl-zoo3 enjoy options needed to explain an empty run (parsed leniently, as rl-zoo3 will)."""
    parser = argparse.ArgumentParser(add_help=False, exit_on_error=False)
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("-n", "--n-timesteps", type=int, default=1000)
    parser.add_argument("--reward-log", default="")
    return parser.parse_known_args(argv)[0]


def episodes_finished(monitor_folder: str) -> int:
    """Episodes recorded in the Monitor files of a folder (rl-zoo3's ``--reward-log``)."""
    try:
        return len(load_results(monitor_folder))
    except LoadMonitorResultsError:  # no monitor file: the env was never made
        return 0


def no_episode_message(env_id: str, n_timesteps: int) -> str:
    """
    The note printed when no episode ended within ``-n`` steps.

    :param env_id: the environment id
    :param n_timesteps: the ``-n`` of the run
    :return: the message, with the task's episode length where it has a time limit
    """
    limit = gym.spec(env_id).max_episode_steps if env_id in gym.registry else None
    length = f" ({env_id} episodes last up to {limit} steps)" if limit else ""
    return f"enjoy.py: no episode finished within the {n_timesteps} steps of -n{length}; pass a larger -n"


def run_zoo(record: bool, argv: Sequence[str]) -> None:
    """
    Run rl-zoo3's ``record_video`` script or its ``enjoy`` on a command line, the project's methods registered.

    :param record: run ``record_video`` (else ``enjoy``)
    :param argv: the arguments for rl-zoo3, without the program name
    """
    register()  # before rl-zoo3 builds its parser: the --algo choices are the keys of ALGOS
    with command_line("record_video.py" if record else "enjoy.py", argv):
        if record:
            runpy.run_module("rl_zoo3.record_video", run_name="__main__")
        else:
            zoo_enjoy()


def enjoy(argv: Sequence[str] | None = None) -> None:
    """
    Run rl-zoo3's ``enjoy`` with the project's methods registered, without a window on a headless machine,
    and say so when no episode finished within ``-n`` steps (rl-zoo3 then reports nothing).

    :param argv: command-line arguments without the program name (default: ``sys.argv[1:]``)
    """
    argv = without_window(with_default_folder(sys.argv[1:] if argv is None else argv))
    args = _zoo_args(argv)
    with tempfile.TemporaryDirectory(prefix="enjoy_monitor_") as folder:
        # rl-zoo3 writes a Monitor file per env into --reward-log: it counts the finished episodes
        monitor_folder = args.reward_log or folder
        run_zoo(False, argv if args.reward_log else [*argv, "--reward-log", monitor_folder])
        if episodes_finished(monitor_folder) == 0:
            print(no_episode_message(args.env, args.n_timesteps), flush=True)


def record_video(argv: Sequence[str] | None = None) -> None:
    """
    Run rl-zoo3's ``record_video`` script with the project's methods registered.

    It renders off-screen (``rgb_array``), so ``MUJOCO_GL=egl`` works on a headless machine; the central
    policy acts on the unrestricted task.

    :param argv: command-line arguments without the program name and ``--record-video``
    """
    run_zoo(True, with_default_folder(sys.argv[1:] if argv is None else argv))


def main(argv: Sequence[str] | None = None) -> None:
    """
    Console-script entry point (``sb3-dnc-enjoy``): ``--record-video`` records instead of playing.

    ``-h/--help`` prints this wrapper's options, then rl-zoo3's (``record_video``'s with ``--record-video``).

    :param argv: command-line arguments without the program name (default: ``sys.argv[1:]``)
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    record = RECORD_FLAG in argv
    if record:
        argv.remove(RECORD_FLAG)
    if "-h" in argv or "--help" in argv:
        print(wrapper_parser().format_help())
        run_zoo(record, ["--help"])  # rl-zoo3 prints its options and exits
    elif record:
        record_video(argv)
    else:
        enjoy(argv)


if __name__ == "__main__":
    main()
