"""The five tasks of Ghosh et al. (ICLR 2018) as Gymnasium MuJoCo environments.

Importing this package registers ``Picking-v0``, ``Lobbing-v0``, ``Catching-v0``, ``AntPosition-v0`` and
``Stairs-v0``. On Gymnasium 1.x either import it or use ``gymnasium.make("dnc_envs:Picking-v0")``;
rl-zoo3 reaches them with ``--gym-packages dnc_envs``.
"""

from gymnasium.envs.registration import register, registry

# id -> (entry point, max_episode_steps); the docs of each task justify its episode length
TASKS: dict[str, tuple[str, int]] = {
    "Picking-v0": ("dnc_envs.picking:PickingEnv", 50),
    "Lobbing-v0": ("dnc_envs.lobbing:LobbingEnv", 50),
    "Catching-v0": ("dnc_envs.catching:CatchingEnv", 100),
    "AntPosition-v0": ("dnc_envs.ant_position:AntPositionEnv", 200),
    "Stairs-v0": ("dnc_envs.stairs:StairsEnv", 1000),
}


def register_envs() -> None:
    """Register the five task ids with Gymnasium (idempotent)."""
    for env_id, (entry_point, max_episode_steps) in TASKS.items():
        if env_id not in registry:
            register(id=env_id, entry_point=entry_point, max_episode_steps=max_episode_steps)


register_envs()


def __getattr__(name: str):
    # the batched VecEnv needs Stable-Baselines3, imported only when asked for
    if name in ("make_batched_vec_env", "make_any_vec_env", "BatchedVecEnv"):
        from . import batched

        return getattr(batched, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
