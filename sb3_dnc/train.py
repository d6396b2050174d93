"""Zoo-style training: rl-zoo3's ``train`` with the project's methods, tasks and hyperparameter files.

Usage (every rl-zoo3 flag works)::

    python train.py --algo dnc --env Picking-v0
    python -m sb3_dnc.train --algo trpo --env AntPosition-v0 -n 200000 --tensorboard-log runs
    sb3-dnc-train --algo dnc --env Pendulum-v1 -optimize --n-trials 20 --storage dnc.log --study-name pendulum

Without ``--conf-file`` the project's hyperparameters of the method (``sb3_dnc.shipped``) are used for its methods
(rl-zoo3 itself would look in its own folder, which has no ``dnc.yml``). The hyperparameter ``batched_env: true``
(set for the project's tasks in the shipped files) steps a task in one batched VecEnv (``dnc_envs``).
Hyperparameter names are checked against the algorithm's constructor before rl-zoo3 builds the model, so a typo
is reported as a usage error.
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import sys
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import yaml
from rl_zoo3.train import train as zoo_train
from rl_zoo3.utils import StoreDict

from sb3_dnc.dnc.local_learner import constructor_parameters
from sb3_dnc.methods import METHODS, is_dnc, learner_of
from sb3_dnc.shipped import ZOO_KEYS, hyperparams_file
from sb3_dnc.zoo import command_line, project_experiment_manager, register

# constructor arguments rl-zoo3 sets from its own flags (a hyperparameter of the same name would clash)
FLAG_ARGUMENTS = {"seed": "--seed", "verbose": "--verbose", "device": "--device", "tensorboard_log": "--tensorboard-log"}


def _pre_parser() -> argparse.ArgumentParser:
    """The few rl-zoo3 options this wrapper needs to read before handing the command line over."""
    parser = argparse.ArgumentParser(prog="train.py", add_help=False, exit_on_error=False)
    parser.add_argument("--algo", default=None)  # rl-zoo3's own default is none of the project's methods
    parser.add_argument("--env", default="CartPole-v1")
    parser.add_argument("-conf", "--conf-file", default=None)
    parser.add_argument("-params", "--hyperparams", nargs="+", action=StoreDict, default=None)
    parser.add_argument("--gym-packages", nargs="+", default=[])
    return parser


def read_entry(config: str, env_id: str) -> dict[str, Any] | None:
    """
    The hyperparameters rl-zoo3 will read for an env: its own entry, else ``default``.

    :param config: path of a YAML hyperparameter file
    :param env_id: the environment id
    :return: the entry, or None if the file has neither (rl-zoo3 then reports it)
    """
    with open(config) as file:
        entries = yaml.safe_load(file) or {}
    entry = entries.get(env_id, entries.get("default"))
    return dict(entry) if entry is not None else None


def unknown_hyperparameters(algo: str, hyperparams: dict[str, Any]) -> list[str]:
    """
    Hyperparameter names that neither rl-zoo3 nor the algorithm's constructor accepts.

    :param algo: a key of METHODS
    :param hyperparams: a hyperparameter entry (with command-line overrides)
    :return: the unknown names, sorted
    """
    accepted = (constructor_parameters(METHODS[algo]) - set(FLAG_ARGUMENTS)) | ZOO_KEYS
    return sorted(set(hyperparams) - accepted)


def _hint(name: str, accepted: list[str], algo: str) -> str:
    if name in FLAG_ARGUMENTS:
        return f"{name!r} (set it with {FLAG_ARGUMENTS[name]})"
    if is_dnc(algo) and name in constructor_parameters(learner_of(algo).learner_class):
        return f"{name!r} (a hyperparameter of the {learner_of(algo).name} learner: -params \"local_kwargs:dict({name}=...)\")"
    match = difflib.get_close_matches(name, accepted, n=1)
    return f"{name!r} (did you mean {match[0]!r}?)" if match else repr(name)


def _check_hyperparameters(parser: argparse.ArgumentParser, args: argparse.Namespace, config: str) -> None:
    """Exit with an error message and argparse's usage-error status 2 on an unknown hyperparameter name."""
    for module in args.gym_packages:
        importlib.import_module(module)  # as rl-zoo3 will: the env id may only be registered by one of them
    if not config.endswith((".yml", ".yaml")) or args.env not in gym.registry:
        return  # python configs and unknown env ids are rl-zoo3's to report
    entry = read_entry(config, args.env)
    if entry is None:
        return
    entry.update(args.hyperparams or {})
    unknown = unknown_hyperparameters(args.algo, entry)
    if unknown:
        accepted = sorted((constructor_parameters(METHODS[args.algo]) - set(FLAG_ARGUMENTS)) | ZOO_KEYS)
        hints = ", ".join(_hint(name, accepted, args.algo) for name in unknown)
        parser.exit(2, f"train.py: error: unknown hyperparameter(s) for --algo {args.algo}: {hints} "
                       f"(from {config} or -params); accepted: {', '.join(accepted)}\n")


def with_project_defaults(argv: Sequence[str]) -> list[str]:
    """
    The command line with the project's hyperparameter file added when the user gave none.

    Also checks the hyperparameter names of the project's methods (exits with a usage error if one is unknown).

    :param argv: command-line arguments, without the program name
    :return: the arguments to hand to rl-zoo3
    """
    argv = list(argv)
    if any(arg in ("-h", "--help") for arg in argv):
        return argv
    parser = _pre_parser()
    try:
        args, _ = parser.parse_known_args(argv)
    except Exception:  # e.g. a malformed -params value or a flag without its value: rl-zoo3's parser reports it
        return argv
    if args.algo not in METHODS:
        return argv  # rl-zoo3's own algorithms and invalid names (argparse lists the choices)
    config = args.conf_file
    if config is None:
        config = str(hyperparams_file(args.algo))
        argv += ["--conf-file", config]
    _check_hyperparameters(parser, args, config)
    return argv


def train(argv: Sequence[str] | None = None) -> None:
    """
    Run rl-zoo3's ``train`` with the project's methods registered and its hyperparameter files as defaults.

    :param argv: command-line arguments without the program name (default: ``sys.argv[1:]``)
    """
    register()  # before rl-zoo3 builds its parser: the --algo choices are the keys of ALGOS
    with command_line("train.py", with_project_defaults(sys.argv[1:] if argv is None else argv)), \
            project_experiment_manager():
        zoo_train()


def main() -> None:
    """Console-script entry point (``sb3-dnc-train``)."""
    train()


if __name__ == "__main__":
    main()
