"""Run a trained agent: rl-zoo3's ``enjoy`` with the project's methods and tasks registered.

Usage::

    python enjoy.py --algo dnc --env Picking-v0 --no-render -n 1000
    MUJOCO_GL=egl python enjoy.py --record-video --algo dnc --env Picking-v0 -n 500 -o videos

Models are looked up in ``logs/`` (where ``train.py`` writes) unless ``-f/--folder`` says otherwise.
``--record-video`` records an mp4 of the central policy on the unrestricted task with SB3's
``VecVideoRecorder`` (rendering off-screen, so ``MUJOCO_GL=egl`` works on a headless machine).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

import numpy as np
from rl_zoo3.enjoy import enjoy as zoo_enjoy
from rl_zoo3.utils import ALGOS, StoreDict, create_test_env, get_model_path, get_saved_hyperparams
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.utils import set_random_seed
from stable_baselines3.common.vec_env import VecEnv, VecVideoRecorder

from sb3_dnc.zoo import register

DEFAULT_FOLDER = "logs"  # train.py's (rl-zoo3's) default log folder
RECORD_FLAG = "--record-video"
# a trained model needs no learning-rate schedule to act (the same objects rl-zoo3's enjoy passes)
CUSTOM_OBJECTS = {"learning_rate": 0.0, "lr_schedule": lambda _: 0.0, "clip_range": lambda _: 0.0}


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
    argv = with_default_folder(sys.argv[1:] if argv is None else argv)
    saved_argv = sys.argv
    sys.argv = [saved_argv[0] if saved_argv else "enjoy.py", *argv]
    try:
        zoo_enjoy()
    finally:
        sys.argv = saved_argv


def _record_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="enjoy.py --record-video", description="Record a video of a trained agent")
    parser.add_argument("--env", default="Picking-v0", help="environment ID")
    parser.add_argument("--algo", default="dnc", choices=list(ALGOS.keys()), help="RL algorithm")
    parser.add_argument("-f", "--folder", default=DEFAULT_FOLDER, help="log folder")
    parser.add_argument("-o", "--output-folder", default=None, help="video folder (default: <run>/videos)")
    parser.add_argument("-n", "--n-timesteps", type=int, default=1000, help="video length in steps")
    parser.add_argument("--exp-id", type=int, default=0, help="experiment id (0: latest, -1: no exp folder)")
    parser.add_argument("--load-best", action="store_true", help="load best_model.zip instead of the last model")
    parser.add_argument("--load-checkpoint", type=int, default=None, help="load the checkpoint at this many steps")
    parser.add_argument("--load-last-checkpoint", action="store_true", help="load the last checkpoint")
    parser.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean")
    parser.add_argument("--seed", type=int, default=0, help="random seed")
    parser.add_argument("--env-kwargs", type=str, nargs="+", action=StoreDict, help="env constructor kwargs")
    return parser


def _make_record_env(env_id: str, stats_path: str | None, hyperparams: dict, env_kwargs: dict | None, seed: int) -> VecEnv:
    """One rgb_array env, with the run's VecNormalize statistics when it was trained with them."""
    env_kwargs = {**(env_kwargs or {}), "render_mode": "rgb_array"}
    return create_test_env(env_id, n_envs=1, stats_path=stats_path, seed=seed, should_render=False,
                           hyperparams=hyperparams, env_kwargs=env_kwargs)


def record_video(argv: Sequence[str] | None = None) -> str:
    """
    Record a video of a trained agent on the unrestricted task.

    rl-zoo3's ``record_video`` script loads the model *with* its one-env VecEnv; DnC ties its slots to
    contexts and needs ``n_envs`` to be a multiple of ``n_contexts``, so the model is loaded without an env
    here and only predicts (with the central policy).

    :param argv: command-line arguments without the program name and ``--record-video``
    :return: the video folder
    """
    register()
    args = _record_parser().parse_args(list(sys.argv[1:] if argv is None else argv))
    name_prefix, model_path, log_path = get_model_path(
        args.exp_id, args.folder, args.algo, args.env, args.load_best, args.load_checkpoint, args.load_last_checkpoint
    )
    set_random_seed(args.seed)
    hyperparams, stats_path = get_saved_hyperparams(os.path.join(log_path, args.env), test_mode=True)
    env = _make_record_env(args.env, stats_path, hyperparams, args.env_kwargs, args.seed)
    model: BaseAlgorithm = ALGOS[args.algo].load(model_path, custom_objects=CUSTOM_OBJECTS, device="cpu")
    video_folder = args.output_folder or os.path.join(log_path, "videos")
    env = VecVideoRecorder(env, video_folder, record_video_trigger=lambda step: step == 0,
                           video_length=args.n_timesteps, name_prefix=name_prefix)
    obs = env.reset()
    for _ in range(args.n_timesteps):
        action, _ = model.predict(obs, deterministic=not args.stochastic)  # type: ignore[arg-type]
        obs, _, _, _ = env.step(np.asarray(action))
    env.close()  # writes the file
    print(f"Video saved in {video_folder}")
    return video_folder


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
