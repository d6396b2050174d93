# TRPO baseline (sb3-contrib) with n_contexts times the per-context batch of DnC (Appendix A).
# Values from the paper's Appendix A table: TRPO uses N * B steps per update (n_steps * n_envs = 4 * B),
# the same total timesteps as DnC (4 * B * iterations), TRPO step size D_KL (target_kl), policy (150, 100, 50).
# Not in the paper (chosen here, see docs/training.rst): critic minibatch and epochs, gamma, gae_lambda,
# observation and reward normalization (VecNormalize, `normalize: true`).
# target_kl is the paper's D_KL (the KL summed over the action dimensions, averaged over states); the method
# `trpo` (sb3_dnc.methods.PaperTRPO) hands sb3-contrib's TRPO target_kl = D_KL / |A|, the same constraint
# in its convention (it averages over action dimensions too).
# batched_env (the project's train.py): the task's slots are one VecEnv stepped by MuJoCo's threads.

# B = 30000 per context, 1000 iterations, R = 100, D_KL = 0.01
Picking-v0:
  policy: MlpPolicy
  n_envs: 8
  batched_env: true
  n_timesteps: 120000000
  normalize: true
  n_steps: 15000
  target_kl: 0.01
  batch_size: 1024
  n_critic_updates: 10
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
  n_steps: 15000
  target_kl: 0.02
  batch_size: 1024
  n_critic_updates: 10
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
  n_steps: 15000
  target_kl: 0.02
  batch_size: 1024
  n_critic_updates: 10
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
  n_steps: 25000
  target_kl: 0.01
  batch_size: 1024
  n_critic_updates: 10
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
  n_steps: 25000
  target_kl: 0.02
  batch_size: 1024
  n_critic_updates: 10
  gamma: 0.99
  gae_lambda: 0.97
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"

# Any other Gymnasium env (Box or Dict observations: AutoPolicy picks MlpPolicy or MultiInputPolicy); 2048 steps per iteration
default:
  policy: sb3_dnc.zoo.AutoPolicy
  n_envs: 8
  n_timesteps: 1000000
  normalize: true
  n_steps: 256
  target_kl: 0.01
  batch_size: 256
  n_critic_updates: 10
  gamma: 0.99
  gae_lambda: 0.95
  policy_kwargs: "dict(net_arch=dict(pi=[150, 100, 50], vf=[150, 100, 50]), log_std_init=0.0)"
