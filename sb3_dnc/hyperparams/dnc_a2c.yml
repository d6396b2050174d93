# DnC with A2C learners: pairwise KL penalty between local policies, periodic distillation and reset.
# A2C local learners (sb3_dnc.dnc.penalized_a2c.PenalizedA2C: SB3's A2C with the penalty in its loss).
# As the TRPO file: Appendix A's steps per local iteration B (per context), iterations, distillation period R,
# policy (150, 100, 50), 4 contexts; n_envs = n_contexts * k slots with k = 2, so n_steps * k = B;
# n_timesteps = contexts * B * iterations. A2C takes one gradient step per iteration on the whole batch, with
# SB3's defaults (RMSprop, learning rate 7e-4, entropy coefficient 0, value coefficient 0.5, gradient norm 0.5).
# This file is the A2C learner's (its entry in sb3_dnc.methods): the other variants' entries and the a2c
# baseline's are derived from it (sb3_dnc.shipped.derive_entry).
# distillation_kwargs between_distillations: authors = the authors' code (dnc/algos/npo.py), as in dnc.yml.
# batched_env (the project's train.py): the task's slots are one VecEnv stepped by MuJoCo's threads.

# B = 30000 per context, 1000 iterations, R = 100
Picking-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 120000000
  normalize: true
  n_contexts: 4
  distillation_kwargs: {between_distillations: authors}
  penalty: 0.1
  distillation_period: 100
  n_partition_samples: 10000
  n_steps: 15000
  learning_rate: 7.0e-4
  gamma: 0.99
  gae_lambda: 0.97
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"

# B = 30000 per context, 1000 iterations, R = 100
Lobbing-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 120000000
  normalize: true
  n_contexts: 4
  distillation_kwargs: {between_distillations: authors}
  penalty: 0.1
  distillation_period: 100
  n_partition_samples: 10000
  n_steps: 15000
  learning_rate: 7.0e-4
  gamma: 0.99
  gae_lambda: 0.97
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"

# B = 30000 per context, 750 iterations, R = 100
Catching-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 90000000
  normalize: true
  n_contexts: 4
  distillation_kwargs: {between_distillations: authors}
  penalty: 0.1
  distillation_period: 100
  n_partition_samples: 10000
  n_steps: 15000
  learning_rate: 7.0e-4
  gamma: 0.99
  gae_lambda: 0.97
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"

# B = 50000 per context, 750 iterations, R = 50
AntPosition-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 150000000
  normalize: true
  n_contexts: 4
  distillation_kwargs: {between_distillations: authors}
  penalty: 0.1
  distillation_period: 50
  n_partition_samples: 10000
  n_steps: 25000
  learning_rate: 7.0e-4
  gamma: 0.99
  gae_lambda: 0.97
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"

# B = 50000 per context, 1000 iterations, R = 100
Stairs-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 200000000
  normalize: true
  n_contexts: 4
  distillation_kwargs: {between_distillations: authors}
  penalty: 0.1
  distillation_period: 100
  n_partition_samples: 10000
  n_steps: 25000
  learning_rate: 7.0e-4
  gamma: 0.99
  gae_lambda: 0.97
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"

# Any other Gymnasium env (Box or Dict observations: AutoPolicy picks MlpPolicy or MultiInputPolicy): the settings
# measured on the peer tasks (Pusher-v5, the Fetch tasks; sb3_dnc.benchmark.budgets, docs/when_to_use.rst):
# 1,600 samples per context and iteration (n_steps 800 x 2 slots per context), a distillation every 8 iterations
default:
  policy: sb3_dnc.zoo.AutoPolicy
  n_envs: 8
  n_timesteps: 1000000
  normalize: true
  n_contexts: 4
  distillation_kwargs: {between_distillations: authors}
  penalty: 0.1
  distillation_period: 8
  n_partition_samples: 2000
  n_steps: 800
  learning_rate: 7.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"
