"""Reference parameters and saved models of the flat-argument layout (runs at commit 16d1edf, whose DnC took them)."""
import sys
from pathlib import Path

import numpy as np
import torch as th
from stable_baselines3.common.env_util import make_vec_env

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from sb3_dnc import DnC
from sb3_dnc.methods import Distral
from tests.point_env import PointGoalEnv

th.set_num_threads(1)
COMMON = dict(n_steps=32, n_partition_samples=400, distillation_epochs=2, distillation_batch_size=64,
              distillation_period=2, policy_kwargs=dict(net_arch=[16, 16]), seed=3)
TRPO = dict(n_critic_updates=2, batch_size=32, target_kl=0.02, concurrent_critics=False)
CASES = {
    "trpo": (DnC, {**COMMON, **TRPO}),
    "trpo_concurrent": (DnC, {**COMMON, **TRPO, "concurrent_critics": True}),
    "ppo": (DnC, {**COMMON, "local_algorithm": "ppo", "local_kwargs": {"n_epochs": 2}, "batch_size": 32,
                  "learning_rate": 3e-4}),
    "a2c": (DnC, {**COMMON, "local_algorithm": "a2c"}),
    "trpo_authors": (DnC, {**COMMON, **TRPO, "central_rl": True, "distillation_schedule": "authors",
                           "reset_schedule": "authors", "penalty_form": "authors", "kl_direction": "old_new",
                           "cg_max_steps": 5, "distillation_history": 2, "distillation_loss": "kl"}),
    "ppo_central_rl": (DnC, {**COMMON, "local_algorithm": "ppo", "local_kwargs": {"n_epochs": 2}, "batch_size": 32,
                             "central_rl": True, "central_n_steps": 8}),
    "distral": (Distral, {**COMMON, **TRPO, "distillation_lr": 5e-4}),
}
arrays = {}
for name, (cls, kwargs) in CASES.items():
    env = make_vec_env(PointGoalEnv, n_envs=4, seed=0)
    model = cls("MlpPolicy", env, **kwargs)
    per_iteration = model.samples_per_iteration
    model.learn(3 * per_iteration)
    assert model._n_updates == 3, (name, model._n_updates)
    arrays[f"{name}/num_timesteps"] = np.array(model.num_timesteps)
    for key, value in model.policy.state_dict().items():
        arrays[f"{name}/central/{key}"] = value.numpy()
    for i, local in enumerate(model.local_policies):
        for key, value in local.state_dict().items():
            arrays[f"{name}/local{i}/{key}"] = value.numpy()
    if name in ("trpo", "trpo_authors", "ppo"):
        model.save(f"{Path(__file__).parent}/dnc_flat_layout_{name}.zip")
    print(name, model.num_timesteps, model.n_distillations)
np.savez_compressed(Path(__file__).parent / "reference_parameters.npz", **arrays)
