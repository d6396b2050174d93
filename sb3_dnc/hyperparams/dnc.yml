# DnC (Ghosh et al., ICLR 2018): pairwise KL penalty between local policies, periodic distillation and reset.
# Values from the paper's Appendix A table: steps per local iteration B (per context), iterations,
# distillation period R, TRPO step size D_KL (local_kwargs' target_kl), policy (150, 100, 50), 4 contexts.
# n_envs = n_contexts * k slots with k = 2, so n_steps * k = B; n_timesteps = contexts * B * iterations.
# Not in the paper (chosen here, see docs/training.rst): penalty alpha (small sweep), critic minibatch and
# epochs, gamma, gae_lambda, observation and reward normalization (VecNormalize, `normalize: true`).
# local_kwargs are the TRPO learner's own hyperparameters. target_kl is the paper's D_KL: the KL of the full action distribution, summed over the action dimensions
# (rllab's TRPO), averaged over the states of a context; the local learners bound exactly that.
# distillation_kwargs between_distillations: authors = the authors' code (dnc/algos/npo.py): one distillation
# epoch on the iteration's states after every iteration, the full n_epochs (30) and the reset every R iterations; the
# reset keeps each local log-std. Every iteration's central policy is thus distilled from that iteration's
# local policies, which is what the paper's curves evaluate.
# This file is the TRPO learner's (its entry in sb3_dnc.methods): the entries of the other variants and of the
# trpo baseline are derived from it (sb3_dnc.shipped.derive_entry): unconstrained DnC drops the penalty, Distral
# and DnC without distillation drop the distillation period and schedule, Distral distils one epoch per
# iteration (as the authors' code), and the baseline keeps what its constructor takes (the same N * B samples
# per update: n_steps * n_envs = 4 * B).
# batched_env (the project's train.py): the task's slots are one VecEnv stepped by MuJoCo's threads.

# B = 30000 per context, 1000 iterations, R = 100, D_KL = 0.01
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
  local_kwargs: {target_kl: 0.01, batch_size: 1024, n_critic_updates: 10}
  gamma: 0.99
  gae_lambda: 0.97
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"

# B = 30000 per context, 1000 iterations, R = 100, D_KL = 0.02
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
  local_kwargs: {target_kl: 0.02, batch_size: 1024, n_critic_updates: 10}
  gamma: 0.99
  gae_lambda: 0.97
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"

# B = 30000 per context, 750 iterations, R = 100, D_KL = 0.02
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
  local_kwargs: {target_kl: 0.02, batch_size: 1024, n_critic_updates: 10}
  gamma: 0.99
  gae_lambda: 0.97
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"

# B = 50000 per context, 750 iterations, R = 50, D_KL = 0.01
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
  local_kwargs: {target_kl: 0.01, batch_size: 1024, n_critic_updates: 10}
  gamma: 0.99
  gae_lambda: 0.97
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"

# B = 50000 per context, 1000 iterations, R = 100, D_KL = 0.02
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
  local_kwargs: {target_kl: 0.02, batch_size: 1024, n_critic_updates: 10}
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
  local_kwargs: {target_kl: 0.02, n_critic_updates: 10}
  gamma: 0.99
  gae_lambda: 0.95
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"
