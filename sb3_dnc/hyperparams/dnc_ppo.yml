# DnC with PPO learners: pairwise KL penalty between local policies, periodic distillation and reset.
# PPO local learners (sb3_dnc.PenalizedPPO: SB3's PPO with the penalty in every minibatch step's loss).
# As the TRPO file: Appendix A's steps per local iteration B (per context), iterations, distillation period R,
# policy (150, 100, 50), 4 contexts; n_envs = n_contexts * k slots with k = 2, so n_steps * k = B;
# n_timesteps = contexts * B * iterations. TRPO's step size and critic settings give way to PPO's
# (docs/training.rst, "PPO learners"): SB3's PPO defaults, rl-zoo3's entry for the MuJoCo tasks (learning rate
# 3e-4, 10 epochs, clip range 0.2), with minibatches of 1000 states (B / 1000 = 30 or 50 per context and epoch;
# the 64 of SB3's default would make 470-780). local_kwargs are the learner's own hyperparameters.
# distillation_kwargs between_distillations: authors = the authors' code (dnc/algos/npo.py): one distillation
# epoch on the iteration's states after every iteration, the full n_epochs (30) and the reset every R iterations; the
# reset keeps each local log-std. Every iteration's central policy is thus distilled from that iteration's
# local policies, which is what the paper's curves evaluate.
# This file is the PPO learner's (its entry in sb3_dnc.methods): the entries of the other variants and of the
# ppo baseline are derived from it (sb3_dnc.shipped.derive_entry): unconstrained DnC drops the penalty, Distral
# and DnC without distillation drop the distillation period and schedule, Distral distils one epoch per
# iteration (as the authors' code), and the baseline keeps what its constructor takes (the same N * B samples
# per update: n_steps * n_envs = 4 * B), with local_kwargs as its own arguments.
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
  local_kwargs: {batch_size: 1000, n_epochs: 10, clip_range: 0.2}
  learning_rate: 3.0e-4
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
  local_kwargs: {batch_size: 1000, n_epochs: 10, clip_range: 0.2}
  learning_rate: 3.0e-4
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
  local_kwargs: {batch_size: 1000, n_epochs: 10, clip_range: 0.2}
  learning_rate: 3.0e-4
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
  local_kwargs: {batch_size: 1000, n_epochs: 10, clip_range: 0.2}
  learning_rate: 3.0e-4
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
  local_kwargs: {batch_size: 1000, n_epochs: 10, clip_range: 0.2}
  learning_rate: 3.0e-4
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
  local_kwargs: {batch_size: 64, n_epochs: 10, clip_range: 0.2}
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"
